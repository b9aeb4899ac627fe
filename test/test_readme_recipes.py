"""
The README's recipes run as written, each checked for what the README says it does.

Each recipe is a README code block, run line by line in a folder of its own: a
``ros2 run`` line is a node of its own (a terminal of its own for a user: started and
left running), every other line runs to its end. ``ros2`` is test/ros2_cli.py, which does
what the real command line does for the subcommands the recipes use (ros2cli is not among
the PyPI wheels); every other word of the recipe is the README's.
"""

import re
import shlex
import subprocess
import sys
import time

from dds import ROOT, VENV
import pytest
from test_readme import readme_blocks


def readme_block(marker):
    """Return the README code block holding marker, as its shell commands."""
    blocks = [b for b in readme_blocks() if marker in b]
    assert len(blocks) == 1, f'one README block with {marker!r}, found {len(blocks)}'
    commands, pending = [], ''
    for line in blocks[0].split('\n'):
        if not pending and (not line.strip() or line.lstrip().startswith('#')):
            continue
        pending += line + '\n'
        if pending.rstrip().endswith('\\'):
            continue
        try:
            shlex.split(pending, comments=True)
        except ValueError:  # an open quote: the command goes on on the next line
            continue
        commands.append(pending.strip())
        pending = ''
    return commands


@pytest.fixture
def shell(procs, tmp_path):
    """Run recipe lines in tmp_path with the stand-in ros2 first on PATH."""
    bindir = tmp_path / 'bin'
    bindir.mkdir()
    ros2 = bindir / 'ros2'
    ros2.write_text(f'#!/bin/sh\nexec {VENV / "bin" / "python"} {ROOT / "test" / "ros2_cli.py"}'
                    ' "$@"\n')
    ros2.chmod(0o755)
    procs.env['PATH'] = f'{bindir}:{procs.env["PATH"]}'
    for d in ('config', 'scripts'):
        (tmp_path / d).symlink_to(ROOT / d)

    class Shell:
        def __init__(self):
            self.nodes = []

        def run(self, line, timeout=60.0, to_the_end=False):
            """
            Run one recipe line; a `ros2 run` one, or one ending in &, is left running.

            Return its output. to_the_end: a `ros2 run` line that ends by itself
            (identify) is waited for.
            """
            background = re.search(r'&\s*(#.*)?$', line) is not None
            line = re.sub(r'\s*&\s*(#.*)?$', '', line)
            if (line.startswith('ros2 run') or background) and not to_the_end:
                words = shlex.split(line)
                what = words[3] if line.startswith('ros2 run') else words[1].rsplit('/', 1)[-1]
                name = f'{len(self.nodes)}-{what}'
                self.nodes.append(procs.start(name, 'bash', '-c', f'cd {tmp_path} && exec {line}'))
                time.sleep(1.0)
                return ''
            r = subprocess.run(['bash', '-c', line], cwd=tmp_path, env=procs.env,
                               capture_output=True, text=True, timeout=timeout)
            assert r.returncode == 0, f'{line}\n{r.stdout}{r.stderr}'
            return r.stdout

        def alive(self):
            return [p.poll() is None for p in self.nodes]

    return Shell()


def test_the_path_recipe_reaches_its_goal(shell, procs):
    lines = readme_block('/plan nav_msgs/msg/Path')
    assert [ln.split()[:3] for ln in lines if ln.startswith('ros2')] == [
        ['ros2', 'run', 'btsmc_ros'], ['ros2', 'run', 'btsmc_ros'],
        ['ros2', 'topic', 'pub'], ['ros2', 'topic', 'echo']]
    out = ''
    t0 = None
    for line in lines:
        if line.startswith('ros2 topic echo'):
            t0 = time.monotonic()
        out = shell.run(line, timeout=90.0)
        assert all(shell.alive()), procs.log('0-controller')
    took = time.monotonic() - t0
    # README: true once at the goal; the L of 2 m + 2 m at 0.3 m/s takes about 14 s.
    assert out.split('\n')[:2] == ['data: true', '---'], out
    assert 8.0 < took < 60.0, took
    log = procs.log('0-controller')
    assert 'goal reached' in log.lower(), log[-2000:]


