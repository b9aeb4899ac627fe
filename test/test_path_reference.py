"""Path references: geometry, speed profile within the limits, goal reached and a stop."""

import math

from btsmc_ros.core.params import load_preset, ParameterError
from btsmc_ros.core.path_reference import (load_waypoints, PathReference,
                                           rounded_polyline, TimedPathReference)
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
    if p['reference.goal_hold'] == 'stop':
        moving = np.hypot(*np.diff(r.q[:, :2], axis=0).T) / np.diff(r.t) > 1e-3
        last_move = r.t[1:][moving].max()
        assert last_move <= ref.duration + 2.0  # at rest within 2 s of the profile's end
        assert np.all(r.v[r.t > ref.duration + 0.5] == 0.0)
    else:  # the real-robot preset holds the goal along the last leg: mm moves, slow turns
        late = r.t > ref.duration + 5.0
        held = r.q[r.t > ref.duration + 2.0, :2]
        assert np.hypot(*(held - [2.0, 2.0]).T).max() <= 0.004  # measured 2.0 mm (stop: 6.2)
        # It arrives 0.07 rad off the last leg and turns onto it (measured within 0.004 rad,
        # 0.01 rad/s, 4 s after the profile's end).
        assert np.abs(r.q[late, 2] - np.pi / 2).max() <= 0.01
        assert np.abs(r.omega[late]).max() <= 0.02


def test_a_waypoints_file_started_sideways_is_turned_to_first(tmp_path):
    """The realistic diff drive (every zoo effect, 50 Hz) facing +y, the path along +x."""
    f = tmp_path / 'L.yaml'
    f.write_text('waypoints: [[0, 0], [2, 0], [2, 2]]\n')
    p = load_preset('diff_drive_robot', {
        **ALL, 'robot.model': 'diff_drive', 'sim.rate': 50.0, 'reference.type': 'path',
        'reference.waypoints_file': str(f), 'reference.speed': 0.3,
        'disturbance.type': 'none', 'sim.initial_pose': [0.0, 0.0, math.pi / 2],
        'sim.duration': 25.0})
    r = simulate(p)
    ref = PathReference(load_waypoints(f), speed=0.3)
    assert not r.diverged and np.hypot(*(r.q[-1, :2] - [2.0, 2.0])) <= 0.05
    assert max(ref.cross_track(q[:2]) for q in r.q) <= 0.05
    # Judged on the loop's time base (the path's time starts once aligned): the error
    # to the reference stays within the band a tracked path has.
    assert np.max(r.position_error) <= 0.06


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
    from btsmc_ros.core.factory import make_tracking_loop
    p = load_preset('recommended', {'reference.type': 'line', 'reference.speed': 0.3,
                                    'reference.start': [0.0, 0.0], 'reference.heading': 0.0})
    loop = make_tracking_loop(p)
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


def test_the_law_takes_over_from_a_turn_in_place_without_a_spin():
    """
    An L to rest, then a path turned to in place first: no omega spike at the handover.

    The law does not run while the robot turns to a new path's first heading; its theta_d
    differentiator kept the last theta_d from before (here pi/2, up the L's last leg), so
    the first step of the law took the turn for a jump of theta_d: |omega| 62 rad/s, then
    the paper's gains spun the robot (221 rad/s) before they settled.
    """
    from btsmc_ros.core import factory
    from btsmc_ros.core.robots import UnicycleRobot
    from btsmc_ros.core.disturbances import NoDisturbance
    p = factory.at_rate(load_preset('recommended', {
        'reference.type': 'path', 'reference.speed': 0.5, 'reference.accel': 1.0,
        'reference.lateral_accel': 1.0, 'disturbance.type': 'none'}), 100.0)
    loop = factory.make_tracking_loop(p)
    lim = factory.path_limits(p)
    loop.set_reference(PathReference([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], **lim))
    robot = UnicycleRobot([0.0, 0.0, 0.0], NoDisturbance(), 0.01, 0)
    q, second, law = robot.q.copy(), None, []
    for k in range(1500):
        t = 0.01 * k
        st = loop.step(t, q.copy())
        if second is None and loop.goal_reached:
            second = k + 20
        if k == second:  # from where the L ended: its first leg along +x, a turn first
            loop.set_reference(PathReference([[q[0], q[1]], [2.0, 1.0], [2.0, 1.6]], **lim), t)
        if second is not None and k > second and st.status == 'ok':
            law.append(abs(st.omega))
        q = robot.step(t, (st.v, st.omega), 0.01)
    assert len(law) > 200
    # What is left is the law's own heading feedback on what the turn left, at the
    # recommended preset's gains: 9.9 rad/s at the first step, 6.4 at the next.
    assert max(law) < 15.0, max(law)
    assert math.hypot(q[0] - 2.0, q[1] - 1.6) < 0.05


