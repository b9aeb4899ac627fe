"""
observer: the learning observer (docs/method.md, section 2) over odom and cmd_vel.

Publishes `disturbance_estimate` (geometry_msgs/TwistStamped in `odom`: linear.x = f1_hat,
linear.y = f2_hat, angular.z = f3_hat), stamped with the odometry sample it belongs to,
and `state_estimate` (nav_msgs/Odometry, q_hat).

Sampling interval: tau is taken from consecutive odometry stamps, so jitter and dropped
samples enter the prediction as they happened. Odometry is checked as the controller
checks it (core/odometry_watch.py): a repeated stamp is answered with the same estimate
again; a non-finite pose, another frame or an older stamp is dropped (counted); a gap
above observer.max_tau resets the observer (it re-learns from zero).

Command: the prediction over [t_k, t_k+1] needs the command computed from sample k. The
controller answers each estimate with one cmd_vel, so sample k+1 is processed once a
cmd_vel has arrived after estimate k was published, or after input_wait wall seconds with
the last command: deterministic in lockstep, bounded delay on a real robot. With
cmd_vel_stamped the command is matched by its stamp (the controller stamps it with the
odometry stamp it answers), which holds whatever order odom and cmd_vel arrive in.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos_overriding_options import QoSOverridingOptions

from .common import BtsmcNode, CONTROL_QOS, PUBLISH_QOS, run, STEADY
from .convert import cmd_vel_type, fill_pose, fill_rates, odom_state, set_stamp
from .wire import subscribe
from ..core import factory
from ..core.matching import Held, StampStore
from ..core.odometry_watch import OdometryWatch
from ..core.params import OBSERVER_TUNING
from ..core.pose_jump import Anchor, RecentSpeeds


class ObserverNode(BtsmcNode):
    PARAMS = OBSERVER_TUNING + ('observer.max_tau', 'odom_jump.distance', 'odom_jump.angle',
                                'input_wait', 'frame_id',
                                'cmd_vel_stamped', 'diagnostics_period')
    # Only the observer is rebuilt on a change; its inputs are set up once.
    START_ONLY = PARAMS[len(OBSERVER_TUNING):]
    DIAGNOSTIC_NAME = 'learning observer'

    def __init__(self, **kwargs):
        super().__init__('observer', **kwargs)
        self.obs = factory.make_observer(self.p)
        self.u = (0.0, 0.0)
        self.cmd_since_estimate = True
        self.held = Held()
        self.last_ns = None
        self.watch = OdometryWatch(self.p['frame_id'], self.p['observer.max_tau'])
        self.jumps = Anchor(self.p['odom_jump.distance'], self.p['odom_jump.angle'])
        self.recent = RecentSpeeds()
        self.cmds = StampStore()
        self.last_estimate = None
        self.dropped = 0
        self.resets = 0
        msg_type = cmd_vel_type(self.p['cmd_vel_stamped'])
        # qos_overrides./odom.subscription.depth (and cmd_vel's) deepen the queues, e.g. to
        # reprocess a recording without dropping a sample while the node warms up.
        qos_opts = QoSOverridingOptions.with_default_policies()
        subscribe(self, Odometry, 'odom', self._on_odom, CONTROL_QOS,
                  qos_overriding_options=qos_opts)
        subscribe(self, msg_type, 'cmd_vel', self._on_cmd, CONTROL_QOS,
                  qos_overriding_options=qos_opts)
        self.est_pub = self.create_publisher(TwistStamped, 'disturbance_estimate', PUBLISH_QOS)
        self.state_pub = self.create_publisher(Odometry, 'state_estimate', PUBLISH_QOS)
        self.msgs = (TwistStamped(), Odometry())
        # A watchdog that runs only while a sample waits for its command.
        self.wait_timer = self.create_timer(max(self.p['input_wait'], 1e-3),
                                            self._check_pending, clock=STEADY)
        self.wait_timer.cancel()
        self.samples = 0
        self.start_diagnostics(self.p['diagnostics_period'])

    def diagnostic_status(self):
        f = self.last_estimate.twist if self.last_estimate is not None else None
        vals = {'type': self.p['observer.type'], 'samples': self.samples,
                'dropped': self.dropped, 'resets': self.resets,
                **{k: v for k, v in self.watch.counts.items() if k != 'timeouts'}}
        if f is not None:
            vals.update(f1_hat=f'{f.linear.x:.4g}', f2_hat=f'{f.linear.y:.4g}',
                        f3_hat=f'{f.angular.z:.4g}')
            return DiagnosticStatus.OK, 'estimating', vals
        return DiagnosticStatus.WARN, 'waiting for odometry', vals

    def on_parameters_changed(self, names):
        self.obs = factory.make_observer(self.p)
        self.last_ns = None
        self.watch.forget_stamp()
        self.get_logger().info(f'observer rebuilt for {names}: re-learning from zero')

    def on_time_jump(self, delta_ns):
        if delta_ns < 0:
            self.resets += 1
            self.obs.reset()
            self.last_ns = None
            self.watch.forget_stamp()
            self.cmds.clear()
            self.cmd_since_estimate = True
            self.held.release()
            self.get_logger().info('time jumped back: observer reset, re-learning from zero')

    def _on_cmd(self, msg):
        if not (math.isfinite(msg.vx) and math.isfinite(msg.wz)):
            return
        u = (msg.vx, msg.wz)
        if msg.stamp_ns is not None:
            # Stamped: the command carries the odometry stamp it answers, so it is matched
            # by stamp, whatever order the topics arrive in (a replay, a busy network).
            t_ns = msg.stamp_ns
            self.cmds.add(t_ns, u)
            if self.last_ns is not None and t_ns < self.last_ns:
                return
        self.u = u
        self.cmd_since_estimate = True
        self._process(self.held.release())

    def _on_odom(self, msg):
        held = self.held.sample
        if held is not None and held.stamp_ns == msg.stamp_ns:
            return  # the sample we are waiting on, sent again: keep waiting
        # A newer sample arrived while waiting: process the old one with what we have.
        self._process(self.held.release())
        if self.cmd_since_estimate:
            self._process(msg)
        else:
            self.held.hold(msg, STEADY.now().nanoseconds)
            self.wait_timer.reset()

    def _check_pending(self):
        if self.held.overdue(STEADY.now().nanoseconds, self.p['input_wait']):
            self._process(self.held.release())

    def _process(self, msg):
        if msg is None:
            return
        self.wait_timer.cancel()
        q = odom_state(msg)
        t_ns = msg.stamp_ns
        # The controller's validity policy (core/odometry_watch.py); a gap longer than
        # observer.max_tau restarts the observer (its discrete update needs L tau < 2).
        a = self.watch.arrive(t_ns, q, msg.frame_id, t_ns, self.last_estimate is not None)
        if a.action == 'same':  # the same sample again (lockstep resend): the same answer
            self.est_pub.publish(self.last_estimate)
            return
        if a.action != 'step':
            self.dropped += 1
            self.get_logger().warn(f'{a.why}: sample dropped', throttle_duration_sec=1.0)
            return
        if a.restart:
            # Far back: time jumped (a replay that loops, a /clock reset). Start again.
            self.on_time_jump(t_ns - self.last_ns)
        elif a.clean:
            self.resets += 1
            self.obs.reset()
            self.get_logger().warn(f'{a.clean} > observer.max_tau: reset',
                                   throttle_duration_sec=1.0)
        tau = 0.0 if self.last_ns is None else (t_ns - self.last_ns) * 1e-9
        self.watch.stepped(t_ns)
        prev, self.last_ns = self.last_ns, t_ns
        # The command held since the previous sample: the one stamped with it, if stamped.
        u = self.cmds.take(prev, self.u) if self.p['cmd_vel_stamped'] else self.u
        expected = self.obs.predict(u, tau)
        near = self.recent.margin(u)  # as the tracking loop's check
        self.recent.add(u)
        if expected is not None and any(self.jumps.jump(q, expected, near[0] * tau,
                                                        near[1] * tau)):
            # The odometry frame was reset: that is not a disturbance to learn.
            self.resets += 1
            self.obs.restart()
            self.get_logger().warn('odometry jumped: observer pose restarted (f_hat kept)')
        f_hat = self.obs.update(q, u, tau)
        self.samples += 1
        self.cmd_since_estimate = False
        # The same message objects each sample (publish serialises at once).
        est, st = self.msgs
        self.last_estimate = fill_rates(est, f_hat, t_ns, self.p['frame_id'])
        self.est_pub.publish(est)
        q_hat = getattr(self.obs, 'q_hat', None)
        if q_hat is not None:
            set_stamp(st.header.stamp, t_ns)
            st.header.frame_id = self.p['frame_id']
            st.child_frame_id = msg.child_frame_id
            fill_pose(st.pose.pose, *q_hat)
            self.state_pub.publish(st)


def main(args=None):
    """Run the observer node."""
    return run(ObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
