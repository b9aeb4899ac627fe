"""
reference: publishes the desired trajectory for the controller and for viewers.

`reference` (nav_msgs/Odometry in `odom`: pose = (x_d, y_d, path heading), twist =
(xd_dot, yd_dot, heading rate)) once per odometry sample with the odometry's stamp
(reference.trigger: odom, the default: exact, deterministic in lockstep), or on a timer
at reference.rate. `reference_path` (nav_msgs/Path, transient local) holds the next
reference.path_duration seconds. Trajectory time starts at the first odometry
(reference.start_on_odom) or at node-clock time reference.t0.
"""

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path

from .common import BtsmcNode, CONTROL_QOS, LATCHED_QOS, PUBLISH_QOS, run
from .convert import fill_pose, fill_reference, ns_to_stamp
from .plan_input import PlanInput
from .wire import subscribe
from ..core import factory
from ..core.params import TRAJECTORY


class ReferenceNode(BtsmcNode):
    PARAMS = TRAJECTORY + ('reference.trigger', 'reference.rate', 'reference.start_on_odom',
                           'reference.path_duration', 'reference.path_resolution', 'frame_id',
                           'diagnostics_period')
    START_ONLY = ('reference.trigger', 'reference.rate', 'reference.start_on_odom',
                  'diagnostics_period')
    DIAGNOSTIC_NAME = 'reference'

    def __init__(self, **kwargs):
        super().__init__('reference', **kwargs)
        self.origin_ns = None
        self.pub = self.create_publisher(Odometry, 'reference', PUBLISH_QOS)
        self.msg = Odometry()
        self.path_pub = self.create_publisher(Path, 'reference_path', LATCHED_QOS)
        subscribe(self, Odometry, 'odom', self._on_odom, CONTROL_QOS)
        self._build()
        self.plan = None
        if self.p['reference.type'] == 'path':
            self.plan = PlanInput(self, self.p, self._on_path)
        if self.p['reference.trigger'] == 'timer':
            self.create_timer(1.0 / self.p['reference.rate'], self._on_timer)
        if not self.p['reference.start_on_odom']:
            self.origin_ns = 0
            self._publish_path()
        self.start_diagnostics(self.p['diagnostics_period'])

    def diagnostic_status(self):
        vals = {'type': self.p['reference.type'], 'trigger': self.p['reference.trigger']}
        if self.origin_ns is None:
            return DiagnosticStatus.WARN, 'waiting for the first odometry', vals
        vals['origin_s'] = f'{self.origin_ns * 1e-9:.3f}'
        return DiagnosticStatus.OK, 'publishing', vals

    def _build(self):
        self.ref = factory.make_reference(self.p)

    def on_parameters_changed(self, names):
        if (self.plan is None) != (self.p['reference.type'] != 'path'):
            raise ValueError('reference.type: to or from path needs a restart (the plan '
                             'subscription is made at start-up)')
        self._build()
        if self.origin_ns is not None:
            self._publish_path()

    def _t_traj(self, t_ns):
        """Time (s) since the origin (first odometry, or node-clock zero); the core applies t0."""
        return (t_ns - self.origin_ns) * 1e-9

    def _publish_at(self, t_ns):
        s = self.ref.sample(self._t_traj(t_ns))
        # One message object, filled each time (publish serialises at once).
        self.pub.publish(fill_reference(self.msg, s, t_ns, self.p['frame_id']))

    def on_time_jump(self, delta_ns):
        if delta_ns < 0 and self.p['reference.start_on_odom']:
            self.origin_ns = None  # the trajectory starts again at the next odometry

    def _on_path(self, msg, path):
        self.ref = path
        self.origin_ns = self.plan.odom.stamp_ns
        self.get_logger().info(f'new path: {len(msg.poses)} poses, {path.duration:.1f} s')
        self._publish_path()

    def _on_odom(self, msg):
        if self.plan is not None:
            self.plan.odometry(msg)
        t_ns = msg.stamp_ns
        if self.origin_ns is not None and t_ns < self.origin_ns:
            self.on_time_jump(t_ns - self.origin_ns)
        if self.origin_ns is None:
            self.origin_ns = t_ns
            self.get_logger().info(f'trajectory {self.p["reference.type"]} starts at the first '
                                   f'odometry, t = {t_ns * 1e-9:.3f} s')
            self._publish_path()
        if self.p['reference.trigger'] == 'odom':
            self._publish_at(t_ns)

    def _on_timer(self):
        if self.origin_ns is not None:
            self._publish_at(self.get_clock().now().nanoseconds)

    def _publish_path(self):
        p = self.p
        path = Path()
        path.header.frame_id = p['frame_id']
        path.header.stamp = ns_to_stamp(self.origin_ns)
        n = int(p['reference.path_duration'] / p['reference.path_resolution']) + 1
        for i in range(n):
            t_ns = self.origin_ns + int(round(i * p['reference.path_resolution'] * 1e9))
            s = self.ref.sample(self._t_traj(t_ns))
            ps = PoseStamped()
            ps.header.frame_id = p['frame_id']
            ps.header.stamp = ns_to_stamp(t_ns)
            fill_pose(ps.pose, s.pos[0], s.pos[1], s.heading)
            path.poses.append(ps)
        self.path_pub.publish(path)


def main(args=None):
    """Run the reference node."""
    return run(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
