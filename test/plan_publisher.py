"""
Publish a nav_msgs/Path on plan (transient local) and wait for goal_reached; print the result.

Run by test_path_dds.py: ``python plan_publisher.py X,Y[,YAW] ... [--then X,Y ...]``
(a YAW sets the heading of that pose: the goal heading on the last). Each
``--then`` group replaces the path 2 s after the one before, or once its goal is reached when
the group is empty (an empty path); a ``--next`` group follows once the goal is reached.
Paths are published once the controller answers odometry (a cmd_vel has come).
Exits 0 once goal_reached is true for the last path (printing the last odometry position),
or, when the last path is empty, after 2 s with goal_reached false; 1 otherwise (60 s).
"""

import math
import sys
import time

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool


def main():
    """Publish the path, wait for the goal."""
    groups, after_goal = [[]], [False]
    for a in sys.argv[1:]:
        if a in ('--then', '--next'):
            groups.append([])
            after_goal.append(a == '--next')
        else:
            groups[-1].append(tuple(float(v) for v in a.split(',')))  # x,y or x,y,yaw
    rclpy.init()
    node = rclpy.create_node('plan_publisher')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(Path, 'plan', latched)
    state = {'goal': False, 'odom': None, 'cmd': None}

    def on_goal(m):
        if m.data and not state['goal']:
            state['goal_at'] = time.monotonic()
        state['goal'] = m.data

    node.create_subscription(Bool, 'goal_reached', on_goal, latched)
    node.create_subscription(Odometry, 'odom', lambda m: state.update(odom=m), 10)
    node.create_subscription(Twist, 'cmd_vel', lambda m: state.update(cmd=m), 10)

    def path_msg(pts, k):
        msg = Path()
        msg.header.frame_id = 'odom'
        msg.header.stamp.sec = k  # tells the paths apart
        for x, y, *yaw in pts:
            ps = PoseStamped()
            ps.header.frame_id = 'odom'
            ps.pose.position.x, ps.pose.position.y = x, y
            # No yaw: an all-zero quaternion, any heading at the goal.
            ps.pose.orientation.w = math.cos(0.5 * yaw[0]) if yaw else 0.0
            ps.pose.orientation.z = math.sin(0.5 * yaw[0]) if yaw else 0.0
            msg.poses.append(ps)
        return msg

    end = time.monotonic() + 60.0
    # Wait for the controller's commands (it answers odometry, so it has the robot's
    # pose: discovery between the robot and the controller can take seconds) and for its
    # two plan readers (latched and volatile), so that each path is taken when sent.
    while (state['odom'] is None or state['cmd'] is None or
           pub.get_subscription_count() < 2) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    for k, pts in enumerate(groups):
        state['goal'] = False
        pub.publish(path_msg(pts, k + 1))
        print(f'published path {k + 1} ({len(pts)} poses) to {pub.get_subscription_count()} '
              f'readers, goal_reached={state["goal"]}', flush=True)
        t0 = time.monotonic()
        last = k == len(groups) - 1
        # Wait for this path's goal when it is the last, an empty path or --next follows
        # it; otherwise replace it after 2 s.
        wait_goal = bool(pts) and (last or not groups[k + 1] or after_goal[k + 1])
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
            if wait_goal:
                if state['goal'] and time.monotonic() - state['goal_at'] > 0.5:
                    break  # at rest at the goal for 0.5 s
            elif time.monotonic() - t0 > 2.0:
                break
    o = state['odom']
    p = o.pose.pose.position if o else None
    print(f'goal_reached={state["goal"]} after {time.monotonic() - t0:.1f} s at '
          f'{p.x if p else float("nan"):.4f},{p.y if p else float("nan"):.4f}', flush=True)
    return 0 if state['goal'] == bool(groups[-1]) else 1


if __name__ == '__main__':
    sys.exit(main())