def test_empty_path_stops_the_robot():
    from btsmc_ros.core.factory import make_tracking_loop
    loop = make_tracking_loop(load_preset('recommended'))
    loop.step(0.0, np.zeros(3))
    loop.set_reference(PathReference([]), 0.0)
    st = loop.step(0.01, np.zeros(3))
    assert (st.v, st.omega, st.status) == (0.0, 0.0, 'waiting for a path')


def test_pushed_off_the_goal_the_robot_is_driven_back():
    from btsmc_ros.core.factory import make_tracking_loop
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'reference.goal_tolerance': 0.05}))
    loop.set_reference(PathReference([[0.0, 0.0]]), 0.0)  # a goal where the robot is
    assert loop.step(0.0, np.zeros(3)).status == 'goal reached'
    for k in range(1, 41):  # pushed 0.2 m away at 0.5 m/s (faster would be a pose jump)
        st = loop.step(0.01 * k, np.array([0.005 * k, 0.0, 0.0]))
    # Driven back: the goal is behind it, so it backs up (the real-robot form reverses).
    assert st.status == 'ok' and not loop.goal_reached and st.v < 0.0


def _drive(loop, q, seconds, dt=0.01):
    """Close the loop on an ideal unicycle; return the final pose, the Steps, the poses."""
    steps, poses = [], []
    for k in range(int(seconds / dt)):
        st = loop.step(k * dt, q)
        steps.append(st)
        poses.append(q)
        q = q + dt * np.array([st.v * np.cos(q[2]), st.v * np.sin(q[2]), st.omega])
    return q, steps, np.array(poses)


@pytest.mark.parametrize('heading', [None, math.pi / 2, -3.0])
def test_goal_heading_turned_to_in_place_when_the_path_sets_one(heading):
    from btsmc_ros.core.model import wrap
    from btsmc_ros.core.factory import make_tracking_loop
    from btsmc_ros.core.tracking import TURNING
    p = load_preset('diff_drive_robot')
    loop = make_tracking_loop(p)
    loop.set_reference(PathReference([[0.0, 0.0], [1.0, 0.0]], speed=0.3,
                                     goal_heading=heading), 0.0)
    q, steps, _ = _drive(loop, np.zeros(3), 12.0)
    assert loop.goal_reached and math.hypot(q[0] - 1.0, q[1]) <= 0.05
    turning = [s for s in steps if s.status == TURNING]
    if heading is None:
        assert not turning and abs(q[2]) < 0.1  # arrived along the path, no turn
        return
    assert abs(wrap(q[2] - heading)) <= p['reference.goal_heading_tolerance']
    # In place (v zero within the deceleration from arrival), within the rate limits.
    assert turning and all(abs(s.v) <= 0.05 for s in turning)
    assert max(abs(s.omega) for s in steps) <= p['limits.omega_max'] + 1e-9
    w = [s.omega for s in steps]
    assert max(abs(b - a) for a, b in zip(w, w[1:])) <= p['limits.alpha_max'] * 0.01 + 1e-9
    # Held there (goal_hold heading in the preset): within the deadband, or turning slowly.
    assert steps[-1].status == 'goal reached' and abs(steps[-1].omega) <= 0.01


