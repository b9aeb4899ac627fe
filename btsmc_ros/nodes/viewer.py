"""
viewer: the package's topics live in Foxglove, over the Foxglove WebSocket protocol.

With a pip-only install there is neither RViz nor the C++ foxglove_bridge; this node is the
live view. Each topic in viewer.topics that appears on the graph becomes a channel with
its ros2msg schema; messages are forwarded as the CDR bytes received, never decoded. It
adds ``/viewer/trajectory`` (nav_msgs/Path: the robot's path so far, from odom) and
``/viewer/reference`` (the reference points the controller tracked, from controller_state:
there whether the reference runs in its own node or inside the controller), beside
``reference_path`` (the reference node's path, forwarded), and ``/viewer/tf``
(tf2_msgs/TFMessage: odom -> the odometry's child frame, from each odometry sample), since
tf2_msgs is not among the PyPI wheels and sim_robot publishes no /tf; Foxglove's 3D panel
takes transforms from any topic of that type. The server listens on viewer.host
(127.0.0.1 unless you choose otherwise: opening it to the network is your decision) and
viewer.port. Open it in the Foxglove app: "Open connection", Foxglove WebSocket,
``ws://localhost:8765``, and import the layout ``config/foxglove_layout.json``.

Needs the ``foxglove-sdk`` package (pip install foxglove-sdk).
"""

from nav_msgs.msg import Path
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from .common import BtsmcNode, LATCHED_QOS, run, STEADY
from .msg_types import message_class
from .. import topics
from ..bags.writer import typestore
from ..core.controller import STATE_FIELDS
from ..core.params import ParameterError

TRAJECTORY = '/viewer/trajectory'
REFERENCE = '/viewer/reference'
TF = '/viewer/tf'
XD, YD = STATE_FIELDS.index('xd'), STATE_FIELDS.index('yd')
VIEW_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def odom_transform(odom):
    """CDR bytes of a tf2_msgs/TFMessage: the odometry's frame to its child, at its pose."""
    store = typestore()
    t = store.types
    h, pose = odom.header, odom.pose.pose
    p, q = pose.position, pose.orientation
    msg = t['tf2_msgs/msg/TFMessage'](transforms=[t['geometry_msgs/msg/TransformStamped'](
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=h.stamp.sec, nanosec=h.stamp.nanosec),
            frame_id=h.frame_id),
        child_frame_id=odom.child_frame_id or 'base_link',
        transform=t['geometry_msgs/msg/Transform'](
            translation=t['geometry_msgs/msg/Vector3'](x=p.x, y=p.y, z=p.z),
            rotation=t['geometry_msgs/msg/Quaternion'](x=q.x, y=q.y, z=q.z, w=q.w)))])
    return bytes(store.serialize_cdr(msg, 'tf2_msgs/msg/TFMessage'))