# Not load_free: the robot runs in lockstep, but identify's odom_timeout (0.5 s, the
# recipe's file) is wall-clock, and at idle priority beside the CPU-bound shards a step
# once came 0.52 s late.
def test_the_identify_recipe_writes_a_file_the_controller_runs_with(shell, procs, tmp_path):
    from btsmc_ros.core.params import load_preset, read_params_file
    lines = readme_block('ros2 run btsmc_ros identify')
    _sim_yaml(tmp_path, servo=0.1, lockstep=True)  # 100 ms servos, twice the preset's model
    shell.run(SIM_AT_DIFF_DRIVE)
    ident, ctl, offline = lines
    assert 'identify.output:=my_robot.yaml' in ident and offline.startswith('btsmc-identify')
    out = shell.run(ident, timeout=120.0, to_the_end=True)
    params = read_params_file(tmp_path / 'my_robot.yaml')
    assert {'expected_rate', 'compensation.delay', 'compensation.lag'} <= set(params), params
    assert 0.07 < params['compensation.lag'] < 0.13, (params, out[-2000:])
    load_preset('diff_drive_robot', params)
    shell.run(ctl)
    time.sleep(3.0)
    assert all(shell.alive()), procs.log('1-controller')[-2000:]
    # (The recipe's last line reads the user's own recording: not run here.)


SIM_AT_DIFF_DRIVE = ('ros2 run btsmc_ros sim_robot --ros-args --params-file '
                     'config/diff_drive_robot.yaml --params-file sim.yaml '
                     '-r odom:=/diff_drive_controller/odom '
                     '-r cmd_vel:=/diff_drive_controller/cmd_vel')


def _sim_yaml(tmp_path, servo=0.05, lockstep=False):
    """
    sim_robot as the robot the recipes expect at /diff_drive_controller: TwistStamped.

    lockstep: each step waits for its command, so that identify's 30 s of odometry time
    pass as fast as the machine allows (it counts odometry time, not the wall clock).
    """
    clock = '    clock: {mode: lockstep}\n    lockstep: {min_odom_subscribers: 1}\n' \
        if lockstep else ''
    (tmp_path / 'sim.yaml').write_text(
        '/**:\n  ros__parameters:\n    cmd_vel_stamped: true\n    disturbance: {type: none}\n'
        '    sim: {initial_pose: [0.0, 0.0, 0.0], duration: 0.0}\n'
        f'    robot: {{model: diff_drive, servo_time_constant: {servo}}}\n' + clock)


@pytest.mark.parametrize('marker', ['diff_drive_robot.yaml \\\n  -r odom:=',
                                    'reliability:=best_effort'])
def test_the_real_robot_recipes_drive_a_diff_drive_controller(shell, procs, tmp_path, marker):
    import yaml
    (line,) = readme_block(marker)
    _sim_yaml(tmp_path)
    shell.run(SIM_AT_DIFF_DRIVE)
    shell.run(line)
    cmd = yaml.safe_load(shell.run('ros2 topic echo /diff_drive_controller/cmd_vel --once')
                         .split('---')[0])
    assert set(cmd) == {'header', 'twist'}, cmd  # TwistStamped, as Jazzy's controller takes
    time.sleep(4.0)
    odom = yaml.safe_load(shell.run('ros2 topic echo /diff_drive_controller/odom --once')
                          .split('---')[0])
    # README: a 1 m circle from the start pose at 0.2 m/s (4 s after the first command).
    assert 0.15 < odom['twist']['twist']['linear']['x'] < 0.25, odom['twist']
    assert all(shell.alive()), procs.log('1-controller')[-2000:]


def test_the_lifecycle_recipe_configures_and_activates(shell, procs):
    lines = readme_block('ros2 lifecycle set /controller activate')
    outs = [shell.run(line) for line in lines]
    assert outs[1:] == ['Transitioning successful\n'] * 2, outs
    assert all(shell.alive())


def test_a_recipe_line_the_stand_in_does_not_know_fails():
    r = subprocess.run([sys.executable, str(ROOT / 'test' / 'ros2_cli.py'), 'bag', 'record',
                        '/odom'], capture_output=True, text=True)
    assert r.returncode == 2 and 'not supported' in r.stderr
    # and the lines of a block are whole commands: continuations and open quotes joined
    lines = readme_block('/plan nav_msgs/msg/Path')
    assert any(ln.startswith('ros2 topic pub') and ln.rstrip().endswith(']}"')
               for ln in lines), lines


