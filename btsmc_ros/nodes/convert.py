"""
Conversions between ROS 2 messages and the core's plain numbers.

Times are kept as integer nanoseconds where they are compared, so lockstep stamps match
exactly; the core receives seconds as float. Received odometry and velocities come as
`wire.Odom` / `wire.Velocity` (read from the raw bytes); outgoing messages are filled in
place.
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
import numpy as np

from ..core.model import yaw_from_quaternion
from ..core.references import ReferenceSample


def stamp_ns(stamp):
    """builtin_interfaces/Time -> int nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns):
    """Int nanoseconds -> builtin_interfaces/Time."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def set_stamp(stamp, ns):
    """Set a builtin_interfaces/Time in place to int nanoseconds ns; return it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp


def yaw_of(q):
    """Yaw (rad) of a geometry_msgs/Quaternion (REP-103: rotation about z)."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


def fill_pose(pose, x, y, yaw):
    """Set a geometry_msgs/Pose to position (x, y, 0) (m) and heading yaw (rad); return it."""
    pose.position.x, pose.position.y = float(x), float(y)
    o = pose.orientation  # in place: no new message object
    o.x = o.y = 0.0
    o.z, o.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return pose


def cmd_vel_type(stamped):
    """Return the cmd_vel type: TwistStamped (Jazzy's diff_drive_controller) or Twist."""
    return TwistStamped if stamped else Twist


def cmd_vel(v, omega, stamped, t_ns=None, frame_id='', msg=None):
    """
    Return a cmd_vel: linear.x = v (m/s), angular.z = omega (rad/s); stamped if asked.

    ``t_ns``: the stamp (int ns) of a TwistStamped; ``msg``: a message of that type to fill
    instead of a new one.
    """
    if stamped:
        msg = msg or TwistStamped()
        if t_ns is not None:
            set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = frame_id
        tw = msg.twist
    else:
        tw = msg = msg or Twist()
    tw.linear.x, tw.angular.z = float(v), float(omega)
    return msg


def odom_state(odom):
    """wire.Odom -> q = [x, y, theta] as ndarray (3,)."""
    return np.array([odom.x, odom.y, yaw_from_quaternion(odom.qx, odom.qy, odom.qz, odom.qw)])


def reference_sample(odom, t_eval_ns=None):
    """
    Convert a reference (wire.Odom of the reference topic) to a ReferenceSample.

    At t_eval_ns if given. The message carries position, velocity and heading rate; the
    acceleration is rebuilt as the normal component that gives that heading rate (the
    tangential part is not needed by any controller here).
    """
    t_ns = odom.stamp_ns
    pos = np.array([odom.x, odom.y])
    vel = np.array([odom.vx, odom.vy])
    w = odom.wz
    if t_eval_ns is not None and t_eval_ns != t_ns:
        pos = pos + vel * ((t_eval_ns - t_ns) * 1e-9)
        t_ns = t_eval_ns
    acc = w * np.array([-vel[1], vel[0]])
    return ReferenceSample(t_ns * 1e-9, pos, vel, acc)


def fill_reference(msg, sample, t_ns, frame_id):
    """Fill a nav_msgs/Odometry with a ReferenceSample (the reference topic's layout, README)."""
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = frame_id
    fill_pose(msg.pose.pose, sample.pos[0], sample.pos[1], sample.heading)
    msg.twist.twist.linear.x = float(sample.vel[0])
    msg.twist.twist.linear.y = float(sample.vel[1])
    msg.twist.twist.angular.z = float(sample.heading_rate)
    return msg


def fill_rates(msg, f, t_ns, frame_id):
    """Fill a geometry_msgs/TwistStamped with f = [f1, f2, f3] (world-frame rates), stamp t_ns."""
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(f[0])
    msg.twist.linear.y = float(f[1])
    msg.twist.angular.z = float(f[2])
    return msg


def rates_of(vel):
    """wire.Velocity of a disturbance estimate -> [f1, f2, f3]."""
    return np.array([vel.vx, vel.vy, vel.wz])


def path_from_plan(msg, odom, p):
    """
    Build the PathReference a nav_msgs/Path asks for, from where the robot is.

    ``odom``: the robot's latest odometry (a wire.Odom).

    The path starts at the odometry's position and speed (no jump when it replaces
    another); the last pose's orientation, when a unit quaternion, is the heading to turn
    to at the goal; an empty plan gives an empty reference (stop). Raises ValueError for a plan
    in another frame than the odometry's (``frame_id``).
    """
    from ..core.factory import path_limits
    from ..core.path_reference import PathReference
    if msg.header.frame_id and msg.header.frame_id != p['frame_id']:
        raise ValueError(f'plan in frame {msg.header.frame_id!r}, odometry in '
                         f'{p["frame_id"]!r}: path ignored')
    pts = [[ps.pose.position.x, ps.pose.position.y] for ps in msg.poses]
    speed, heading = 0.0, None
    if pts:
        q = msg.poses[-1].pose.orientation
        # A unit quaternion sets the goal heading (as in Nav2); all zeros: any heading.
        if abs(math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2) - 1.0) < 1e-3:
            heading = yaw_of(q)
    if p['reference.path_timing'] == 'stamps' and pts and odom is not None:
        return _timed(msg, pts, odom, heading)
    if odom is not None and pts:
        here = odom_state(odom)
        pts = [[here[0], here[1]]] + pts
        speed = abs(odom.vx)
    return PathReference(pts, start_speed=speed, goal_heading=heading, **path_limits(p))


def _timed(msg, pts, odom, heading):
    """Build the timed path: the poses at their stamps, from where the robot is now."""
    from ..core.path_reference import TimedPathReference
    now = odom.stamp_ns
    times = [(stamp_ns(ps.header.stamp) - now) * 1e-9 for ps in msg.poses]
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError('plan poses stamps do not increase (reference.path_timing: stamps): '
                         'path ignored')
    keep = [i for i, t in enumerate(times) if t > 0.0]
    if not keep:
        raise ValueError('plan poses stamps are all in the past: path ignored')
    here = odom_state(odom)
    v = odom.vx
    return TimedPathReference([0.0] + [times[i] for i in keep],
                              [[here[0], here[1]]] + [pts[i] for i in keep],
                              start_velocity=(v * math.cos(here[2]), v * math.sin(here[2])),
                              goal_heading=heading)