def test_timed_path_passes_its_poses_at_their_times_smoothly():
    from btsmc_ros.core.path_reference import TimedPathReference
    ts, pts = [0.0, 2.0, 4.0, 7.0], [[0.0, 0.0], [0.6, 0.0], [1.0, 0.5], [1.0, 1.5]]
    ref = TimedPathReference(ts, pts, start_velocity=(0.1, 0.0))
    for t, p in zip(ts, pts):
        assert np.allclose(ref.sample(t).pos, p, atol=1e-12)
    assert np.allclose(ref.sample(0.0).vel, [0.1, 0.0])
    assert ref.sample(7.0).speed == 0.0 and ref.sample(9.0).speed == 0.0
    # Continuous velocity across the knots; the acceleration is the velocity's slope.
    for t in ts[1:-1]:
        assert np.allclose(ref.sample(t - 1e-7).vel, ref.sample(t + 1e-7).vel, atol=1e-5)
    h = 1e-5
    for t in (1.0, 3.3, 5.5):
        num = (ref.sample(t + h).vel - ref.sample(t - h).vel) / (2 * h)
        assert np.allclose(ref.sample(t).acc, num, atol=1e-4)
    assert ref.progress(7.0)[1] == pytest.approx(0.0) and ref.length > 1.9
    with pytest.raises(ValueError, match='increasing'):
        TimedPathReference([0.0, 1.0, 1.0], pts[:3])


def test_plan_stamps_taken_as_timing_when_asked():
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path
    from btsmc_ros.core.path_reference import TimedPathReference
    from btsmc_ros.nodes.convert import path_from_plan
    from btsmc_ros.nodes.wire import Odom
    msg = Odometry()
    msg.header.stamp = Time(sec=100)
    msg.pose.pose.orientation.w = 1.0
    odom = Odom.of_message(msg)  # what the nodes hand over
    plan = Path()
    plan.header.frame_id = 'odom'
    for k, (x, y) in enumerate([(0.5, 0.0), (1.0, 0.0), (1.0, 1.0)]):
        ps = PoseStamped()
        ps.header.stamp = Time(sec=99 + 2 * k)  # the first in the past: dropped
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation.w = 0.0  # all zeros: any heading (the default w = 1 is yaw 0)
        plan.poses.append(ps)
    p = load_preset('recommended', {'reference.type': 'path',
                                    'reference.path_timing': 'stamps'})
    ref = path_from_plan(plan, odom, p)
    assert isinstance(ref, TimedPathReference) and ref.goal_heading is None
    assert np.allclose(ref.knot_t, [0.0, 1.0, 3.0]) and np.allclose(ref.sample(1.0).pos, [1, 0])
    plan.poses[2].header.stamp = Time(sec=90)
    with pytest.raises(ValueError, match='do not increase'):
        path_from_plan(plan, odom, p)
    plan.poses[2].header.stamp = Time(sec=103)
    plan.poses[2].pose.orientation.w = 1.0  # a unit quaternion: heading 0 at the goal
    prof = path_from_plan(plan, odom, load_preset('recommended', {'reference.type': 'path'}))
    assert isinstance(prof, PathReference) and prof.goal_heading == 0.0


@pytest.mark.parametrize('theta0, turns', [(math.pi / 2, True), (0.3, False)])
def test_a_path_far_from_the_robots_heading_is_turned_to_first(theta0, turns):
    """Rotate-to-heading: more than align_angle off, the robot turns in place, then follows."""
    from btsmc_ros.core.factory import make_tracking_loop
    from btsmc_ros.core.tracking import ALIGNING
    p = load_preset('diff_drive_robot')
    loop = make_tracking_loop(p)
    path = PathReference([[0.0, 0.0], [1.0, 0.0]], speed=0.3)
    loop.set_reference(path, 0.0)
    q, steps, poses = _drive(loop, np.array([0.0, 0.0, theta0]), 10.0)
    aligning = [s for s in steps if s.status == ALIGNING]
    assert bool(aligning) == turns
    assert all(abs(s.v) <= 1e-9 for s in aligning)  # in place: from rest, v stays 0
    assert loop.goal_reached and math.hypot(q[0] - 1.0, q[1]) <= 0.05
    xs = np.array([[s.ref.pos[0], s.ref.pos[1]] for s in steps if s.ref is not None])
    assert np.all(np.abs(xs[:, 1]) < 1e-9)  # the reference never left the line
    assert np.max(np.abs(poses[:, 1])) <= 0.05  # nor did the robot, by more than 5 cm


def test_goal_detected_when_the_reference_comes_from_a_reference_node():
    """The reference node publishes the path's samples; the loop's own copy names the goal."""
    from btsmc_ros.core.factory import make_tracking_loop
    loop = make_tracking_loop(load_preset('recommended'))
    path = PathReference([[0.0, 0.0], [0.6, 0.0]], speed=0.3)
    loop.set_reference(path, 0.0)
    q, dt = np.zeros(3), 0.01
    for k in range(600):
        st = loop.step(k * dt, q, ref=path.sample(k * dt))
        q = q + dt * np.array([st.v * np.cos(q[2]), st.v * np.sin(q[2]), st.omega])
    assert loop.goal_reached and st.status == 'goal reached' and (st.v, st.omega) == (0, 0)
    assert math.hypot(q[0] - 0.6, q[1]) <= 0.05


