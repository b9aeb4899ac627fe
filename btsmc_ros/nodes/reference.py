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
from .convert import fill_reference, ns_to_stamp, path_from_plan, quat_of_yaw, stamp_ns
from ..core import factory

REFERENCE_PARAMS = ('reference.type', 'reference.t0', 'reference.start', 'reference.heading',
                    'reference.speed', 'reference.center', 'reference.radius',
                    'reference.omega', 'reference.phase', 'reference.size',
                    'reference.waypoints_file', 'reference.accel', 'reference.lateral_accel',
                    'reference.corner_radius', 'reference.goal_tolerance')


class ReferenceNode(BtsmcNode):
    PARAMS = REFERENCE_PARAMS + ('reference.trigger', 'reference.rate',
                                 'reference.start_on_odom', 'reference.path_duration',
                                 'reference.path_resolution', 'frame_id', 'diagnostics_period')
    DIAGNOSTIC_NAME = 'reference'

    def __init__(self, **kwargs):
        super().__init__('reference', **kwargs)
        self.origin_ns = None
        self.pub = self.create_publisher(Odometry, 'reference', PUBLISH_QOS)
        self.path_pub = self.create_publisher(Path, 'reference_path', LATCHED_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, CONTROL_QOS)
        self.odom_msg = None
        if self.p['reference.type'] == 'path':
            # A planner's path, latched or volatile (one reader each); see the controller.
            self.create_subscription(Path, 'plan', self._on_plan, LATCHED_QOS)
            self.create_subscription(Path, 'plan', self._on_plan, CONTROL_QOS)
            self.plan_key = None
        self.pending_plan = None
        self._build()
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
        self._build()
        if self.origin_ns is not None:
            self._publish_path()

    def _t_traj(self, t_ns):
        """Time (s) since the origin (first odometry, or node-clock zero); the core applies t0."""
        return (t_ns - self.origin_ns) * 1e-9

    def _publish_at(self, t_ns):
        s = self.ref.sample(self._t_traj(t_ns))
        self.pub.publish(fill_reference(Odometry(), s, ns_to_stamp(t_ns), self.p['frame_id']))

    def on_time_jump(self, delta_ns):
        if delta_ns < 0 and self.p['reference.start_on_odom']:
            self.origin_ns = None  # the trajectory starts again at the next odometry

    def _on_plan(self, msg):
        key = (stamp_ns(msg.header.stamp), len(msg.poses))
        if key == self.plan_key:
            return  # the same path through the other reader
        self.plan_key = key
        if self.odom_msg is None:
            self.pending_plan = msg  # it starts where the robot is: at the first odometry
            return
        self.pending_plan = None
        try:
            self.ref = path_from_plan(msg, self.odom_msg, self.p)
        except ValueError as exc:
            self.get_logger().error(str(exc))
            return
        self.origin_ns = stamp_ns(self.odom_msg.header.stamp)
        self.get_logger().info(f'new path: {len(msg.poses)} poses, {self.ref.duration:.1f} s')
        self._publish_path()

    def _on_odom(self, msg):
        self.odom_msg = msg
        if self.pending_plan is not None:
            plan, self.plan_key = self.pending_plan, None
            self._on_plan(plan)
        t_ns = stamp_ns(msg.header.stamp)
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
            ps.pose.position.x = float(s.pos[0])
            ps.pose.position.y = float(s.pos[1])
            ps.pose.orientation = quat_of_yaw(s.heading)
            path.poses.append(ps)
        self.path_pub.publish(path)


def main(args=None):
    """Run the reference node."""
    return run(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
