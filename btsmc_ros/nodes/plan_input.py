"""
A planner's path on ``plan`` (nav_msgs/Path), as the controller and the reference node take it.

Planners publish latched (transient local: Nav2's planner server) or volatile (a script
with ``ros2 topic pub``); one reader of each kind matches both, so each path arrives
once or twice and is taken once. A path that arrives before the first odometry waits
for it: the new reference starts where the robot is, at its speed.
"""

from nav_msgs.msg import Path
from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import Bool

from .common import CONTROL_QOS, LATCHED_QOS
from .convert import path_from_plan, stamp_ns


def plan_key(msg):
    """Return what tells two paths apart: stamp, frame and every pose's position."""
    return (stamp_ns(msg.header.stamp), msg.header.frame_id,
            tuple((p.pose.position.x, p.pose.position.y) for p in msg.poses))


class PlanInput:
    """
    Subscribes ``plan`` on ``node`` and calls ``on_path(msg, path)`` once per new path.

    ``path`` is the PathReference from where the robot is (``p``: the node's parameters);
    a path in another frame is logged as an error and dropped. ``odometry(msg)`` must be
    called with each odometry message. With ``goal_topic``, ``goal_reached`` (latched
    std_msgs/Bool, what a script waits for) is false from each new path on until
    ``announce(True)``.
    """

    def __init__(self, node, p, on_path, goal_topic=False):
        self.node, self.p, self.on_path = node, p, on_path
        self.key = None
        self.waiting = None
        self.odom = None
        self.goal = False
        self.goal_pub = None
        self.closed = False
        if goal_topic:
            self.goal_pub = node.create_publisher(Bool, 'goal_reached', LATCHED_QOS)
            self.goal_pub.publish(Bool(data=False))
        # Two readers, so that a transient-local and a volatile planner both match; each
        # publisher is incompatible with one of them by design: no warning for that.
        quiet = SubscriptionEventCallbacks(incompatible_qos=self._incompatible)
        node.create_subscription(Path, 'plan', self._on_plan, LATCHED_QOS,
                                 event_callbacks=quiet)
        node.create_subscription(Path, 'plan', self._on_plan, CONTROL_QOS,
                                 event_callbacks=quiet)

    def close(self):
        """Take no more plans: the node destroys these entities (lifecycle cleanup)."""
        self.closed = True

    def _incompatible(self, event):
        self.node.get_logger().debug(f'plan: a publisher matches the other reader ({event})')

    def _on_plan(self, msg):
        if self.closed:
            return  # taken by the executor before the cleanup
        key = plan_key(msg)
        if key == self.key:
            return  # the same path through the other reader
        self.key = key
        if self.odom is None:
            self.waiting = msg
            return
        self.waiting = None
        try:
            path = path_from_plan(msg, self.odom, self.p)
        except ValueError as exc:
            self.node.get_logger().error(str(exc))
            return
        self.on_path(msg, path)
        self.goal = False
        if self.goal_pub is not None:
            self.goal_pub.publish(Bool(data=False))  # a new path: not there yet

    def announce(self, reached):
        """Publish and log goal_reached when it changes."""
        if reached == self.goal or self.goal_pub is None:
            return
        self.goal = reached
        self.goal_pub.publish(Bool(data=reached))
        held = {'along': 'holding it along the heading',
                'heading': 'holding it along the last leg, and its heading'}.get(
                    self.p['reference.goal_hold'], 'at rest, publishing zero')
        self.node.get_logger().info(f'goal reached: {held}' if reached
                                    else 'pushed off the goal: driving back to it')

    def odometry(self, msg):
        """Note where the robot is; a path that waited for it is taken now."""
        self.odom = msg
        if self.waiting is not None:
            plan, self.waiting, self.key = self.waiting, None, None
            self._on_plan(plan)
