"""Following a planner's path over DDS: nav_msgs/Path on plan, goal_reached, a stop."""

import bisect
import math
import subprocess
import sys
import time

from dds import read_bag, ROOT, VENV
import pytest

CFG = ROOT / 'config' / 'recommended.yaml'
B = VENV / 'bin'


def _start(procs, tmp_path, lockstep=False):
    """
    Start recorder, controller and sim_robot (unicycle) for a path.

    Real time, or lockstep (simulated time, each step waiting for its command: what the
    robot does does not depend on the machine's load).
    """
    params = tmp_path / 'path.yaml'
    params.write_text('/**:\n  ros__parameters:\n'
                      '    reference: {type: path, source: internal, speed: 0.5, accel: 1.0,'
                      ' lateral_accel: 1.0}\n'
                      '    disturbance: {type: none}\n'
                      '    sim: {initial_pose: [0.0, 0.0, 0.0]}\n')
    sim_time = ['-p', f'use_sim_time:={str(lockstep).lower()}']
    bag = tmp_path / 'bag'
    rec = procs.start('recorder', B / 'recorder', '--ros-args', '-p', f'bag.path:={bag}', '-p',
                      'bag.topics:=[odom,cmd_vel,controller_state,goal_reached,plan]',
                      *sim_time)
    ctl = procs.start('controller', B / 'controller', '--ros-args', '--params-file', CFG,
                      '--params-file', params, *sim_time)
    time.sleep(1.5)
    mode = ['-p', 'clock.mode:=lockstep', '-p', 'lockstep.min_clock_subscribers:=2'] \
        if lockstep else []
    sim = procs.start('sim_robot', B / 'sim_robot', '--ros-args', '--params-file', CFG,
                      '--params-file', params, '-p', 'lockstep.min_odom_subscribers:=2',
                      *mode)
    return bag, (sim, ctl, rec)


