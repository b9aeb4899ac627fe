"""
sim_robot: the core's disturbed unicycle behind standard cmd_vel/odom topics.

Subscribes cmd_vel (Twist, or TwistStamped with cmd_vel_stamped), integrates the plant at
sim.max_step with the latest command held, and publishes odom (nav_msgs/Odometry, frame
`odom`, child `base_link`, twist in `base_link`, REP-105; the true pose or, with
sim.odometry wheels, dead-reckoned from the wheels; plus sim.odom_noise_std), the
noise-free `ground_truth` (same type) and the true `disturbance` at sim.rate.
robot.model picks the paper's unicycle or the wheel-level differential drive
(core/robots.py: servos, torque limit, calibration error, delay, push). ``faults.*``
send odometry through a lossy link (core/faults.py: lost, late and reordered, twice, a
blackout, a pose reset), in realtime and scaled modes.

Time (clock.mode):
- realtime: steps on a wall timer, stamps from the system clock, no /clock; a tick that
  comes late steps the robot through every period due since (holding the latest
  command) and publishes the pose of the last, so that the motion always matches the
  stamps, as a real robot's odometry does (a late timer otherwise moved the robot one
  period over a longer stamped interval);
- scaled: steps on a wall timer at rate * rate_factor and publishes simulated /clock;
- lockstep: publishes /clock and odom for step k, then waits for the command for it
  (the next cmd_vel) before stepping: a 60 s scenario runs as fast as the node set
  computes, and gives the same result on every run. Without a command within
  clock.step_timeout wall seconds the same step is sent again (the nodes answer a repeated
  stamp idempotently: this covers messages lost while DDS discovery completes), up to
  clock.max_resends times; then the step advances holding the last command (counted).
  With lockstep.wait_for_recorder the first step also waits for the recorder's
  recorder/ready, so that a bag holds every step of every topic.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool

from .common import BtsmcNode, CONTROL_QOS, LATCHED_QOS, PUBLISH_QOS, run, STEADY
from .convert import cmd_vel_type, fill_pose, fill_rates, ns_to_stamp, set_stamp
from .wire import subscribe
from ..core import factory
from ..core.params import group, ParameterError
from ..core.simulation import measured


class SimRobot(BtsmcNode):
    PARAMS = ('sim.rate', 'sim.duration', 'sim.initial_pose', 'sim.max_step',
              'sim.exit_at_end', 'disturbance.type', 'disturbance.start', 'disturbance.end',
              'disturbance.value', 'disturbance.amplitude', 'disturbance.frequency',
              'disturbance.phase', 'disturbance.offset', 'disturbance.std',
              'disturbance.cutoff_hz', 'disturbance.seed', 'clock.mode', 'clock.rate_factor',
              'clock.step_timeout', 'clock.max_resends', 'lockstep.min_odom_subscribers',
              'lockstep.min_clock_subscribers', 'lockstep.start_timeout',
              'lockstep.settle_time', 'lockstep.wait_for_recorder', 'diagnostics_period',
              'frame_id', 'child_frame_id', 'cmd_vel_stamped', 'sim.odom_noise_std', 'sim.seed',
              'sim.odometry', 'sim.encoder_ticks', 'sim.gyro_yaw',
              'robot.model', 'robot.delay', 'robot.wheel_radius', 'robot.track',
              'robot.radius_error', 'robot.track_error', 'robot.mass', 'robot.inertia',
              'robot.servo_time_constant', 'robot.torque_max', 'robot.lateral_damping',
              'robot.servo_integral', 'robot.coulomb', 'robot.lateral_static',
              'push.force', 'push.start', 'push.end') + group('faults.')

    def __init__(self, **kwargs):
        super().__init__('sim_robot', **kwargs)
        p = self.p
        self.mode = p['clock.mode']
        self.period_ns = int(round(1e9 / p['sim.rate']))
        self.n_steps = int(round(p['sim.duration'] * 1e9 / self.period_ns))
        self.robot = factory.make_robot(p)
        try:
            self.odometer = factory.make_odometer(p, self.robot)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self.link = factory.make_odometry_link(p, np.random.default_rng([p['sim.seed'], 1]))
        if self.link.active and self.mode == 'lockstep':
            raise ParameterError('faults.* need clock.mode realtime or scaled (lockstep waits '
                                 'for an answer to every sample)')
        self.noise = np.asarray(p['sim.odom_noise_std'], dtype=float)
        self.rng = np.random.default_rng(p['sim.seed'])
        self.k = 0
        self._meas_k = self._meas_q = None
        self.u = (0.0, 0.0)
        self.waiting_since = None
        self.started = False
        self.timeouts = 0
        self.resends = 0
        self.stale_cmds = 0
        self.settle_until = None
        self.start_warned = False
        self.done = False
        self.t0_ns = 0
        self.started_ns = 0  # realtime: the system clock at the first step
        msg_type = cmd_vel_type(p['cmd_vel_stamped'])
        subscribe(self, msg_type, 'cmd_vel', self._on_cmd, CONTROL_QOS)
        self.odom_pub = self.create_publisher(Odometry, 'odom', PUBLISH_QOS)
        self.dist_pub = self.create_publisher(TwistStamped, 'disturbance', PUBLISH_QOS)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', PUBLISH_QOS)
        self.msgs = (Odometry(), Odometry(), TwistStamped())
        for m in self.msgs[:2]:
            m.header.frame_id, m.child_frame_id = p['frame_id'], p['child_frame_id']
        self.clock_pub = None
        if self.mode != 'realtime':
            self.clock_pub = self.create_publisher(ClockMsg, '/clock', PUBLISH_QOS)
        self.recorder_ready = not (self.mode == 'lockstep' and p['lockstep.wait_for_recorder'])
        if not self.recorder_ready:
            self.create_subscription(Bool, 'recorder/ready', self._on_recorder_ready,
                                     LATCHED_QOS)
        if self.mode == 'lockstep':
            # Start-up check every 50 ms; then a watchdog reset at every step that fires
            # only when a command is late.
            self.start_timer = self.create_timer(0.05, self._lockstep_start, clock=STEADY)
            self.step_timer = self.create_timer(p['clock.step_timeout'], self._lockstep_tick,
                                                clock=STEADY)
            self.step_timer.cancel()
        else:
            factor = p['clock.rate_factor'] if self.mode == 'scaled' else 1.0
            self.create_timer(self.period_ns * 1e-9 / factor, self._timed_tick, clock=STEADY)
        self.start_wall = STEADY.now().nanoseconds
        self.start_diagnostics(p['diagnostics_period'])
        length = f'{p["sim.duration"]:g} s' if self.n_steps else 'no end'
        self.get_logger().info(
            f'{self.mode} at {p["sim.rate"]:g} Hz, robot {p["robot.model"]}, disturbance '
            f'{p["disturbance.type"]}, {length}')

    DIAGNOSTIC_NAME = 'simulated robot'
    # Its scenario ends while a recorder on a loaded machine may still be seconds behind,
    # and what a reader has not taken is lost with the writer: wait longer.
    ACK_SECONDS = 5.0

    def diagnostic_status(self):
        vals = {'mode': self.mode, 'step': self.k, 'sim_time_s': f'{self._sim_ns() * 1e-9:.3f}',
                'command_timeouts': self.timeouts, 'stale_commands': self.stale_cmds}
        if self.link.active:
            vals.update({f'odom_{k}': v for k, v in self.link.counts.items()})
        if not self.started:
            return DiagnosticStatus.WARN, ('waiting for subscribers' if self.recorder_ready
                                           else 'waiting for subscribers and the recorder'), vals
        if self.n_steps and self.k > self.n_steps:
            return DiagnosticStatus.OK, (f'scenario over at {self.p["sim.duration"]:g} s: '
                                         'publishing nothing'), vals
        return DiagnosticStatus.OK, 'running', vals

    # -- commands ------------------------------------------------------------------------
    def _on_cmd(self, msg):
        v, w = msg.vx, msg.wz
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().warn('non-finite cmd_vel ignored', throttle_duration_sec=1.0)
            return
        if (self.mode == 'lockstep' and msg.stamp_ns is not None
                and msg.stamp_ns != self.t0_ns + self._sim_ns()):
            # A stamped command names the step it answers: a late answer to an earlier
            # step (after a resend) must not drive this one.
            self.stale_cmds += 1
            return
        self.u = (v, w)
        if self.mode == 'lockstep' and self.started and self.waiting_since is not None:
            self._advance_and_publish()

    # -- stepping ------------------------------------------------------------------------
    def _sim_ns(self):
        return self.k * self.period_ns

    def _measured(self):
        """Return the odometry pose of this step (sim.odometry) plus noise, once per step."""
        if self._meas_k != self.k:
            self._meas_k, self._meas_q = self.k, measured(self.odometer(), self.rng, self.noise)
        return self._meas_q

    def _publish_step(self, resend=False):
        """
        Publish /clock (simulated modes), odom, ground_truth and disturbance for this step.

        A lockstep resend (``resend``) repeats only what the nodes answer, /clock and odom:
        the truth of a step is recorded once, whatever the wall clock did.
        """
        t_ns = self._sim_ns()
        if self.mode == 'realtime':
            if not self.started_ns:
                self.started_ns = self.get_clock().now().nanoseconds
            stamp = self.started_ns + t_ns  # the time of this pose (see _timed_tick)
        else:
            stamp = self.t0_ns + t_ns
            self.clock_pub.publish(ClockMsg(clock=ns_to_stamp(stamp)))
        q = self._measured()
        f = self.robot.disturbance.value(t_ns * 1e-9)
        # The same message objects every step (publish serialises at once): building
        # messages is most of the Python time of a lockstep step.
        odom, truth, dist = self.msgs
        # Twist in the body frame (REP-105): what the robot does, disturbance included.
        vx, vy, wz = self.robot.body_velocity(t_ns * 1e-9)
        tw = odom.twist.twist
        tw.linear.x, tw.linear.y, tw.angular.z = float(vx), float(vy), float(wz)
        if self.link.active:  # through the lossy link: what is due now, in arrival order
            self.link.send(stamp, q, t_ns * 1e-9)
            due = self.link.deliver(stamp)
        else:
            due = [(stamp, q)]
        for t_sample, q_sample in due:
            set_stamp(odom.header.stamp, t_sample)
            fill_pose(odom.pose.pose, *q_sample)
            self.odom_pub.publish(odom)
        if resend:
            return
        if self.truth_pub.get_subscription_count():
            set_stamp(truth.header.stamp, stamp)
            fill_pose(truth.pose.pose, *self.robot.q)
            truth.twist = odom.twist
            self.truth_pub.publish(truth)
        self.dist_pub.publish(fill_rates(dist, f, stamp, self.p['frame_id']))

    def _advance_and_publish(self):
        self.robot.step(self._sim_ns() * 1e-9, self.u, self.period_ns * 1e-9)
        self.k += 1
        if self.n_steps and self.k > self.n_steps:
            self._finish()
            return
        self.resends = 0
        self.waiting_since = STEADY.now().nanoseconds
        if self.mode == 'lockstep':
            self.step_timer.reset()
        self._publish_step()
        if self.n_steps and self.k % max(1, int(10e9 // self.period_ns)) == 0:
            self.get_logger().info(f'simulated {self._sim_ns() * 1e-9:.0f} s')

    def _finish(self):
        keep = ('exiting' if self.p['sim.exit_at_end'] else 'publishing nothing more '
                '(sim.exit_at_end:=true exits here, sim.duration:=0 runs without end)')
        self.get_logger().info(f'end of scenario at {self.n_steps * self.period_ns * 1e-9:g} s'
                               f' ({self.timeouts} command time-outs): {keep}')
        self.waiting_since = None
        if self.p['sim.exit_at_end']:
            self.done = True

    def _on_recorder_ready(self, msg):
        self.recorder_ready = self.recorder_ready or bool(msg.data)

    def _ready_to_start(self):
        p = self.p
        waited = (STEADY.now().nanoseconds - self.start_wall) * 1e-9
        # Matched counts at our own publishers: exact, and they follow remapping (a
        # namespaced /clock), unlike a graph query by name.
        clock_subs = self.clock_pub.get_subscription_count() if self.clock_pub else 0
        missing = []
        if self.odom_pub.get_subscription_count() < p['lockstep.min_odom_subscribers']:
            missing.append(f'{p["lockstep.min_odom_subscribers"]} odom subscribers')
        if clock_subs < p['lockstep.min_clock_subscribers']:
            missing.append(f'{p["lockstep.min_clock_subscribers"]} /clock subscribers')
        if not self.recorder_ready:
            missing.append('recorder/ready')
        if missing and waited > p['lockstep.start_timeout']:
            if not self.start_warned:
                self.start_warned = True
                self.get_logger().warn(f'starting after {waited:.0f} s without '
                                       f'{" and ".join(missing)}')
            return True
        return not missing

    def _lockstep_start(self):
        if self.started or not self._ready_to_start():
            return
        if self.settle_until is None:
            # Counts seen from here run ahead of every pair being matched: let discovery
            # settle so that the first messages reach every node and the recorder.
            self.settle_until = STEADY.now().nanoseconds + int(
                self.p['lockstep.settle_time'] * 1e9)
        if STEADY.now().nanoseconds < self.settle_until:
            return
        self.start_timer.cancel()
        self.started = True
        self.waiting_since = STEADY.now().nanoseconds
        self.step_timer.reset()
        self._publish_step()

    def _lockstep_tick(self):
        if self.done or (self.n_steps and self.k > self.n_steps) or self.waiting_since is None:
            self.step_timer.cancel()
            return
        # The watchdog fired: no command for this step within clock.step_timeout.
        if self.resends < self.p['clock.max_resends']:
            self.resends += 1
            self.waiting_since = STEADY.now().nanoseconds
            self._publish_step(resend=True)
            return
        self.timeouts += 1
        self.get_logger().warn(f'no command for step {self.k} within '
                               f'{self.p["clock.step_timeout"]} s: holding the last one',
                               throttle_duration_sec=1.0)
        self._advance_and_publish()

    def _timed_tick(self):
        if self.done or (self.n_steps and self.k > self.n_steps):
            return
        if not self.started:
            self.started = True
            self._publish_step()
            return
        if self.mode == 'realtime':
            # Every period due by now; the robot moves for each (the command held).
            due = (self.get_clock().now().nanoseconds - self.started_ns) // self.period_ns
            for _ in range(int(due) - self.k - 1):
                if self.n_steps and self.k + 1 > self.n_steps:
                    break
                self.robot.step(self._sim_ns() * 1e-9, self.u, self.period_ns * 1e-9)
                self.k += 1
        self._advance_and_publish()


def main(args=None):
    """Run the sim_robot node."""
    return run(SimRobot, args)


if __name__ == '__main__':
    raise SystemExit(main())