def test_goal_held_along_the_heading_against_a_load_a_p_servo_gives_way_to():
    """The zoo's P-servo robot with gripping tyres, pushed 40 N along the last leg."""
    from btsmc_ros import zoo
    run = {'effect': 'all_grip', 'rate_hz': 50.0, 'reference': 'path', 'disturbance': 'push',
           'controller': 'real_robot', 'seed': 0}
    err = {}
    for hold in ('stop', 'along'):
        p = zoo.run_params(run)
        p['reference.goal_hold'] = hold
        res = simulate(p)
        err[hold] = res.position_error[res.t >= zoo.DURATION - zoo.WINDOW].max()
    # Stopped, the servo gives way at F / its stiffness until twice the tolerance (0.1 m)
    # and the robot is driven back; held, the law's integral takes the load.
    assert err['stop'] > 0.09 and err['along'] < 0.01, err


def _held_at_the_pushed_goal(effect):
    """
    Run the zoo's pushed path on a robot, held along and with the heading: {hold: (q, e)}.

    q (N, 3) the true poses and e (N,) the position error over the zoo's last 10 s.
    """
    from btsmc_ros import zoo
    run = {'effect': effect, 'rate_hz': 50.0, 'reference': 'path', 'disturbance': 'push',
           'controller': 'real_robot', 'seed': 0}
    late = {}
    for hold in ('along', 'heading'):
        p = zoo.run_params(run)
        p['reference.goal_hold'] = hold
        res = simulate(p)
        window = res.t >= zoo.DURATION - zoo.WINDOW
        late[hold] = res.q[window], res.position_error[window]
    return late


def test_goal_held_keeps_its_heading_against_a_yaw_moment():
    """
    The zoo's gripping-tyre robot at the path's goal, pushed 40 N and 2 N m of yaw.

    Held only along the heading (goal_hold along), the moment turns the robot slowly away
    from the push (its P servos give way), which then slides it out; goal_hold heading holds
    the direction of the last leg (within the deadband, no turning for noise).
    """
    late = _held_at_the_pushed_goal('all_grip')
    turned = {hold: np.ptp(np.unwrap(q[:, 2])) for hold, (q, _) in late.items()}
    err = {hold: e.max() for hold, (_, e) in late.items()}
    # Measured: 0.67 against 0.0008 rad, 3.7 against 2.1 mm (6.3 against 2.5 before
    # k_lat on paths brought the robot to the goal with less of the corner's offset).
    assert turned['along'] > 0.05 and turned['heading'] < 0.02, turned
    assert err['heading'] < min(0.003, err['along']), err


def test_goal_held_with_its_heading_against_a_push_on_sliding_tyres():
    """
    The zoo's pushed L path on P servos and tyres that slide sideways under any force.

    The push (+y) is along the last leg, and 2 N m of yaw turns the robot away from it: a
    few degrees off, the push's sideways part slides the robot out of the goal. Held along
    only, it ends about 0.1 m off (twice the tolerance, then driven back); with the
    heading held by the PI loop on the last leg's direction, within a few mm.
    """
    from btsmc_ros.core.model import wrap_angle
    late = _held_at_the_pushed_goal('all')
    err = {hold: e.max() for hold, (_, e) in late.items()}
    heading = {hold: np.abs(wrap_angle(q[:, 2] - np.pi / 2)).max()
               for hold, (q, _) in late.items()}
    # Measured: 0.12 m and 0.0047 m; the last leg's direction held within 0.01 rad.
    assert err['along'] > 0.08 and err['heading'] < 0.01, err
    assert heading['heading'] < 0.02, heading