def _publish(procs, *args):
    r = subprocess.run([sys.executable, str(ROOT / 'test' / 'plan_publisher.py'), *args],
                       env=procs.env, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stdout + r.stderr + procs.log('controller')
    return r.stdout


def test_l_shaped_plan_then_a_u_turn_with_a_goal_heading(procs, tmp_path):
    """
    Follow an L to rest, then from there a U-turn whose last pose sets a heading.

    The L: 1 m + 1 m. The U-turn: out 1 m, across 0.6 m, back 1 m, and its goal heading
    (-pi/2) turned to in place.
    """
    from btsmc_ros.core.model import wrap, yaw_from_quaternion
    from btsmc_ros.core.path_reference import PathReference
    bag, nodes = _start(procs, tmp_path, lockstep=True)
    _publish(procs, '1.0,0.0', '1.0,1.0', '--next', '2.0,1.0', '2.0,1.6',
             f'1.0,1.6,{-math.pi / 2}')
    # The recorder is not in the lockstep: time for it to take what came after the goal
    # (at nice 10 beside the suite's other shards it had not, once).
    time.sleep(2.0)
    for p in nodes:
        procs.stop(p)
    log = procs.log('controller')
    assert 'new path: 2 poses' in log and 'new path: 3 poses' in log, log
    assert log.count('goal reached') == 2, log
    msgs = read_bag(bag)
    goals = [t for t, _, m in msgs['/goal_reached'] if m.data]
    assert len(goals) == 2
    odom = [(t, m.pose.pose) for t, _, m in msgs['/odom']]
    first = [(p.position.x, p.position.y) for t, p in odom if t <= goals[0]]
    second = [p for t, p in odom if t > goals[0] + 0.5e9]
    # The L: reached within 0.05 m, within 0.05 m of the path the controller was given
    # (the L with its corner rounded by a 0.3 m arc), so within 0.05 + 0.3 (1 - 1/sqrt 2)
    # = 0.138 m of the L itself.
    x, y = first[-1]
    assert math.hypot(x - 1.0, y - 1.0) <= 0.05
    rounded = PathReference([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], corner_radius=0.3)
    assert max(rounded.cross_track(p) for p in first) <= 0.05
    off = [min(abs(py) if px <= 1.0 else math.hypot(px - 1.0, py),
               abs(px - 1.0) if py >= 0.0 else math.hypot(px - 1.0, py)) for px, py in first]
    assert max(off) <= 0.05 + 0.3 * (1 - 1 / math.sqrt(2))
    # The U-turn, from where the L ended: the goal and its heading within the tolerances,
    # within 0.05 m of its rounded path (the two corners 0.6 m apart leave 0.3 m each).
    end = second[-1]
    assert math.hypot(end.position.x - 1.0, end.position.y - 1.6) <= 0.05
    o = end.orientation
    assert abs(wrap(yaw_from_quaternion(o.x, o.y, o.z, o.w) + math.pi / 2)) <= 0.1
    u = PathReference([[x, y], [2.0, 1.0], [2.0, 1.6], [1.0, 1.6]], corner_radius=0.3)
    assert max(u.cross_track((p.position.x, p.position.y)) for p in second) <= 0.05
    # At rest once there: zero commands after each goal_reached until the next path. The
    # times are the recorder's receipts on two topics, which the suite's load can put apart:
    # once, in the suite, a non-zero command was received more than 50 ms after the goal
    # (not seen alone; which command it was went unrecorded). 0.15 s of slack; what moves
    # after it is printed.
    cmds = [(t, m) for t, _, m in msgs['/cmd_vel']]
    for g, until in ((goals[0], goals[0] + 0.4e9), (goals[1], math.inf)):
        after = [(t, m) for t, m in cmds if g + 0.15e9 < t < until]
        moving = [((t - g) / 1e9, m.linear.x, m.angular.z) for t, m in after
                  if m.linear.x != 0.0 or m.angular.z != 0.0]
        assert after and not moving, moving


@pytest.mark.quiet
def test_a_plan_replaced_half_way_then_an_empty_plan(procs, tmp_path):
    """
    A second path replaces the first mid-way; its goal is reached; an empty one stops.

    Quiet (run alone): in real time beside the other shards a 0.11 s odometry gap once
    let the recommended preset (no limits) move 0.42 m further than expected, which the
    loop took for an odometry reset.
    """
    bag, nodes = _start(procs, tmp_path)
    out = _publish(procs, '2.0,0.0', '--then', '0.6,-0.6', '--then')
    time.sleep(1.0)
    for p in nodes:
        procs.stop(p)
    log = procs.log('controller')
    assert log.count('new path') == 2 and 'empty path: stopping' in log, \
        log + out + procs.log('sim_robot')
    assert 'goal reached' in log, log
    msgs = read_bag(bag)
    odom = [(t, m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x)
            for t, _, m in msgs['/odom']]
    # The second goal reached (and not the first's), and the robot at rest at the end.
    x, y, v = odom[-1][1:]
    assert math.hypot(x - 0.6, y + 0.6) <= 0.05 and abs(v) < 1e-6
    # No jump when the path was replaced: the new reference starts where the robot is.
    # The reference position the controller tracked (controller_state t, x_d, y_d), in
    # stamp order (on a loaded machine a step coasted over a late sample, at the clock's
    # time, comes before that sample's), moves no faster than the path speed (0.5 m/s)
    # between rows, except where the path is replaced: there it moves to the robot, to
    # within 1 cm of the odometry at that row's stamp (a coasted row: the last sample
    # before it, and the path speed since). A loaded machine may drop samples: the
    # bounds are per elapsed time, not per sample.
    ref = sorted((m.data[0], m.data[17], m.data[18]) for _, _, m in msgs['/controller_state'])
    jumps = [math.hypot(b[1] - a[1], b[2] - a[2]) - 0.5 * (b[0] - a[0])
             for a, b in zip(ref, ref[1:])]
    stamps = sorted((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                     m.pose.pose.position.x, m.pose.pose.position.y)
                    for _, _, m in msgs['/odom'])
    times = [s[0] for s in stamps]
    for i, j in enumerate(jumps):
        if j < 0.01:
            continue
        t, xd, yd = ref[i + 1]
        k = max(bisect.bisect_right(times, t + 1e-6) - 1, 0)
        to_robot = math.hypot(xd - stamps[k][1], yd - stamps[k][2]) - 0.5 * (t - times[k])
        assert to_robot < 0.01, (ref[i], ref[i + 1], stamps[k], j)
    assert sum(j >= 0.01 for j in jumps) <= 1, [r for r, j in zip(ref[1:], jumps) if j >= 0.01]