class Viewer(BtsmcNode):
    PARAMS = ('viewer.host', 'viewer.port', 'viewer.topics', 'viewer.trajectory_length',
              'cmd_vel_stamped')

    def __init__(self, **kwargs):
        super().__init__('viewer', **kwargs)
        try:
            import foxglove
        except ImportError:
            raise ParameterError('viewer needs the foxglove-sdk package: pip install '
                                 'foxglove-sdk') from None
        self.fg = foxglove
        host, port = self.p['viewer.host'], self.p['viewer.port']
        try:
            self.server = foxglove.start_server(name='btsmc_ros', host=host, port=port)
        except Exception as exc:  # noqa: B902 - the SDK raises its own error kinds
            raise ParameterError(f'viewer.port {port} on {host}: cannot listen ({exc})') \
                from None
        self.channels = {}
        self.types = {}   # the type each channel was opened with
        self.subs = {}
        self.forwarded = 0
        self.trajectory = Path()
        self.trajectory.header.frame_id = 'odom'
        self.traj_channel = self._channel(TRAJECTORY, 'nav_msgs/msg/Path')
        self.reference = Path()
        self.reference.header.frame_id = 'odom'
        self.ref_channel = self._channel(REFERENCE, 'nav_msgs/msg/Path')
        self.tf_channel = self._channel(TF, 'tf2_msgs/msg/TFMessage')
        self.wanted = [self.resolve_topic_name(t) for t in self.p['viewer.topics'] if t]
        # The package's own topics have their channels from start-up, so a client that
        # connects first and subscribes at once (the Foxglove app with a layout loaded)
        # finds them; other topics are added once the graph shows their type.
        for topic in self.wanted:
            msgtype = topics.type_of(topic, self.p['cmd_vel_stamped'])
            if msgtype is not None:
                self._open(topic, msgtype)
        self.create_timer(0.5, self._discover, clock=STEADY)
        self.create_timer(0.5, self._publish_trajectory, clock=STEADY)
        self._discover()
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.server.port}')

    def _channel(self, topic, msgtype):
        msgdef, _ = typestore().generate_msgdef(msgtype, ros_version=2)
        schema = self.fg.Schema(name=msgtype, encoding='ros2msg', data=msgdef.encode())
        return self.fg.Channel(topic, message_encoding='cdr', schema=schema)

    def _discover(self):
        """
        Open a channel for each wanted topic once its type is known on the graph.

        A channel opened at start-up with the expected type follows the publishers' type
        when the graph shows another one (cmd_vel as TwistStamped beside a Twist default).
        """
        types = dict(self.get_topic_names_and_types())
        for topic in self.wanted:
            if topic not in types:
                continue
            seen = types[topic][0]
            if topic in self.channels:
                if self.types.get(topic) in (None, seen) or len(types[topic]) > 1:
                    continue
                self.get_logger().info(f'{topic}: published as {seen}, not '
                                       f'{self.types[topic]}: channel re-opened')
                self._close(topic)
            self._open(topic, seen)

    def _open(self, topic, msgtype):
        cls = message_class(msgtype, missing_ok=True)
        if cls is None or msgtype not in typestore().fielddefs:
            self.get_logger().warn(f'{topic}: type {msgtype} not known here, not shown')
            self.channels[topic] = None
            return
        ch = self._channel(topic, msgtype)
        self.channels[topic], self.types[topic] = ch, msgtype
        # A view may drop a sample: best effort matches reliable and best-effort writers. The
        # reference path is published once, transient local: ask for it the same way.
        qos = LATCHED_QOS if topic.endswith('reference_path') else VIEW_QOS
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda raw, ch=ch, topic=topic: self._forward(ch, topic, raw), qos,
            raw=True)

    def _close(self, topic):
        self.destroy_subscription(self.subs.pop(topic))
        self.channels.pop(topic).close()
        self.types.pop(topic, None)

    def _forward(self, ch, topic, raw):
        ch.log(bytes(raw), log_time=self.get_clock().now().nanoseconds)
        self.forwarded += 1
        if topic.endswith('/odom'):
            self._grow_trajectory(raw)
        elif topic.endswith('/controller_state'):
            self._grow_reference(raw)

    def _grow_trajectory(self, raw):
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.serialization import deserialize_message
        m = deserialize_message(raw, Odometry)
        ps = PoseStamped(header=m.header, pose=m.pose.pose)
        self.trajectory.poses.append(ps)
        keep = self.p['viewer.trajectory_length']
        if len(self.trajectory.poses) > keep:
            del self.trajectory.poses[:len(self.trajectory.poses) - keep]
        self.trajectory.header.stamp = m.header.stamp
        self.trajectory.header.frame_id = m.header.frame_id
        self.tf_channel.log(odom_transform(m), log_time=self.get_clock().now().nanoseconds)

    def _grow_reference(self, raw):
        import math
        from geometry_msgs.msg import PoseStamped
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray
        d = deserialize_message(raw, Float64MultiArray).data
        if len(d) <= max(XD, YD) or not (math.isfinite(d[XD]) and math.isfinite(d[YD])):
            return
        ps = PoseStamped()
        ps.header.frame_id = self.trajectory.header.frame_id
        ps.pose.position.x, ps.pose.position.y = float(d[XD]), float(d[YD])
        ps.pose.orientation.w = 1.0
        self.reference.poses.append(ps)
        keep = self.p['viewer.trajectory_length']
        if len(self.reference.poses) > keep:
            del self.reference.poses[:len(self.reference.poses) - keep]
        self.reference.header.frame_id = ps.header.frame_id

    def _publish_trajectory(self):
        now = self.get_clock().now().nanoseconds
        for path, ch in ((self.trajectory, self.traj_channel),
                         (self.reference, self.ref_channel)):
            if path.poses:
                ch.log(serialize_message(path), log_time=now)

    def activity(self):
        return self.forwarded

    def before_exit(self):
        self.server.stop()


def main(args=None):
    """Run the viewer node."""
    return run(Viewer, args)


if __name__ == '__main__':
    raise SystemExit(main())
