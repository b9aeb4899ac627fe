"""The controller's checks of arriving odometry and its time-out (core, no DDS)."""

import math

from btsmc_ros.core.odometry_watch import OdometryWatch
import pytest

MS = 1_000_000  # ns
Q = [0.0, 0.0, 0.0]


def test_bad_samples_are_refused_and_counted():
    w = OdometryWatch('odom', 0.5)
    assert w.arrive(10 * MS, [math.nan, 0, 0], 'odom', 0).action == 'refuse'
    a = w.arrive(10 * MS, Q, 'map', 0)
    assert a.action == 'refuse' and "'map'" in a.why
    assert w.arrive(10 * MS, Q, '/odom', 0).action == 'step'  # a leading slash is the same
    w.stepped(10 * MS)
    a = w.arrive(10 * MS, Q, 'odom', 0, answered=False)
    assert a.action == 'refuse' and 'did not advance' in a.why
    assert (w.counts['nonfinite_odom'], w.counts['wrong_frame'],
            w.counts['stamp_not_advancing']) == (1, 1, 1)


def test_a_late_or_reordered_sample_is_dropped_without_a_stop():
    w = OdometryWatch('odom', 0.5)
    w.arrive(100 * MS, Q, 'odom', 0)
    w.stepped(100 * MS)
    a = w.arrive(80 * MS, Q, 'odom', 1)  # one sample late: sent before the newest
    assert a.action == 'drop' and 'last command stands' in a.why
    assert w.counts['late_dropped'] == 1 and w.last_ns == 100 * MS
    assert w.arrive(120 * MS, Q, 'odom', 2).action == 'step'  # the next is taken as usual


def test_a_resend_of_the_answered_stamp_gets_the_same_answer():
    w = OdometryWatch('odom', 0.5)
    assert w.arrive(10 * MS, Q, 'odom', 0).action == 'step'
    w.stepped(10 * MS)
    assert w.arrive(10 * MS, Q, 'odom', 1, answered=False).action == 'refuse'  # none sent
    assert w.arrive(10 * MS, Q, 'odom', 1).action == 'same'


def test_gap_and_jump_back_ask_for_a_clean_start():
    w = OdometryWatch('odom', 0.5)
    w.arrive(1000 * MS, Q, 'odom', 0)
    w.stepped(1000 * MS)
    # A gap the time-out did not answer: the last command kept acting, nothing to restart.
    a = w.arrive(1600 * MS, Q, 'odom', 600 * MS)
    assert (a.action, a.clean) == ('step', '') and 'before the time-out fired' in a.why
    w.stepped(1000 * MS)
    assert w.overdue(1100 * MS) is None and w.overdue(1101 * MS) is not None  # zero sent
    a = w.arrive(1700 * MS, Q, 'odom', 1200 * MS)
    assert a.action == 'step' and a.clean == 'odometry gap of 0.700 s' and not a.restart
    w.stepped(1700 * MS)
    a = w.arrive(100 * MS, Q, 'odom', 0)  # 1.6 s back: time restarted
    assert a.action == 'step' and a.clean == 'time jumped back 1.600 s' and a.restart
    assert w.counts['gaps'] == 2 and w.counts['time_jumps'] == 1
    w.stepped(100 * MS)
    assert w.arrive(110 * MS, Q, 'odom', 0) == ('step', '', '', False)


def test_time_out_once_then_a_clean_start_when_odometry_is_back():
    w = OdometryWatch('odom', 0.5)
    assert w.overdue(10**12) is None  # never had odometry: nothing to stop
    w.arrive(10 * MS, Q, 'odom', 0)
    w.stepped(10 * MS)
    assert w.overdue(500 * MS) is None  # exactly the time-out is not late
    age, first = w.overdue(600 * MS)
    assert age == pytest.approx(0.6) and first and w.stale
    age, first = w.overdue(700 * MS)
    assert age == pytest.approx(0.7) and not first  # still late; counted once
    assert w.counts['timeouts'] == 1
    a = w.arrive(20 * MS, Q, 'odom', 800 * MS)
    assert a.clean == 'odometry is back' and not w.stale
    assert w.overdue(900 * MS) is None


def test_a_clock_jump_forgets_what_came_before():
    w = OdometryWatch('odom', 0.5)
    w.arrive(10 * MS, Q, 'odom', 10 * MS)
    w.stepped(10 * MS)
    w.clock_jumped()
    assert w.last_rx is None and w.last_ns is None and w.counts['time_jumps'] == 1
    assert w.overdue(10**12) is None
    assert w.arrive(5 * MS, Q, 'odom', 0).action == 'step'  # earlier stamps are fine now


def test_stamps_that_never_advance_are_named_not_taken_for_resends():
    w = OdometryWatch('odom', 0.5)
    assert w.arrive(0, Q, 'odom', 0).action == 'step'
    w.stepped(0)
    assert w.arrive(0, Q, 'odom', 20 * MS).action == 'same'  # a resend: same stamp, pose
    a = w.arrive(0, [0.01, 0.0, 0.0], 'odom', 40 * MS)  # zero stamps on a moving robot
    assert a.action == 'refuse' and 'header.stamp filled in' in a.why
    assert w.overdue(600 * MS) is not None and 'did not advance' in w.refused


def test_a_standing_robot_with_stamps_that_never_advance_is_named_at_the_time_out():
    from btsmc_ros.core.params import load_preset
    from btsmc_ros.core.factory import make_tracking_loop
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    assert loop.arrive(0, Q, now_ns=0).action == 'step'
    loop.step_ns(0, Q)
    for k in range(1, 30):  # 50 Hz, every one stamped 0 with the same pose
        assert loop.arrive(0, Q, now_ns=k * 20 * MS).action == 'same'
        # Samples keep coming, so no gap to coast over: the last answer stands.
        assert loop.tick(k * 20 * MS + 10 * MS) is None or k == 1
    # A sample sent twice (a doubling link), then lost: coasted over all the same.
    twice = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    for k in range(20):
        for _ in range(2):
            if twice.arrive(k * 20 * MS, Q, now_ns=k * 20 * MS).action == 'step':
                twice.step_ns(k * 20 * MS, Q)
    assert twice.tick(19 * 20 * MS + 30 * MS) is not None
    assert loop.overdue(600 * MS) is not None
    why = loop.watch.refused
    assert 'stamp does not advance' in why and '29 times' in why and 'header.stamp' in why
