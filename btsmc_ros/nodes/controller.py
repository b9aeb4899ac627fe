"""
controller: the barrier sliding mode controller (docs/method.md) on cmd_vel/odom.

Subscribes `odom`, `reference` and `disturbance_estimate`; publishes `cmd_vel` (Twist, or
TwistStamped with cmd_vel_stamped, as Jazzy's diff_drive_controller wants) once per
odometry sample, and `controller_state` (std_msgs/Float64MultiArray, fields named in its
layout label: sliding variables, theta_d, gains, phases, command, f_hat and reference).

Runs alone against any cmd_vel/odom robot: observer.source auto/internal runs the
learning observer inside the node when no `disturbance_estimate` is published, and
reference.source auto/internal follows the trajectory set by reference.* parameters
(time starting at the first odometry) when no `reference` is published.

Safety: nothing is published before the first valid odometry; invalid odometry
(non-finite, wrong frame, stamp not advancing) gives zero velocity and a logged reason;
odometry older than odom_timeout (node clock) gives zero velocity until it comes back,
and then the controller resumes from a clean state (gains and observer reset); a
non-finite command is never sent. Services ~/reset (std_srvs/Trigger) and ~/enable
(std_srvs/SetBool). /diagnostics reports phase, gain and |s|/eps per channel, counts and
the loop rate.
"""

import collections
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.qos_overriding_options import QoSOverridingOptions
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger

from .common import BtsmcNode, CONTROL_QOS, LATCHED_QOS, PUBLISH_QOS, run, STEADY
from .convert import odom_state, path_from_plan, rates_of, reference_sample, stamp_ns
from .observer import OBSERVER_PARAMS
from .reference import REFERENCE_PARAMS
from ..core.barrier_gain import PHASE_NAMES
from ..core.controller import STATE_FIELDS
from ..core.health import ERROR, LEVEL_NAMES, OK, WARN
from ..core.path_reference import PathReference
from ..core.tracking import stamp_check, TrackingLoop

TUNING_PARAMS = OBSERVER_PARAMS + (
    'gain.law', 'gain.adaptation_rate', 'gain.K_a0', 'gain.F', 'gain.eps', 'gain.barrier',
    'gain.K_max', 'gain.freeze_when_limited', 'switching.mode', 'switching.phi',
    'switching.max_slope', 'control.theta_d', 'control.state', 'control.blend',
    'control.heading_blend', 'control.k_p', 'control.k_theta', 'control.reverse',
    'compensation.delay', 'compensation.lag', 'theta_d_rate.method',
    'theta_d_rate.time_constant', 'theta_d_rate.lipschitz', 'limits.v_max',
    'limits.omega_max', 'limits.a_max', 'limits.alpha_max', 'controller.type',
    'kanayama.k_x', 'kanayama.k_y', 'kanayama.k_th')
KEEP = 64  # estimates/references kept by stamp while waiting for their odometry