def test_the_held_heading_answers_the_yaw_load_and_the_wheels_steer_it(monkeypatch):
    """
    The same pushed goal, three seeds: the yaw load answered, the wheels' speed steering.

    The learned yaw load is answered at once, and at rest the wheels' speed against the
    push steers the held heading. Without the first the hold's integral wound up from zero
    while the wet tyre's moment turned the robot a few hundredths of a radian off the leg,
    and the push along the leg slid it sideways by that angle, a few mm that then stayed
    (measured, neither steering: 3.8, 2.3, 3.2 mm without, 2.0, 1.2, 1.6 with). The second
    takes what offset is left at rest back onto the leg (measured 1.36 mm worst, against
    1.97 without it); with it the yaw load's answer matters little here (1.33 mm
    unanswered).
    """
    from btsmc_ros import zoo
    from btsmc_ros.core.goal import GoalKeeper

    def worst():
        return max(zoo.run_one({'effect': 'all', 'rate_hz': 50.0, 'reference': 'path',
                                'disturbance': 'push', 'controller': 'real_robot',
                                'seed': seed})['max_error_m'] for seed in range(3))

    steered = worst()
    turn = GoalKeeper.hold_turn
    monkeypatch.setattr(GoalKeeper, 'hold_turn', lambda self, *a, load_speed=0.0, **k:
                        turn(self, *a, **k))
    answered = worst()
    monkeypatch.setattr(GoalKeeper, 'hold_turn', lambda self, *a, yaw_load=0.0,
                        load_speed=0.0, **k: turn(self, *a, **k))
    unanswered = worst()
    assert steered < 0.0016 and steered < 0.8 * answered, (steered, answered)
    assert answered < 0.0025 and answered < 0.65 * unanswered, (answered, unanswered)


def test_a_cleanly_measured_heading_is_held_closer_than_the_fixed_deadband():
    """
    The zoo's noise-free 50 ms servo robot, pushed along the last leg of the L.

    Inside the fixed 5 mrad deadband the heading came to rest a few mrad off the leg and
    the push, on tyres that slide, walked the robot sideways at its share across the
    heading (measured 3.2 mm). The deadband follows the heading's noise, which the
    observer measures: none here (measured 0.6 mm).
    """
    from btsmc_ros import zoo
    from btsmc_ros.core.observer import LearningObserver

    def error():
        return zoo.run_one({'effect': 'servo', 'rate_hz': 50.0, 'reference': 'path',
                            'disturbance': 'push', 'controller': 'real_robot',
                            'seed': 0})['max_error_m']

    clean = error()
    with pytest.MonkeyPatch.context() as m:
        m.setattr(LearningObserver, 'noise_sd', lambda self, channel: None)
        fixed = error()
    assert clean < 0.001 and fixed > 2.5 * clean, (clean, fixed)


def test_end_heading_is_the_direction_of_the_last_leg():
    """A path and a timed path end in the direction they arrive in; that is what is held."""
    path = PathReference([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]], speed=0.3)
    assert path.end_heading == pytest.approx(np.pi / 2, abs=1e-6)
    timed = TimedPathReference([0.0, 5.0, 10.0], [[0.0, 0.0], [1.0, 0.0], [1.0, -1.0]])
    # The Hermite segment's velocity as u -> 1, over (1 - u): 6 (p1 - p0) - 2 m0 with
    # m0 = h (p2 - p0) / (t2 - t0) = (0.5, -0.5) and m1 = 0, i.e. the direction (-1, -5).
    assert timed.end_heading == pytest.approx(math.atan2(-5.0, -1.0), abs=0.01)


def test_the_position_is_where_the_velocity_takes_it():
    # From rest a 1 cm geometry step takes 0.14 s: a position interpolated linearly in
    # time there ran at 0.07 m/s while the velocity rose from 0, and the paper's gains
    # chased the difference into a spin (the L-path DDS test, under load).
    from btsmc_ros.core.path_reference import PathReference
    r = PathReference([[0, 0], [1.0, 0.0], [1.0, 1.0]], speed=0.5, accel=1.0,
                      lateral_accel=1.0, start_speed=0.0)
    for t in (0.02, 0.1, 0.14):
        assert r.sample(t).pos[0] == pytest.approx(0.5 * t * t, abs=1e-9)
    dt = 0.001
    ts = np.arange(0.0, r.duration, dt)
    pos = np.array([r.sample(t).pos for t in ts])
    vel = np.array([r.sample(t).vel for t in ts])
    mismatch = np.abs(np.diff(pos, axis=0) / dt - 0.5 * (vel[1:] + vel[:-1])).max()
    assert mismatch < 0.01  # m/s; the corners' chords against their tangents
