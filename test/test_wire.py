"""
Reading Odometry / TwistStamped / Twist from their CDR bytes (nodes/wire.py), no DDS.

Every expected value comes from an independent serialiser: rclpy's own (the middleware's
type support) for little-endian bytes, rosbags' pure-Python CDR for big-endian bytes.
"""

import math

from btsmc_ros.nodes.wire import header_stamp_ns, Odom, read_odometry, read_velocity, Velocity
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import get_typestore, Stores

RNG = np.random.default_rng(7)
TS = get_typestore(Stores.ROS2_JAZZY)


def _values(n):
    return [float(v) for v in RNG.normal(0.0, 10.0, n)]


def _odometry(frame, child):
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = int(RNG.integers(0, 2**31)), int(
        RNG.integers(0, 10**9))
    m.header.frame_id, m.child_frame_id = frame, child
    p, o = m.pose.pose.position, m.pose.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = _values(7)
    m.pose.covariance = np.array(_values(36))
    t = m.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = _values(6)
    m.twist.covariance = np.array(_values(36))
    return m


def _twist_stamped(frame):
    m = TwistStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345
    m.header.frame_id = frame
    t = m.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = _values(6)
    return m


def _big_endian(raw, msgtype):
    """Serialise the same message big-endian with rosbags (another CDR implementation)."""
    return TS.serialize_cdr(TS.deserialize_cdr(raw, msgtype), msgtype, little_endian=False)


# Frame names of every length mod 8 move the pose to every alignment case.
FRAMES = [('', ''), ('o', 'b'), ('odom', 'base_link'), ('map12', 'x' * 7),
          ('robot1/odom', 'robot1/base_footprint'), ('ab', 'abcdefghijkl'), ('abc', 'abcde'),
          ('odometry_frame_x', '')]


@pytest.mark.parametrize('frame,child', FRAMES)
def test_odometry_read_equals_rclpys_message(frame, child):
    m = _odometry(frame, child)
    raw = serialize_message(m)
    assert raw[:2] == b'\x00\x01'  # little-endian plain CDR, as the middleware sends it
    got = read_odometry(raw)
    assert got == Odom.of_message(m)
    assert got.stamp_ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
    assert (got.frame_id, got.child_frame_id) == (frame, child)
    assert got.x == m.pose.pose.position.x and got.wz == m.twist.twist.angular.z
    assert header_stamp_ns(raw) == got.stamp_ns


@pytest.mark.parametrize('frame,child', FRAMES[:4])
def test_big_endian_odometry_reads_the_same(frame, child):
    m = _odometry(frame, child)
    raw = _big_endian(serialize_message(m), 'nav_msgs/msg/Odometry')
    assert raw[:2] == b'\x00\x00'
    assert read_odometry(raw) == Odom.of_message(m)
    assert header_stamp_ns(raw) == Odom.of_message(m).stamp_ns


@pytest.mark.parametrize('frame', ['', 'o', 'odom', 'base_link', 'abcdefg'])
def test_twist_stamped_and_twist_read_equal_rclpys(frame):
    m = _twist_stamped(frame)
    raw = serialize_message(m)
    assert read_velocity(raw, stamped=True) == Velocity.of_message(m)
    assert read_velocity(_big_endian(raw, 'geometry_msgs/msg/TwistStamped'),
                         stamped=True) == Velocity.of_message(m)
    got = read_velocity(serialize_message(m.twist), stamped=False)
    assert got == Velocity.of_message(m.twist)
    assert got.stamp_ns is None and got.vx == m.twist.linear.x


def test_another_encapsulation_goes_through_rclpy():
    # 0x0003 (parameter-list CDR, little endian) is not read here: rclpy's type support
    # reads it, and the result is the same.
    m = _odometry('odom', 'base_link')
    raw = b'\x00\x03' + serialize_message(m)[2:]
    assert read_odometry(raw) == Odom.of_message(m)


def test_truncated_or_garbled_bytes_are_refused():
    raw = serialize_message(_odometry('odom', 'base_link'))
    for cut in (3, 10, 20, 60, len(raw) - 1):
        with pytest.raises(ValueError):
            read_odometry(raw[:cut])
    bad = bytearray(raw)
    bad[12:16] = (10**6).to_bytes(4, 'little')  # a frame_id longer than the message
    with pytest.raises(ValueError, match='does not fit'):
        read_odometry(bytes(bad))
    with pytest.raises(ValueError):
        read_velocity(serialize_message(Twist())[:20], stamped=False)
    with pytest.raises(ValueError):
        read_odometry(b'\x00\x11' + raw[2:])  # an encapsulation nobody reads


def test_non_finite_values_come_through_as_sent():
    # The nodes refuse them (tests in test_nodes_dds); the reader must not hide them.
    m = _odometry('odom', 'base_link')
    m.pose.pose.position.x = math.nan
    m.twist.twist.angular.z = math.inf
    got = read_odometry(serialize_message(m))
    assert math.isnan(got.x) and got.wz == math.inf
