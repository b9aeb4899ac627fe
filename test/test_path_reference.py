"""Path references: geometry, speed profile within the limits, goal reached and a stop."""

import math

from btsmc_ros.core.params import load_preset, ParameterError
from btsmc_ros.core.path_reference import load_waypoints, PathReference, rounded_polyline
from btsmc_ros.core.simulation import simulate
from btsmc_ros.zoo import ALL
import numpy as np
import pytest

L = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]


def test_rounded_corner_is_an_arc_of_the_radius_asked():
    pts = rounded_polyline(L, 0.3, 0.01)
    # The arc centre of a 90 degree left turn at (2, 0) with r = 0.3 is (1.7, 0.3).
    d = np.hypot(pts[:, 0] - 1.7, pts[:, 1] - 0.3)
    arc = (pts[:, 0] > 1.7) & (pts[:, 1] < 0.3)
    assert np.allclose(d[arc], 0.3, atol=1e-9)
    assert np.allclose(pts[0], [0, 0]) and np.allclose(pts[-1], [2, 2])


def test_speed_profile_respects_every_limit_and_ends_at_rest():
    ref = PathReference(L, speed=0.3, accel=0.5, lateral_accel=0.2, corner_radius=0.3)
    # Straight length 2 x (2 - 0.3) plus a quarter circle of 0.3 m.
    assert ref.length == pytest.approx(2 * 1.7 + 0.3 * math.pi / 2, abs=2e-3)
    ts = np.arange(0.0, ref.duration, 0.01)
    s = [ref.sample(t) for t in ts]
    speed = np.array([x.speed for x in s])
    assert speed.max() <= 0.3 + 1e-9
    # In the turn v^2 / r <= 0.2: v <= sqrt(0.06) = 0.245 m/s.
    in_turn = np.array([(x.pos[0] > 1.7 and x.pos[1] < 0.3) for x in s])
    assert speed[in_turn].max() <= math.sqrt(0.2 * 0.3) + 1e-3
    assert np.abs(np.diff(speed) / 0.01).max() <= 0.5 + 1e-2
    end = ref.sample(ref.duration + 1.0)
    assert end.speed == 0.0 and np.allclose(end.pos, [2, 2])


def test_waypoints_from_yaml_and_csv_and_clear_errors(tmp_path):
    y = tmp_path / 'w.yaml'
    y.write_text('waypoints: [[0, 0], [1, 0]]\n')
    c = tmp_path / 'w.csv'
    c.write_text('x,y\n0,0\n1,0\n1,1\n')
    assert load_waypoints(y).tolist() == [[0, 0], [1, 0]]
    assert load_waypoints(c).tolist() == [[0, 0], [1, 0], [1, 1]]
    bad = tmp_path / 'bad.yaml'
    bad.write_text('waypoints: hello\n')
    with pytest.raises(ParameterError, match='reference.waypoints_file'):
        simulate(load_preset('recommended', {'reference.type': 'path',
                                             'reference.waypoints_file': str(bad)}))


@pytest.mark.parametrize('robot', ['ideal', 'diff_drive'])
def test_l_path_reached_and_held_at_rest(tmp_path, robot):
    """The issue's target: L of 2 m + 2 m at 0.3 m/s, reached within 0.05 m, at rest."""
    f = tmp_path / 'L.yaml'
    f.write_text('waypoints: [[0, 0], [2, 0], [2, 2]]\n')
    over = {'reference.type': 'path', 'reference.waypoints_file': str(f),
            'reference.speed': 0.3, 'disturbance.type': 'none',
            'sim.initial_pose': [0.0, 0.0, 0.0], 'sim.duration': 20.0}
    if robot == 'ideal':
        p = load_preset('recommended', {**over, 'sim.rate': 100.0})
    else:
        p = load_preset('diff_drive_robot', {**over, **ALL, 'robot.model': 'diff_drive',
                                             'sim.rate': 50.0})
    r = simulate(p)
    assert not r.diverged
    ref = PathReference(load_waypoints(f), speed=0.3)
    assert np.hypot(*(r.q[-1, :2] - [2.0, 2.0])) <= 0.05
    cross = max(ref.cross_track(q[:2]) for q in r.q)
    assert cross <= (0.01 if robot == 'ideal' else 0.05)  # measured 0.005 / 0.034 m
    moving = np.hypot(*np.diff(r.q[:, :2], axis=0).T) / np.diff(r.t) > 1e-3
    last_move = r.t[1:][moving].max()
    assert last_move <= ref.duration + 2.0  # at rest within 2 s of the profile's end
    assert np.all(r.v[r.t > ref.duration + 0.5] == 0.0)


def test_u_turn_path_is_followed_and_stops_at_its_end(tmp_path):
    f = tmp_path / 'U.csv'
    f.write_text('0,0\n2,0\n2,1\n0,1\n')
    p = load_preset('recommended', {'reference.type': 'path', 'reference.waypoints_file': str(f),
                                    'reference.speed': 0.3, 'disturbance.type': 'none',
                                    'sim.initial_pose': [0.0, 0.0, 0.0], 'sim.duration': 22.0})
    r = simulate(p)
    ref = PathReference(load_waypoints(f), speed=0.3)
    assert not r.diverged
    assert np.hypot(*(r.q[-1, :2] - [0.0, 1.0])) <= 0.05
    assert max(ref.cross_track(q[:2]) for q in r.q) <= 0.01  # measured 0.005 m


def test_a_new_path_starts_where_the_robot_is_without_a_jump():
    from btsmc_ros.core.tracking import TrackingLoop
    p = load_preset('recommended', {'reference.type': 'line', 'reference.speed': 0.3,
                                    'reference.start': [0.0, 0.0], 'reference.heading': 0.0})
    loop = TrackingLoop(p)
    q = np.array([0.0, 0.0, 0.0])
    for k in range(300):  # 3 s along the line at 0.3 m/s, robot on it
        t = 0.01 * k
        q = np.array([0.3 * t, 0.0, 0.0])
        loop.step(t, q)
    new = PathReference([[q[0], q[1]], [q[0] + 1.0, 1.0]], speed=0.3, start_speed=0.3)
    loop.set_reference(new, 3.0)
    st = loop.step(3.0, q)
    assert np.allclose(st.ref.pos, q[:2], atol=1e-9)  # from where the robot is
    assert st.ref.speed == pytest.approx(0.3, abs=0.01)  # at its speed
    assert not loop.goal_reached


def test_empty_path_stops_the_robot():
    from btsmc_ros.core.tracking import TrackingLoop
    loop = TrackingLoop(load_preset('recommended'))
    loop.step(0.0, np.zeros(3))
    loop.set_reference(PathReference([]), 0.0)
    st = loop.step(0.01, np.zeros(3))
    assert (st.v, st.omega, st.status) == (0.0, 0.0, 'waiting for a path')


def test_pushed_off_the_goal_the_robot_is_driven_back():
    from btsmc_ros.core.tracking import TrackingLoop
    loop = TrackingLoop(load_preset('diff_drive_robot', {'reference.goal_tolerance': 0.05}))
    loop.set_reference(PathReference([[0.0, 0.0]]), 0.0)  # a goal where the robot is
    assert loop.step(0.0, np.zeros(3)).status == 'goal reached'
    st = loop.step(0.01, np.array([0.2, 0.0, 0.0]))  # pushed 0.2 m away
    # Driven back: the goal is behind it, so it backs up (the real-robot form reverses).
    assert st.status == 'ok' and not loop.goal_reached and st.v < 0.0
