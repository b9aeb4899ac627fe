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
while a sample is overdue (1.5 periods) the law runs once a period on the pose predicted
from the last sample and the commands since (odom_gap.coast); odometry older than
odom_timeout (node clock) gives zero velocity until it comes back, and then the
controller resumes from rest (the learned disturbance kept); a
non-finite command is never sent. Services ~/reset (std_srvs/Trigger) and ~/enable
(std_srvs/SetBool). /diagnostics reports phase, gain and |s|/eps per channel, counts and
the loop rate.

managed:=true makes it a lifecycle node (rclpy.lifecycle): unconfigured at start; configure
creates the subscriptions, publishers, services and timers (odometry taken, nothing sent),
activate starts the commands, deactivate sends one zero and then nothing, cleanup destroys
what configure made, shutdown ends the process. Without it the node configures and
activates itself at start-up, through the same transitions.
"""


import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.qos_overriding_options import QoSOverridingOptions
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger

from .common import BtsmcNode, log_at, PUBLISH_QOS, run
from .control_inputs import ControlInputs
from .convert import cmd_vel, cmd_vel_type, odom_state, reference_sample
from .loop_report import diagnostic_values, state_row
from .plan_input import PlanInput
from .. import topics
from ..core.controller import STATE_FIELDS
from ..core.factory import apply_dynamic, DYNAMIC, make_tracking_loop
from ..core.health import LEVEL_NAMES
from ..core.params import CONTROL_TUNING, TRAJECTORY
from ..core.step_stats import StepStats

COUNTS = ('invalid_odom', 'nonfinite_cmd', 'stale_reference', 'steps')
QUIET = ('disabled', 'waiting for a path')  # zero sent, nothing wrong
LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


class ControllerNode(LifecycleNodeMixin, BtsmcNode):
    PARAMS = CONTROL_TUNING + TRAJECTORY + (
        'observer.source', 'observer.max_tau', 'reference.source', 'odom_timeout',
        'input_wait', 'expected_rate', 'diagnostics_period', 'diagnostics.band_time',
        'diagnostics.limited_share', 'diagnostics.error_limit', 'frame_id', 'child_frame_id',
        'cmd_vel_stamped', 'publish_state', 'odom_gap.coast', 'odom_jump.action',
        'odom_jump.distance', 'odom_jump.angle', 'managed')
    # The command's type, the diagnostics timer, the matcher's wait: built once.
    START_ONLY = ('cmd_vel_stamped', 'diagnostics_period', 'input_wait', 'managed')
    DIAGNOSTIC_NAME = topics.CONTROLLER_DIAGNOSTIC

    def __init__(self, **kwargs):
        BtsmcNode.__init__(self, 'controller', **kwargs)
        managed = self.p['managed']
        # The lifecycle state machine always; its services only when managed.
        LifecycleNodeMixin.__init__(self, enable_communication_interface=managed)
        self.enabled = True
        self.active = False
        self.loop = None
        self._made = None  # what configure created, for cleanup
        if managed:
            self.get_logger().info('managed: unconfigured; configure and activate through '
                                   '~/change_state')
            return
        for step in (self.trigger_configure, self.trigger_activate):
            if step() != TransitionCallbackReturn.SUCCESS:
                raise self._failure or RuntimeError('start-up failed')

    # -- lifecycle -------------------------------------------------------------------------
    _failure = None

    def _entities(self):
        return {'publisher': list(self.publishers), 'subscription': list(self.subscriptions),
                'service': list(self.services), 'timer': list(self.timers)}

    def _configure(self):
        before = self._entities()
        self.counts = dict.fromkeys(COUNTS, 0)
        self.loop = None
        self._build()  # disabled until activated
        self.odom_msg = self.out = self.last_cmd = None
        self.stats = StepStats()
        # qos_overrides./cmd_vel.publisher.* sets the command's QoS from a params file.
        stamped = self.p['cmd_vel_stamped']
        self.cmd_pub = self.create_publisher(
            cmd_vel_type(stamped), 'cmd_vel', PUBLISH_QOS,
            qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.cmd_msg = cmd_vel_type(stamped)()
        self.state_pub = self.create_publisher(Float64MultiArray, 'controller_state',
                                               PUBLISH_QOS)
        n = len(STATE_FIELDS)
        self.state_msg = Float64MultiArray()
        self.state_msg.layout.dim = [MultiArrayDimension(label=','.join(STATE_FIELDS),
                                                         size=n, stride=n)]
        self.plan = None
        if self.p['reference.type'] == 'path':
            self.plan = PlanInput(self, self.p, self._on_path, goal_topic=True)
        self.inputs = ControlInputs(self, self.p, self._on_arrival, self._compute)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/enable', self._on_enable)
        # Half an odometry period: a late sample is coasted over within half a period.
        self.create_timer(min(0.05, self.p['odom_timeout'] / 2.0,
                              0.5 / self.p['expected_rate']), self._check_timeout)
        self.start_diagnostics(self.p['diagnostics_period'])
        after = self._entities()
        self._made = {k: [e for e in after[k] if all(e is not b for b in before[k])]
                      for k in after}

    def _transition(self, name, work):
        """Run one transition's work; log and keep a failure (rclpy only returns ERROR)."""
        try:
            work()
        except Exception as exc:  # noqa: B902 - reported, then the transition fails
            self._failure = exc
            self.get_logger().error(f'{name} failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        if self.p['managed']:
            self.get_logger().info(f'{name}: done')
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state):
        """Create the loop, subscriptions, publishers, services and timers (inactive)."""
        return self._transition('configure', self._configure)

    def on_activate(self, state):
        """Start answering odometry with commands (the loop starts from rest)."""
        def work():
            self.active = True
            self.loop.set_enabled(self.enabled)
        return self._transition('activate', work)

    def on_deactivate(self, state):
        """Send one zero command, then nothing until activated again."""
        def work():
            self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)
            self.active = False
            self.loop.set_enabled(False)
        return self._transition('deactivate', work)

    def on_cleanup(self, state):
        """Destroy what configure created: back to parameters only."""
        return self._transition('cleanup', self._cleanup)

    def on_shutdown(self, state):
        """Zero if active, then end the process (run_nodes destroys the node)."""
        def work():
            if self.active:
                self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)
                self.active = False
                if self.loop is not None:
                    self.loop.set_enabled(False)
            # Nothing destroyed here: a callback already queued may still run before the
            # process ends (it finds the node inactive), and the zero must outlive its
            # publisher's acknowledgements, which run_nodes waits for at exit.
            self.done = True
        return self._transition('shutdown', work)

    def _cleanup(self):
        if self._made is None:
            return
        # A callback the executor took before the entities are destroyed still runs after
        # it: the inputs drop theirs; the node's own callbacks below find no loop.
        self.inputs.close()
        if self.plan is not None:
            self.plan.close()
        destroy = {'publisher': self.destroy_publisher, 'timer': self.destroy_timer,
                   'subscription': self.destroy_subscription,
                   'service': self.destroy_service}
        for kind, items in self._made.items():
            for e in items:
                destroy[kind](e)
        self._made = None
        self.loop = None

    def before_exit(self):
        """Leave the robot at rest: one zero command if this node was commanding it."""
        if self.active and self.last_cmd is not None:
            self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)

    def _build(self):
        old = self.loop
        self.loop = make_tracking_loop(self.p, observer=self.p['observer.source'] != 'none')
        self.loop.set_enabled(self.enabled and self.active)
        if old is not None:  # what arrived (and the counts) outlive a parameter change
            self.loop.watch.take_over(old.watch)

    def on_parameters_changed(self, names):
        if self.loop is None:
            return  # unconfigured: configure reads them
        if 'reference.type' in names and (self.plan is None) != (self.p['reference.type'] !=
                                                                 'path'):
            raise ValueError('reference.type: to or from path needs a restart (the plan '
                             'subscription is made at start-up)')
        if set(names) <= set(DYNAMIC):
            apply_dynamic(self.loop, self.p)
            self.get_logger().info(f'parameters {names} applied (nothing reset)')
            return
        if self.active and self.enabled:
            # A rebuilt loop starts its gains, observer and integral from zero: under way,
            # a jump in the command. Taken only while the robot is not commanded.
            others = [n for n in names if n not in DYNAMIC]
            raise ValueError(f'{", ".join(others)}: taken only while the controller does not '
                             'command the robot (~/enable false, or deactivated when '
                             'managed), since the loop then starts again from zero; the '
                             f'ones applied under way: {", ".join(DYNAMIC)}')
        self._build()
        self.get_logger().info(f'parameters {names} applied while not commanding: gains and '
                               'observer start from zero')

    # -- inputs --------------------------------------------------------------------------
    def _on_path(self, msg, path):
        last = self.loop.watch.last_ns
        self.loop.set_reference(path, None if last is None else last * 1e-9)
        ref = self.loop.ref
        self.get_logger().info(
            'empty path: stopping' if ref.empty else
            f'new path: {len(msg.poses)} poses, {ref.length:.2f} m, {ref.duration:.1f} s')

    def _on_arrival(self, msg, q):
        """Check an odometry sample as it arrives (core/odometry_watch.py); True: step it."""
        self.odom_msg = msg
        if self.plan is not None:
            self.plan.odometry(msg)
        a = self.loop.arrive(msg.stamp_ns, q, msg.frame_id,
                             self.get_clock().now().nanoseconds, self.last_cmd is not None)
        if a.action == 'refuse':
            self._reject(a.why)
        elif a.action == 'drop':
            self.get_logger().info(a.why, throttle_duration_sec=5.0)
        elif a.action == 'same':  # a lockstep resend: the same answer, nothing recomputed
            self.cmd_pub.publish(self.last_cmd)
        elif a.clean:  # at arrival, so the matcher's stores are reset with the loop
            self.inputs.match.clear(forget_latest=a.restart)
        self._log_events()
        return a.action == 'step'

    def _reject(self, why, counter='invalid_odom'):
        """Zero for a sample refused on arrival (the loop has stopped already)."""
        self.counts[counter] += 1
        self.get_logger().warn(f'{why}: zero velocity', throttle_duration_sec=1.0)
        if self.loop.watch.last_ns is not None:
            self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)

    def _log_events(self):
        for level, text in self.loop.events:
            log_at(self.get_logger(), level, text)
        self.loop.events.clear()

    # -- the control step ----------------------------------------------------------------
    def _compute(self, t_ns, q, f_ext, rmsg):
        ref_ext = None
        match = self.inputs.match
        if match.need_estimate and f_ext is None:
            f_ext = np.zeros(3)  # no estimate yet: none
        if match.need_reference:
            why, counter = None, 'stale_reference'
            if rmsg is None:
                why, counter = 'no reference received yet', 'invalid_odom'
            elif abs(rmsg.stamp_ns - t_ns) * 1e-9 > self.p['odom_timeout']:
                why = 'reference is stale'
            if why:
                self.loop.refuse_ns(t_ns, why)
                return self._reject(why, counter)
            ref_ext = reference_sample(rmsg, t_ns)
        step = self.loop.step_ns(t_ns, q, f_ext, ref_ext)
        self._log_events()
        if self.plan is not None:
            self.plan.announce(self.loop.goal_reached)
        if not step.ok:
            if step.status == 'non-finite command':
                self.counts['nonfinite_cmd'] += 1
            if step.status not in QUIET:
                self.get_logger().warn(f'{step.status}: zero velocity',
                                       throttle_duration_sec=1.0)
            return self._publish_cmd(0.0, 0.0, t_ns)
        self._publish_cmd(step.v, step.omega, t_ns)
        # What this node adds: odometry arrival (or the last awaited input) to cmd_vel sent.
        arrived = max(self.inputs.rx_ns, self.inputs.input_ns)
        self.stats.step((time.perf_counter_ns() - arrived) * 1e-3)
        self.counts['steps'] += 1
        self._answered(step, t_ns)

    def _answered(self, step, t_ns):
        """Record a command of the law's: the last output, its health, controller_state."""
        self.out = step.out or self.out
        h = self.loop.health
        if h.changed:
            log_at(self.get_logger(), h.level, f'tracking {LEVEL_NAMES[h.level]}: {h.message}'
                   if h.level else 'tracking OK again')
        if self.p['publish_state'] and self.active:
            self.state_msg.data = [float(x) for x in state_row(self.loop, t_ns * 1e-9, step)]
            self.state_pub.publish(self.state_msg)

    def _publish_cmd(self, v, omega, t_ns):
        if not self.active:
            return  # an inactive managed node is silent
        # One message object, filled each time (publish serialises at once).
        self.last_cmd = cmd_vel(v, omega, self.p['cmd_vel_stamped'], t_ns,
                                self.p['child_frame_id'], self.cmd_msg)
        self.cmd_pub.publish(self.last_cmd)

    def on_time_jump(self, delta_ns):
        if delta_ns < 0 and self.loop is not None:
            self.loop.watch.clock_jumped()
            self.loop.clean_start(f'clock jumped back {-delta_ns * 1e-9:.3f} s', True)
            self.inputs.match.clear(forget_latest=True)
            self._log_events()

    def _check_timeout(self):
        if not self.active:
            return
        late = self.loop.overdue(self.get_clock().now().nanoseconds)
        if late is not None:  # (never had odometry: publish nothing)
            if late[1]:
                why = self.loop.watch.refused
                what = (f'no usable odometry for {late[0]:.2f} s (it arrives, refused: '
                        f'{why})' if why else f'no odometry for {late[0]:.2f} s')
                self.get_logger().warn(f'{what} (odom_timeout {self.p["odom_timeout"]} s): '
                                       'zero velocity')
            self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)
            return
        coasted = self.loop.tick(self.get_clock().now().nanoseconds)
        if coasted is not None:  # a sample overdue: the law on the predicted pose
            t_ns, step = coasted
            self._publish_cmd(step.v, step.omega, t_ns)
            self._answered(step, t_ns)
            self._log_events()

    # -- services and diagnostics ---------------------------------------------------------
    def _on_reset(self, request, response):
        if self.loop is None:
            response.success, response.message = False, 'unconfigured'
            return response
        self.loop.reset('reset requested')
        self.inputs.match.clear()
        self._log_events()
        response.success, response.message = True, 'gains and observer reset'
        return response

    def _on_enable(self, request, response):
        if self.loop is None:
            response.success, response.message = False, 'unconfigured'
            return response
        self.enabled = bool(request.data)
        self.loop.set_enabled(self.enabled and self.active)
        if not self.enabled:
            self._publish_cmd(0.0, 0.0, self.get_clock().now().nanoseconds)
        response.success = True
        response.message = 'enabled' if self.enabled else 'disabled: zero velocity'
        self.get_logger().info(response.message)
        return response

    def diagnostic_status(self):
        if self.loop is None:
            return DiagnosticStatus.OK, 'unconfigured (lifecycle): no commands', {}
        counts = {**self.counts, 'input_waits': self.inputs.waits}
        vals = {k: str(v) for k, v in counts.items()}
        vals.update(self.stats.values(self.get_clock().now().nanoseconds))
        vals.update(enabled=str(self.enabled), **self.inputs.sources())
        q = None if self.odom_msg is None else odom_state(self.odom_msg)
        vals.update(diagnostic_values(self.loop, q, self.out))
        watch = self.loop.watch
        if not self.active:
            return DiagnosticStatus.OK, 'inactive (lifecycle): no commands', vals
        if watch.stale:
            why = f' (arriving, refused: {watch.refused})' if watch.refused else ''
            return DiagnosticStatus.ERROR, f'odometry timed out{why}: stopped', vals
        if watch.last_rx is None:
            return DiagnosticStatus.WARN, 'waiting for odometry', vals
        level, message = self.loop.status()
        return LEVELS[level], message, vals


def main(args=None):
    """Run the controller node."""
    return run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
