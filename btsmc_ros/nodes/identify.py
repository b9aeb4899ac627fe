"""
identify: excite the robot for a short while, fit its command path, write a params file.

Subscribes `odom`, publishes `cmd_vel` (as the controller: Twist, or TwistStamped with
cmd_vel_stamped). Once per odometry sample it sends the excitation's command
(core/excitation.py: steps in v, then turns in place, both ways, within limits.*), for
identify.duration seconds of odometry time and one second at rest after; then fits delay,
lag and gain per channel (core/identification.py), writes identify.output and exits 0.

Safety: nothing is sent before the first odometry; each sample goes through the
controller's validity policy (core/odometry_watch.py): one it refuses (not finite, another
frame than frame_id, a stamp that does not advance while the pose moves), a time jump, or
none for odom_timeout (steady clock) sends zero and exits 1 without a file; a late or
repeated sample is skipped; Ctrl-C sends zero and exits 130. Run it where the robot may
move about half a metre and turn on the spot.
"""

from pathlib import Path

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.qos_overriding_options import QoSOverridingOptions

from .common import BtsmcNode, CONTROL_QOS, log_at, PUBLISH_QOS, run, STEADY
from .convert import cmd_vel, cmd_vel_type, odom_state
from .wire import subscribe
from ..core import identification
from ..core.excitation import Excitation
from ..core.factory import make_limits, params_file
from ..core.health import OK, WARN
from ..core.odometry_watch import OdometryWatch
from ..core.params import group

SETTLE_S = 1.0  # s at rest after the excitation, recorded too


class IdentifyNode(BtsmcNode):
    PARAMS = group('limits.', 'identify.') + (
        'expected_rate', 'observer.K2', 'observer.K3', 'odom_timeout', 'cmd_vel_stamped',
        'frame_id', 'child_frame_id')

    def __init__(self, **kwargs):
        super().__init__('identify', **kwargs)
        p = self.p
        self.exit_code = 130  # until the fit is written: interrupted
        self.limits = make_limits(p)
        self.excitation = Excitation(p['identify.duration'],
                                     p['identify.amplitude'] * p['limits.v_max'],
                                     p['identify.amplitude'] * p['limits.omega_max'])
        self.cmd_pub = self.create_publisher(cmd_vel_type(p['cmd_vel_stamped']), 'cmd_vel',
                                             PUBLISH_QOS)
        subscribe(self, Odometry, 'odom', self._on_odom, CONTROL_QOS,
                  qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.t_odom, self.q, self.u = [], [], []
        self.watch = OdometryWatch(p['frame_id'], p['odom_timeout'])
        self.waited = STEADY.now().nanoseconds
        self.create_timer(0.05, self._watchdog, clock=STEADY)
        self.get_logger().info(
            f'waiting for odometry: then {p["identify.duration"]:g} s of steps up to '
            f'{self.excitation.v_amp:g} m/s and {self.excitation.omega_amp:g} rad/s; keep '
            'half a metre clear around the robot')

    def _send(self, v, omega, t_ns):
        self.cmd_pub.publish(cmd_vel(v, omega, self.p['cmd_vel_stamped'], t_ns,
                                     self.p['child_frame_id']))

    def _stop(self, code, why):
        self._send(0.0, 0.0, self.t_odom[-1] if self.t_odom else 0)
        self.get_logger().error(f'{why}: zero velocity, no file written')
        self.exit_code, self.done = code, True

    def _on_odom(self, msg):
        if self.done:
            return
        q = odom_state(msg)
        t_ns = msg.stamp_ns
        a = self.watch.arrive(t_ns, q, msg.frame_id, STEADY.now().nanoseconds)
        if a.action == 'refuse' or a.restart:
            self._stop(1, a.why or a.clean)
            return
        if a.action != 'step':
            return  # late, or the same sample again: answered already
        self.watch.stepped(t_ns)
        if not self.t_odom:
            self.get_logger().info('odometry: starting the excitation')
        t = (t_ns - self.t_odom[0]) * 1e-9 if self.t_odom else 0.0
        # The first command is rate-limited as if a sample had passed: no step from rest.
        tau = (t_ns - self.t_odom[-1]) * 1e-9 if self.t_odom else 1.0 / self.p['expected_rate']
        v, w = self.excitation.command(t)
        u_prev = self.u[-1] if self.u else (0.0, 0.0)
        v, w, _ = self.limits.apply(v, w, u_prev[0], u_prev[1], tau)
        self.t_odom.append(t_ns)
        self.q.append(q)
        self.u.append((v, w))
        self._send(v, w, t_ns)
        if t >= self.excitation.duration + SETTLE_S:
            self._finish()

    def _finish(self):
        self._send(0.0, 0.0, self.t_odom[-1])
        t = np.array(self.t_odom, dtype=np.int64)
        rec = identification.Recording(t_odom=t, q=np.array(self.q), t_cmd=t.copy(),
                                       u=np.array(self.u))
        log = self.get_logger()
        try:
            ident = identification.identify(rec)
        except ValueError as exc:
            self._stop(1, f'the fit failed: {exc}')
            return
        for line in identification.summary(ident):
            log_at(log, WARN if line.startswith('WARNING') else OK, line)
        why = identification.untrusted(ident)
        if why:
            self._stop(1, why)
            return
        text, _ = params_file(ident, self.p, 'the identify node')
        out = Path(self.p['identify.output'])
        out.write_text(text)
        log.info(f'wrote {out.resolve()}')
        self.exit_code, self.done = 0, True

    def _watchdog(self):
        if self.done:
            return
        now = STEADY.now().nanoseconds
        if self.watch.last_rx is None:
            if now - self.waited > 5e9:
                self.waited = now
                self.get_logger().warn('no odometry yet on '
                                       f'{self.resolve_topic_name("odom")}')
            return
        late = self.watch.overdue(now)
        if late is not None:
            self._stop(1, f'no odometry for {late[0]:.2f} s (odom_timeout '
                          f'{self.p["odom_timeout"]:g} s)')

    def before_exit(self):
        if self.t_odom:
            self._send(0.0, 0.0, self.t_odom[-1])
        if self.exit_code == 130:
            sent = 'zero velocity, ' if self.t_odom else ''
            self.get_logger().warn(f'interrupted: {sent}no file written')


def main(args=None):
    """Run the identify node."""
    return run(IdentifyNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