def test_the_bag_recipes_replay_at_4x_and_reprocess(shell, procs, tmp_path):
    """
    Play the demo's bag at 4x to a listener; reprocess it into an observer, as recorded.

    The bag is a 5 s lockstep run of the node set (as the demo's, with the recommended
    preset), where the recipes expect the demo's.
    """
    import json
    from btsmc_ros.bags.reader import open_bag
    from btsmc_ros.nodes.convert import stamp_ns
    from dds import read_bag, RosClient, wait_for
    play, obs, rec, again = readme_block('reprocess: a recording')
    bag = tmp_path / 'runs' / 'demo' / 'bag'
    r = subprocess.run(['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--mode', 'lockstep',
                        '--duration', '5', '--record', str(bag), '--logs',
                        str(tmp_path / 'demo-logs')], env=procs.env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    topics = {n: t.msgtype for n, t in open_bag(bag).topics.items()}
    recorded = read_bag(bag)
    # "waiting until each topic has a subscriber": a listener on every topic.
    got = tmp_path / 'got.json'
    counter = procs.start('counter', sys.executable, ROOT / 'test' / 'raw_counter.py', got,
                          *(f'{n}={t}' for n, t in topics.items()))
    assert wait_for(lambda: 'subscribed' in procs.log('counter'), 30), procs.log('counter')
    t0 = time.monotonic()
    shell.run(play, timeout=120.0, to_the_end=True)
    took = time.monotonic() - t0
    procs.stop(counter)
    heard = json.loads(got.read_text())
    # Every message, and without waiting out replay.wait_timeout for a topic nobody
    # subscribes to (1 s start delay + 30 s; the play itself is a quarter of 5 s, and
    # start-up took up to 15 s on a loaded machine).
    waited_out = 1.0 + 30.0
    assert {n: len(v) for n, v in heard.items()} == {n: len(v) for n, v in recorded.items()}
    assert took < waited_out, took
    # The reprocess: the recorded estimate again, sample for sample (the same preset on
    # the same odometry and commands), none lost while the observer warms up.
    shell.run(obs)
    shell.run(rec)
    # The replay waits for the observer, not for the recorder: the next line once the
    # recorder hears the observer (seconds on a loaded machine), as a user would.
    client = RosClient(procs.env)
    try:
        g = client.node
        assert wait_for(lambda: (client.spin(0.1), g.count_publishers('/disturbance_estimate')
                                 and g.count_subscribers('/disturbance_estimate'))[1], 30)
    finally:
        client.close()
    time.sleep(1.0)
    t0 = time.monotonic()
    shell.run(again, timeout=120.0, to_the_end=True)
    took = time.monotonic() - t0
    time.sleep(1.0)
    for p in shell.nodes:
        procs.stop(p)
    assert took < waited_out, took
    orig = {stamp_ns(m.header.stamp): m for _, _, m in recorded['/disturbance_estimate']}
    new = {stamp_ns(m.header.stamp): m
           for _, _, m in read_bag(tmp_path / 'reprocessed')['/disturbance_estimate']}
    assert len(orig) == 501 and len(new) >= 0.98 * len(orig), (len(new), procs.log('0-observer'))
    worst = max(abs(new[k].twist.linear.y - orig[k].twist.linear.y) for k in new if k in orig)
    assert worst < 1e-3


def test_the_two_robot_recipe_runs_two_node_sets_side_by_side(shell, procs, tmp_path):
    lines = readme_block('--namespace robot2')
    assert len(lines) == 2
    # The user's two files: each robot's own odometry frame (REP-105, several robots).
    for i in (1, 2):
        (tmp_path / f'my_robot{i}.yaml').write_text(
            f'/**:\n  ros__parameters:\n    frame_id: robot{i}/odom\n')
    for line in lines:
        shell.run(line)
    for i in (1, 2):
        # Each robot's odometry in its own namespace and frame: no cross-talk.
        out = shell.run(f'ros2 topic echo /robot{i}/odom --once', timeout=60.0)
        assert f'frame_id: robot{i}/odom' in out, out
    assert all(shell.alive()), procs.log('0-nodes.sh')[-2000:] + procs.log('1-nodes.sh')[-2000:]
    for i in (1, 2):
        log = procs.log(f'{i - 1}-nodes.sh')
        assert f"namespace 'robot{i}'" in log, log[-2000:]
    # Stopped as Ctrl-C or a service manager stops it (the same trap; SIGTERM here, since
    # a shell that starts the suite in the background leaves its children ignoring SIGINT):
    # nodes.sh stops its nodes (SIGKILL after 10 s), then exits.
    for p in shell.nodes:
        p.terminate()
    for p in shell.nodes:
        p.wait(30.0)
    assert [p.returncode for p in shell.nodes] == [130, 130]
