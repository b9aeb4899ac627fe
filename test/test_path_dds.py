"""Following a planner's path over DDS: nav_msgs/Path on plan, goal_reached, a stop."""

import math
import subprocess
import sys
import time

from dds import read_bag, ROOT, VENV

CFG = ROOT / 'config' / 'recommended.yaml'
B = VENV / 'bin'


def _start(procs, tmp_path):
    params = tmp_path / 'path.yaml'
    params.write_text('/**:\n  ros__parameters:\n'
                      '    reference: {type: path, source: internal, speed: 0.5, accel: 1.0,'
                      ' lateral_accel: 1.0}\n'
                      '    disturbance: {type: none}\n'
                      '    sim: {initial_pose: [0.0, 0.0, 0.0]}\n')
    bag = tmp_path / 'bag'
    rec = procs.start('recorder', B / 'recorder', '--ros-args', '-p', f'bag.path:={bag}', '-p',
                      'bag.topics:=[odom,cmd_vel,controller_state,goal_reached,plan]')
    ctl = procs.start('controller', B / 'controller', '--ros-args', '--params-file', CFG,
                      '--params-file', params)
    time.sleep(1.5)
    sim = procs.start('sim_robot', B / 'sim_robot', '--ros-args', '--params-file', CFG,
                      '--params-file', params, '-p', 'lockstep.min_odom_subscribers:=2')
    return bag, (sim, ctl, rec)


def _publish(procs, *args):
    r = subprocess.run([sys.executable, str(ROOT / 'test' / 'plan_publisher.py'), *args],
                       env=procs.env, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stdout + r.stderr + procs.log('controller')
    return r.stdout


def test_l_shaped_plan_is_followed_to_rest_at_the_goal(procs, tmp_path):
    bag, nodes = _start(procs, tmp_path)
    _publish(procs, '1.0,0.0', '1.0,1.0')
    time.sleep(1.0)
    for p in nodes:
        procs.stop(p)
    log = procs.log('controller')
    assert 'new path: 2 poses' in log and 'goal reached' in log
    msgs = read_bag(bag)
    odom = [(t, m.pose.pose.position.x, m.pose.pose.position.y) for t, _, m in msgs['/odom']]
    x, y = odom[-1][1:]
    assert math.hypot(x - 1.0, y - 1.0) <= 0.05
    # The path was followed: within 0.05 m of the path the controller was given (the L with
    # its corner rounded by a 0.3 m arc), and so within 0.05 + 0.3 (1 - 1/sqrt 2) = 0.138 m
    # of the L itself.
    from btsmc_ros.core.path_reference import PathReference
    rounded = PathReference([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], corner_radius=0.3)
    cross = max(rounded.cross_track((px, py)) for _, px, py in odom)
    assert cross <= 0.05
    off = [min(abs(py) if px <= 1.0 else math.hypot(px - 1.0, py),
               abs(px - 1.0) if py >= 0.0 else math.hypot(px - 1.0, py)) for _, px, py in odom]
    assert max(off) <= 0.05 + 0.3 * (1 - 1 / math.sqrt(2))
    # At rest once there: zero commands after goal_reached.
    goal_t = next(t for t, _, m in msgs['/goal_reached'] if m.data) if '/goal_reached' in msgs \
        else None
    cmds = [(t, m) for t, _, m in msgs['/cmd_vel']]
    if goal_t is not None:
        after = [m for t, m in cmds if t > goal_t + 0.05e9]
        assert after and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in after)


def test_a_plan_replaced_half_way_then_an_empty_plan(procs, tmp_path):
    """A second path replaces the first mid-way; its goal is reached; an empty one stops."""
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
    # No jump when the path was replaced: the new reference starts where the robot is, so
    # the reference position the controller tracked (controller_state x_d, y_d) moves by no
    # more than a few millimetres a sample throughout (0.3 m/s at 100 Hz: 3 mm).
    ref = [(m.data[17], m.data[18]) for _, _, m in msgs['/controller_state']]
    assert max(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(ref, ref[1:])) < 0.02
