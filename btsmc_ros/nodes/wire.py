"""
The step chain's message types read straight from their serialized (CDR) bytes.

rclpy turns every message it takes into a tree of Python objects: a nav_msgs/Odometry
costs about 75 us (its nested messages and two covariance arrays are built with default
values, then replaced by the received ones), a geometry_msgs/TwistStamped about 35 us.
A lockstep step takes five such messages per node set, and that was most of its time.
These readers take a raw subscription's bytes and return only what the nodes use, in
about 2 us.

The layout is CDR as every ROS 2 middleware sends it (XCDR1: a 4-byte encapsulation
header, then each field aligned to its own size counted from the end of that header;
strings as a uint32 length that includes the terminating NUL). Any other encapsulation
(XCDR2, say) is handed to rclpy's own deserialisation, so what a node sees never depends
on the path taken.
"""

import struct
from typing import NamedTuple

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message

from .convert import stamp_ns

_PLAIN_CDR = {b'\x00\x00': '>', b'\x00\x01': '<'}  # encapsulation id -> struct byte order
_COVARIANCE = 36 * 8  # float64[36], no length prefix (fixed size)


class Odom(NamedTuple):
    """What the nodes use of a nav_msgs/Odometry: stamp (ns), frames, pose, twist."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float
    vx: float
    vy: float
    vz: float
    wx: float
    wy: float
    wz: float

    @classmethod
    def of_message(cls, m):
        """Build from a nav_msgs/Odometry message object."""
        p, o = m.pose.pose.position, m.pose.pose.orientation
        v, w = m.twist.twist.linear, m.twist.twist.angular
        return cls(stamp_ns(m.header.stamp), m.header.frame_id, m.child_frame_id,
                   p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z)


class Velocity(NamedTuple):
    """A geometry_msgs/Twist or TwistStamped: stamp (ns, None unstamped), frame, rates."""

    stamp_ns: object
    frame_id: str
    vx: float
    vy: float
    vz: float
    wx: float
    wy: float
    wz: float

    @classmethod
    def of_message(cls, m):
        """Build from a Twist or TwistStamped message object."""
        stamp, frame = None, ''
        if isinstance(m, TwistStamped):
            stamp, frame, m = stamp_ns(m.header.stamp), m.header.frame_id, m.twist
        return cls(stamp, frame, m.linear.x, m.linear.y, m.linear.z,
                   m.angular.x, m.angular.y, m.angular.z)


def _order(raw):
    return _PLAIN_CDR.get(bytes(raw[:2]))


def _by_rclpy(raw, msg_type):
    """Deserialise with rclpy (the middleware's own type support): any encapsulation."""
    try:
        return deserialize_message(bytes(raw), msg_type)
    except Exception as exc:  # rclpy raises its RMWError for bytes it cannot read
        raise ValueError(f'not a whole {msg_type.__name__} ({len(raw)} bytes): {exc}') from None


def _align(off, n):
    """Round a byte offset of the buffer up to n, counted from the payload's start (4)."""
    return 4 + ((off - 4 + n - 1) & -n)


def _string(raw, off, e):
    """Return (text, offset after it) for the CDR string at off (aligned to 4)."""
    off = _align(off, 4)
    (n,) = struct.unpack_from(e + 'I', raw, off)
    if n == 0 or off + 4 + n > len(raw):
        raise ValueError(f'string length {n} at byte {off} does not fit the message')
    return bytes(raw[off + 4:off + 3 + n]).decode(), off + 4 + n


def _stamp(raw, e):
    """Return the header stamp (int ns): the first 8 bytes of the payload."""
    sec, nsec = struct.unpack_from(e + 'iI', raw, 4)
    return sec * 1_000_000_000 + nsec


def _header(raw, e):
    """Return (stamp_ns, frame_id, offset after the header) of a std_msgs/Header first."""
    frame, off = _string(raw, 12, e)
    return _stamp(raw, e), frame, off


def header_stamp_ns(raw):
    """Stamp (ns) of a CDR message whose first field is a std_msgs/Header."""
    return _stamp(raw, '<' if raw[1] & 1 else '>')  # encapsulation ids: odd little endian


def read_odometry(raw):
    """
    Read a serialized nav_msgs/Odometry.

    Parameters
    ----------
    raw : bytes
        The message as a raw subscription delivers it.

    Returns
    -------
    Odom
        Stamp (int ns), frames, position (m), orientation quaternion, twist (m/s, rad/s).

    Raises
    ------
    ValueError
        When the bytes are not a whole Odometry.

    """
    e = _order(raw)
    if e is None:
        return Odom.of_message(_by_rclpy(raw, Odometry))
    try:
        stamp, frame, off = _header(raw, e)
        child, off = _string(raw, off, e)
        off = _align(off, 8)
        pose = struct.unpack_from(e + '7d', raw, off)
        off += 7 * 8 + _COVARIANCE
        twist = struct.unpack_from(e + '6d', raw, off)
    except struct.error as exc:
        raise ValueError(f'not a whole nav_msgs/Odometry ({len(raw)} bytes): {exc}') from None
    if off + 6 * 8 + _COVARIANCE > len(raw):  # the twist covariance must be there too
        raise ValueError(f'not a whole nav_msgs/Odometry ({len(raw)} bytes): cut short')
    return Odom(stamp, frame, child, *pose, *twist)


def read_velocity(raw, stamped):
    """
    Read a serialized geometry_msgs/TwistStamped (stamped) or Twist.

    Returns
    -------
    Velocity
        Stamp (int ns; None for a Twist), frame, linear (m/s) and angular (rad/s) rates.

    Raises
    ------
    ValueError
        When the bytes are not a whole message of that type.

    """
    e = _order(raw)
    if e is None:
        return Velocity.of_message(_by_rclpy(raw, TwistStamped if stamped else Twist))
    try:
        stamp, frame, off = _header(raw, e) if stamped else (None, '', 4)
        rates = struct.unpack_from(e + '6d', raw, _align(off, 8))
    except struct.error as exc:
        kind = 'TwistStamped' if stamped else 'Twist'
        raise ValueError(f'not a whole geometry_msgs/{kind} ({len(raw)} bytes): {exc}') from None
    return Velocity(stamp, frame, *rates)


def subscribe(node, msg_type, topic, callback, qos, **kwargs):
    """
    Subscribe ``topic`` raw and call ``callback`` with what this module reads of each message.

    ``msg_type``: nav_msgs/Odometry (callback gets an Odom), geometry_msgs/TwistStamped or
    Twist (a Velocity). A message that cannot be read is logged and dropped. kwargs go to
    ``create_subscription`` (qos_overriding_options, ...).
    """
    if msg_type is Odometry:
        read = read_odometry
    elif msg_type in (TwistStamped, Twist):
        stamped = msg_type is TwistStamped

        def read(raw):
            return read_velocity(raw, stamped)
    else:
        raise TypeError(f'wire reads Odometry, TwistStamped and Twist, not {msg_type}')

    def on_raw(raw):
        try:
            value = read(raw)
        except ValueError as exc:
            node.get_logger().error(f'{topic}: {exc}: message dropped',
                                    throttle_duration_sec=1.0)
            return
        callback(value)
    return node.create_subscription(msg_type, topic, on_raw, qos, raw=True, **kwargs)