class ControllerNode(BtsmcNode):
    PARAMS = TUNING_PARAMS + REFERENCE_PARAMS + (
        'observer.source', 'observer.max_tau', 'reference.source', 'odom_timeout',
        'input_wait', 'expected_rate',
        'diagnostics_period', 'diagnostics.band_time', 'diagnostics.limited_share',
        'diagnostics.error_limit', 'frame_id', 'child_frame_id', 'cmd_vel_stamped',
        'publish_state')

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        self.counts = {'invalid_odom': 0, 'nonfinite_odom': 0, 'wrong_frame': 0,
                       'stamp_backwards': 0, 'time_jumps': 0, 'gaps': 0, 'timeouts': 0,
                       'nonfinite_cmd': 0, 'stale_reference': 0, 'input_waits': 0,
                       'steps': 0}
        self.enabled = True
        self._build()
        self.estimates = {}
        self.references = {}
        self.latest_est = None
        self.latest_ref = None
        self.pending = None
        self.pending_since = 0
        self.last_ns = None
        self.last_rx = None
        self.stale = False
        self.odom_msg = None
        self.plan_key = None
        self.pending_plan = None
        self.goal_announced = False
        self.out = None
        self.last_cmd = None
        self.rx_ns = self.input_ns = 0
        self.latency_us = collections.deque(maxlen=2000)
        self.diag_steps = 0
        self.diag_t = None
        self.sources_logged = False
        self.est_topic = self.p['observer.source'] == 'topic'
        self.ref_topic = self.p['reference.source'] == 'topic'
        stamped = self.p['cmd_vel_stamped']
        # qos_overrides./cmd_vel.publisher.* and qos_overrides./odom.subscription.* let a
        # robot with other QoS (best-effort odometry, say) be matched from a params file.
        qos_opts = QoSOverridingOptions.with_default_policies()
        self.cmd_pub = self.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel',
                                             PUBLISH_QOS, qos_overriding_options=qos_opts)
        self.state_pub = self.create_publisher(Float64MultiArray, 'controller_state',
                                               PUBLISH_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, CONTROL_QOS,
                                 qos_overriding_options=qos_opts)
        self.create_subscription(TwistStamped, 'disturbance_estimate', self._on_estimate,
                                 CONTROL_QOS)
        self.create_subscription(Odometry, 'reference', self._on_reference, CONTROL_QOS)
        self.goal_pub = None
        if self.p['reference.type'] == 'path':
            # A planner's path: latched (transient local) and volatile publishers both
            # matched, one reader each. goal_reached (latched Bool) is what a script waits for.
            self.goal_pub = self.create_publisher(Bool, 'goal_reached', LATCHED_QOS)
            self.goal_pub.publish(Bool(data=False))
            self.create_subscription(Path, 'plan', self._on_plan, LATCHED_QOS)
            self.create_subscription(Path, 'plan', self._on_plan, CONTROL_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/enable', self._on_enable)
        # A watchdog that runs only while a sample waits for its estimate or reference.
        self.wait_timer = self.create_timer(max(self.p['input_wait'], 1e-3),
                                            self._check_pending, clock=STEADY)
        self.wait_timer.cancel()
        self.create_timer(1.0, self._resolve_sources, clock=STEADY)
        self.create_timer(min(0.05, self.p['odom_timeout'] / 2.0), self._check_timeout)
        self.start_diagnostics(self.p['diagnostics_period'])
        self._resolve_sources()

    # -- set-up --------------------------------------------------------------------------
    def _build(self):
        self.loop = TrackingLoop(self.p, observer=self.p['observer.source'] != 'none')
        self.loop.set_enabled(self.enabled)

    def on_parameters_changed(self, names):
        self._build()
        self.get_logger().info(f'parameters {names} applied: gains and observer reset')

    def _resolve_sources(self):
        """Apply observer.source / reference.source; 'auto' follows the graph."""
        o, r = self.p['observer.source'], self.p['reference.source']
        est = o == 'topic' or (o == 'auto' and self.count_publishers('disturbance_estimate') > 0)
        ref = r == 'topic' or (r == 'auto' and self.count_publishers('reference') > 0)
        if (est, ref) != (self.est_topic, self.ref_topic) or not self.sources_logged:
            self.sources_logged = True
            src = 'topic' if est else ('none' if o == 'none' else 'internal observer')
            self.get_logger().info(f'f_hat from {src}, reference from '
                                   f'{"topic" if ref else "parameters"}')
        self.est_topic, self.ref_topic = est, ref

    # -- inputs --------------------------------------------------------------------------
    def _reject(self, why, counter='invalid_odom'):
        self.counts[counter] += 1
        self.get_logger().warn(f'{why}: zero velocity', throttle_duration_sec=1.0)
        self.loop.stopped()
        if self.last_ns is not None:
            self._publish_cmd(0.0, 0.0, self.get_clock().now().to_msg())

    def _on_plan(self, msg):
        """Follow a new path from where the robot is, at its speed; empty: stop."""
        key = (stamp_ns(msg.header.stamp), len(msg.poses),
               tuple((p.pose.position.x, p.pose.position.y) for p in msg.poses[-1:]))
        if key == self.plan_key:
            return  # the same path through the other reader
        self.plan_key = key
        if self.odom_msg is None:
            self.pending_plan = msg  # it starts where the robot is: at the first odometry
            return
        self.pending_plan = None
        try:
            path = path_from_plan(msg, self.odom_msg, self.p)
        except ValueError as exc:
            self.get_logger().error(str(exc))
            return
        t = self.last_ns * 1e-9 if self.last_ns is not None else None  # None: first odom
        self.loop.set_reference(path, t)
        self.goal_announced = False
        self.goal_pub.publish(Bool(data=False))
        ref = self.loop.ref
        self.get_logger().info(
            'empty path: stopping' if ref.empty else
            f'new path: {len(msg.poses)} poses, {ref.length:.2f} m, {ref.duration:.1f} s')

    def _on_odom(self, msg):
        self.odom_msg = msg
        if self.pending_plan is not None:
            plan, self.plan_key = self.pending_plan, None
            self._on_plan(plan)
        q = odom_state(msg)
        t_ns = stamp_ns(msg.header.stamp)
        if not np.all(np.isfinite(q)):
            return self._reject('non-finite odometry', 'nonfinite_odom')
        if msg.header.frame_id.lstrip('/') != self.p['frame_id']:
            return self._reject(f'odometry in frame {msg.header.frame_id!r}, '
                                f'expected {self.p["frame_id"]!r}', 'wrong_frame')
        if self.pending is not None and stamp_ns(self.pending.header.stamp) == t_ns:
            return  # the sample we are waiting on, sent again: keep waiting
        if t_ns == self.last_ns and self.last_cmd is not None:
            # The same sample again (lockstep resend): the same answer, nothing recomputed.
            self.cmd_pub.publish(self.last_cmd)
            return
        # The loop's own check, here at arrival, so the node's stores are reset with it.
        kind = stamp_check(self.last_ns, t_ns, int(self.p['odom_timeout'] * 1e9))
        if kind == 'backwards':
            return self._reject('odometry stamp went backwards', 'stamp_backwards')
        if kind == 'jump':
            # Far back: time itself jumped (a replay that loops, a /clock reset).
            self.counts['time_jumps'] += 1
            self._clean_start(f'time jumped back {(self.last_ns - t_ns) * 1e-9:.3f} s',
                              restart_reference=True)
        elif kind == 'gap':
            # A forward jump or gap: the adaptation must not integrate over it.
            self.counts['gaps'] += 1
            self._clean_start(f'odometry gap of {(t_ns - self.last_ns) * 1e-9:.3f} s')
        self.last_rx = self.get_clock().now().nanoseconds
        if self.stale:
            self.stale = False
            self._clean_start('odometry is back')
        if self.pending is not None:
            self._compute(self.pending)  # a newer sample: do not fall behind
        self.pending = msg
        self.pending_since = self.rx_ns = time.perf_counter_ns()
        self._try_compute()
        if self.pending is not None:
            self.wait_timer.reset()

    def _on_estimate(self, msg):
        self.input_ns = time.perf_counter_ns()
        f = rates_of(msg)
        if np.all(np.isfinite(f)):
            self.latest_est = f
            self._remember(self.estimates, stamp_ns(msg.header.stamp), f)
            self._try_compute()

    def _on_reference(self, msg):
        self.input_ns = time.perf_counter_ns()
        self.latest_ref = msg
        self._remember(self.references, stamp_ns(msg.header.stamp), msg)
        self._try_compute()

    @staticmethod
    def _remember(store, key, value):
        store[key] = value
        if len(store) > KEEP:
            del store[min(store)]

    def _try_compute(self):
        if self.pending is None:
            return
        t_ns = stamp_ns(self.pending.header.stamp)
        if self.est_topic and t_ns not in self.estimates:
            return
        if self.ref_topic and t_ns not in self.references:
            return
        self._compute(self.pending)

    def _check_pending(self):
        # Before the first estimate/reference there is nothing to fall back on: keep waiting.
        if (self.est_topic and self.latest_est is None) or (
                self.ref_topic and self.latest_ref is None):
            return
        if self.pending is not None and (
                time.perf_counter_ns() - self.pending_since) * 1e-9 >= self.p['input_wait']:
            self.counts['input_waits'] += 1
            self._compute(self.pending)

    # -- the control step ----------------------------------------------------------------
    def _compute(self, msg):
        self.pending = None
        self.wait_timer.cancel()
        t_ns = stamp_ns(msg.header.stamp)
        q = odom_state(msg)
        self.last_ns = t_ns
        f_ext = ref_ext = None
        if self.est_topic:
            f_ext = self.estimates.pop(t_ns, self.latest_est)
            f_ext = np.zeros(3) if f_ext is None else f_ext
        if self.ref_topic:
            rmsg = self.references.pop(t_ns, self.latest_ref)
            if rmsg is None:
                return self._reject('no reference received yet')
            if abs(stamp_ns(rmsg.header.stamp) - t_ns) * 1e-9 > self.p['odom_timeout']:
                self.counts['stale_reference'] += 1
                return self._reject('reference is stale')
            ref_ext = reference_sample(rmsg, t_ns)
        step = self.loop.step(t_ns * 1e-9, q, f_ext, ref_ext)
        for why in self.loop.events:
            self.get_logger().info(f'{why}: resuming from a clean state (gains, observer reset)')
        self.loop.events.clear()
        stamp = msg.header.stamp
        if step.status in ('disabled', 'waiting for a path'):
            self._publish_cmd(0.0, 0.0, stamp)
            return
        if self.loop.goal_reached != self.goal_announced and self.goal_pub is not None:
            self.goal_announced = self.loop.goal_reached
            self.goal_pub.publish(Bool(data=self.goal_announced))
            self.get_logger().info('goal reached: at rest, publishing zero'
                                   if self.goal_announced else
                                   'pushed off the goal: driving back to it')
        if step.status == 'goal reached':
            self._publish_cmd(0.0, 0.0, stamp)
            return
        if not step.ok:
            if step.status == 'non-finite command':
                self.counts['nonfinite_cmd'] += 1
                self.get_logger().error('non-finite command: zero velocity and reset',
                                        throttle_duration_sec=1.0)
            else:
                self.get_logger().warn(f'{step.status}: zero velocity',
                                       throttle_duration_sec=1.0)
            self._publish_cmd(0.0, 0.0, stamp)
            return
        self._publish_cmd(step.v, step.omega, stamp)
        # What this node adds: odometry arrival (or the last awaited input) to cmd_vel sent.
        self.latency_us.append((time.perf_counter_ns() - max(self.rx_ns, self.input_ns))
                               * 1e-3)
        self.out = step.out
        self.counts['steps'] += 1
        self.diag_steps += 1
        self._log_health()
        if self.p['publish_state']:
            state = self.loop.state_row(t_ns * 1e-9, step)
            m = Float64MultiArray()
            m.layout.dim = [MultiArrayDimension(label=','.join(STATE_FIELDS),
                                                size=len(state), stride=len(state))]
            m.data = [float(x) for x in state]
            self.state_pub.publish(m)

    def _log_health(self):
        h = self.loop.health
        if not h.changed:
            return
        text = f'tracking {LEVEL_NAMES[h.level]}: {h.message}'
        if h.level == ERROR:
            self.get_logger().error(text)
        elif h.level == WARN:
            self.get_logger().warn(text)
        else:
            self.get_logger().info('tracking OK again')

    def _publish_cmd(self, v, omega, stamp):
        if self.p['cmd_vel_stamped']:
            msg = TwistStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = self.p['child_frame_id']
            tw = msg.twist
        else:
            msg = tw = Twist()
        tw.linear.x = float(v)
        tw.angular.z = float(omega)
        self.cmd_pub.publish(msg)
        self.last_cmd = msg

    def _clean_start(self, why, restart_reference=False):
        self.loop.clean_start(why, restart_reference)
        self.loop.events.clear()
        self.last_ns = None
        self.pending = None
        self.estimates.clear()
        self.references.clear()
        if restart_reference:
            self.latest_est = self.latest_ref = None
        self.get_logger().info(f'{why}: resuming from a clean state (gains, observer reset)')

    def on_time_jump(self, delta_ns):
        if delta_ns < 0:
            self.counts['time_jumps'] += 1
            self.last_rx = None
            self.stale = False
            self._clean_start(f'clock jumped back {-delta_ns * 1e-9:.3f} s',
                              restart_reference=True)

    def _check_timeout(self):
        if self.last_rx is None:
            return  # never had odometry: publish nothing
        age = (self.get_clock().now().nanoseconds - self.last_rx) * 1e-9
        if age > self.p['odom_timeout']:
            if not self.stale:
                self.stale = True
                self.counts['timeouts'] += 1
                self.get_logger().warn(f'no odometry for {age:.2f} s (odom_timeout '
                                       f'{self.p["odom_timeout"]} s): zero velocity')
            self.loop.stopped()
            self._publish_cmd(0.0, 0.0, self.get_clock().now().to_msg())

    # -- services and diagnostics ---------------------------------------------------------
    def _on_reset(self, request, response):
        self._clean_start('reset requested')
        response.success = True
        response.message = 'gains and observer reset'
        return response

    def _on_enable(self, request, response):
        self.enabled = bool(request.data)
        self.loop.set_enabled(self.enabled)
        if not self.enabled:
            self._publish_cmd(0.0, 0.0, self.get_clock().now().to_msg())
        response.success = True
        response.message = 'enabled' if self.enabled else 'disabled: zero velocity'
        self.get_logger().info(response.message)
        return response

    DIAGNOSTIC_NAME = 'barrier SMC'

    def diagnostic_status(self):
        now = self.get_clock().now()
        vals = {k: str(v) for k, v in self.counts.items()}
        rate = 0.0
        if self.diag_t is not None and now.nanoseconds > self.diag_t:
            rate = self.diag_steps / ((now.nanoseconds - self.diag_t) * 1e-9)
        self.diag_t, self.diag_steps = now.nanoseconds, 0
        vals['loop_rate_hz'] = f'{rate:.1f}'
        if self.latency_us:
            lat = np.array(self.latency_us)
            vals.update(step_us_p50=f'{np.percentile(lat, 50):.0f}',
                        step_us_p99=f'{np.percentile(lat, 99):.0f}',
                        step_us_max=f'{lat.max():.0f}')
        vals['enabled'] = str(self.enabled)
        vals['f_hat_source'] = 'topic' if self.est_topic else self.p['observer.source']
        vals['reference_source'] = 'topic' if self.ref_topic else 'parameters'
        ctl, h = self.loop.ctl, self.loop.health
        vals.update(gain_caps=str(ctl.gain_caps), barrier_exits=str(ctl.barrier_exits),
                    velocity_clips=str(ctl.clips))
        vals.update({f'loop_{k}': str(v) for k, v in self.loop.counts.items()})
        vals.update(position_error_m=f'{h.position_error:.4f}',
                    limited_share_1s=f'{h.share:.2f}', tracking=h.message)
        ref = self.loop.ref
        if isinstance(ref, PathReference) and self.odom_msg is not None:
            t = 0.0 if self.loop.origin is None or self.last_ns is None else (
                self.last_ns * 1e-9 - self.loop.origin)
            along, to_go = ref.progress(t)
            vals.update(path_along_m=f'{along:.3f}', path_to_go_m=f'{to_go:.3f}',
                        path_cross_track_m=f'{ref.cross_track(odom_state(self.odom_msg)):.4f}',
                        goal_reached=str(self.loop.goal_reached))
        if self.out is not None:
            eps = self.p['gain.eps']
            for i, ch in enumerate(('x', 'y', 'theta')):
                vals[f'phase_{ch}'] = PHASE_NAMES[int(self.out.phase[i])]
                vals[f'K_{ch}'] = f'{self.out.K[i]:.4g}'
                vals[f's_over_eps_{ch}'] = f'{abs(self.out.s[i]) / eps:.3f}'
        if self.stale:
            return DiagnosticStatus.ERROR, 'odometry timed out: stopped', vals
        if self.last_rx is None:
            return DiagnosticStatus.WARN, 'waiting for odometry', vals
        if not self.enabled:
            return DiagnosticStatus.WARN, 'disabled', vals
        if getattr(self.loop.ref, 'empty', False):
            return DiagnosticStatus.OK, 'waiting for a path on plan', vals
        if self.loop.goal_reached:
            return DiagnosticStatus.OK, 'goal reached', vals
        level = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN,
                 ERROR: DiagnosticStatus.ERROR}[h.level]
        return level, h.message, vals


def main(args=None):
    """Run the controller node."""
    return run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
