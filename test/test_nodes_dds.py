"""The real node set over DDS: paper scenario, determinism, standalone use, safety."""

import json
import math
from pathlib import Path
import re
import subprocess
import time

from btsmc_ros.core.params import load_preset
from btsmc_ros.core.simulation import simulate
from btsmc_ros.nodes.convert import stamp_ns
from dds import bag_story, proc_table, read_bag, ROOT, ros_env, VENV
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.dds
CFG = ROOT / 'config' / 'recommended.yaml'
NODE_SET = ('sim_robot', 'reference', 'observer', 'controller', 'recorder')


@pytest.mark.load_free
def test_demo_runs_the_paper_scenario_through_the_node_set(tmp_path):
    """
    The demo as README runs it: its files, the paper's figures, and a soak of its node set.

    The soak (the full one: bench/node_set.py --duration 1800) is read off the same 60
    simulated seconds: memory, period and deadlines.
    """
    out = tmp_path / 'demo'
    t0 = time.monotonic()
    p = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'demo.sh'), '--out', str(out)],
                         env=ros_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    rss = {}
    while p.poll() is None:
        for _, (name, _, mb) in proc_table(p.pid).items():
            rss.setdefault(name, []).append(mb)
        time.sleep(0.5)
    wall = time.monotonic() - t0
    assert p.returncode == 0, p.stderr.read()[-3000:]
    m = json.loads((out / 'metrics.json').read_text())
    for f in ('report.md', 'trajectory.png', 'errors.png', 'disturbance.png',
              'commands.png', 'bag/metadata.yaml'):
        assert (out / f).is_file(), f
    # What must hold (issue 3), from the recorded bag.
    assert m['t_c'] is not None and m['t_c'] <= 10.0
    assert max(m['max_abs_e_pre'][:2]) <= 0.05 and max(m['max_abs_e_post'][:2]) <= 0.05
    assert m['recovery_s'] is not None and m['recovery_s'] <= 1.0
    assert max(m['max_abs_f_tilde']) <= 0.05
    assert m['samples'] == 6001 and m['input_waits'] == 0, bag_story(out / 'bag')
    # The same figures as the offline core, within a stated tolerance: 1e-4 m (rad, m/s)
    # on every maximum, one sample on the times.
    off = simulate(load_preset('recommended')).metrics()
    assert abs(m['t_c'] - off['t_c']) <= 0.0101
    assert abs(m['recovery_s'] - off['recovery_s']) <= 0.0101
    for key in ('max_abs_e_pre', 'max_abs_e_post', 'max_abs_f_tilde', 'rms_f_tilde'):
        assert m[key] == pytest.approx(off[key], abs=1e-4), key
    print(f'demo wall time {wall:.1f} s')
    # The soak: every node seen, memory settled, every step taken on time.
    assert set(rss) == set(NODE_SET), rss
    for name, series in rss.items():
        # Bound: 8 MB from the first quarter to the end (the bag's index grows in the
        # recorder; Python allocators settle in the others).
        early = series[len(series) // 4]
        assert series[-1] - early < 8.0, (name, early, series[-1])
    msgs = read_bag(out / 'bag')
    t = np.array(sorted({stamp_ns(m.header.stamp) for _, _, m in msgs['/odom']}))
    assert t.size == 6001
    assert np.all(np.diff(t) == 10_000_000)  # no drift, no missed step
    assert '(0 command time-outs)' in (out / 'logs' / 'sim_robot.log').read_text()
    meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data']['dropped_messages'] == '0'
    diag = {}
    for _, _, arr in msgs['/diagnostics']:
        for st in arr.status:
            if st.name.endswith('barrier SMC'):
                diag = {kv.key: kv.value for kv in st.values}
    assert diag['input_waits'] == '0' and diag['timeouts'] == '0'
    # The last report may precede the last step by up to two diagnostics periods (100
    # steps each): the one due at the end can be lost to the shutdown (5900 once, at nice
    # 10 beside the suite's other shards).
    assert 5801 <= int(diag['steps']) <= 6001
    _check_the_evo_recipe(out / 'bag', msgs, tmp_path)


def _check_the_evo_recipe(bag, msgs, tmp_path):
    """Check that README's evo line on the demo's bag gives README's figures, and the bag's."""
    readme = (ROOT / 'README.md').read_text()
    line = re.search(r'^evo_ape bag2 runs/<demo>/bag (.*)$', readme, re.M).group(1).split()
    said = re.search(r'APE \(translation, not aligned\) max ([0-9.]+) m, RMSE ([0-9.]+) m, '
                     r'mean ([0-9.]+) m', readme)
    r = subprocess.run([str(VENV / 'bin' / 'evo_ape'), 'bag2', str(bag)] + line,
                       capture_output=True, text=True, timeout=120,
                       env={**ros_env(), 'HOME': str(tmp_path)})  # evo keeps settings there
    assert r.returncode == 0, r.stderr[-2000:]
    got = {k: float(v) for k, v in re.findall(r'^\s*(max|rmse|mean)\s+([0-9.eE+-]+)$',
                                              r.stdout, re.M)}
    for key, text in zip(('max', 'rmse', 'mean'), said.groups()):
        digits = len(text.split('.')[1])
        assert round(got[key], digits) == float(text), (key, got, text)
    # The same figures from the bag: reference and odometry paired by stamp, from 1 s.
    pos = {topic: {stamp_ns(m.header.stamp): np.array([m.pose.pose.position.x,
                                                      m.pose.pose.position.y,
                                                      m.pose.pose.position.z])
                   for _, _, m in msgs[topic]} for topic in ('/reference', '/odom')}
    start = min(pos['/odom']) + 10**9
    e = np.array([np.linalg.norm(pos['/reference'][t] - pos['/odom'][t])
                  for t in sorted(set(pos['/reference']) & set(pos['/odom'])) if t >= start])
    assert got['max'] == pytest.approx(e.max(), abs=1e-6)
    assert got['rmse'] == pytest.approx(np.sqrt(np.mean(e ** 2)), abs=1e-6)
    assert got['mean'] == pytest.approx(e.mean(), abs=1e-6)


@pytest.mark.load_free
def test_node_set_stops_when_a_node_dies(tmp_path):
    """A node that exits (here: a refused parameter) ends nodes.sh at once, naming its log."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    control: {k_p: -1.0}\n')
    t0 = time.monotonic()
    r = subprocess.run(['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--params', str(bad),
                        '--mode', 'lockstep', '--duration', '60', '--logs', str(tmp_path)],
                       env=ros_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert 'controller.log' in r.stderr and 'control.k_p' in r.stderr
    assert time.monotonic() - t0 < 30.0  # not the 60 s scenario: it stopped


def _lockstep_runs(tmp_path, names, seconds=5):
    """Record lockstep runs side by side, each in its own domain ('one*': one process)."""
    started = []
    for name in names:
        cmd = ['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--mode', 'lockstep', '--duration',
               str(seconds), '--record', str(tmp_path / name / 'bag'), '--logs',
               str(tmp_path / name / 'logs')] + ['--one-process'] * name.startswith('one')
        started.append(subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True,
                                        start_new_session=True))
    for p in started:
        _, err = p.communicate(timeout=180)
        assert p.returncode == 0, err[-3000:]
    return [read_bag(tmp_path / name / 'bag') for name in names]


@pytest.mark.load_free
def test_lockstep_is_deterministic_to_the_last_bit(tmp_path):
    """
    Two runs agree to the bit, and the one-process node set agrees with both.

    The three run side by side, which loads the machine as well: lockstep's result does
    not depend on how fast each node is.
    """
    runs = _lockstep_runs(tmp_path, ('a', 'b', 'one'))
    # A step sent again while discovery completes is recorded twice: compare by stamp.
    odom = [{stamp_ns(m.header.stamp): raw for _, raw, m in r['/odom']} for r in runs]
    assert len(odom[0]) == 501
    assert odom[0] == odom[1] == odom[2]
    # controller_state by its stamp too (data[0]): a state recorded twice (a step sent
    # again) shifts a list without any computation differing.
    states = [{m.data[0]: raw for _, raw, m in r['/controller_state']} for r in runs]
    common = set(states[0]) & set(states[1]) & set(states[2])
    # Every step in every bag: the recorder was matched before the first step.
    assert len(common) == 501, [len(s) for s in states]
    assert all(states[0][k] == states[1][k] == states[2][k] for k in common)


def test_ros2_run_resolution_and_startup_refusal():
    from ament_index_python.packages import get_package_prefix
    import os
    os.environ['AMENT_PREFIX_PATH'] = str(VENV)
    prefix = Path(get_package_prefix('btsmc_ros'))
    assert prefix == VENV
    for exe in ('sim_robot', 'reference', 'observer', 'controller', 'recorder', 'node_set'):
        path = prefix / 'lib' / 'btsmc_ros' / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    r = subprocess.run([str(prefix / 'lib' / 'btsmc_ros' / 'controller'), '--ros-args', '-p',
                        'gain.eps:=-1.0'], env=ros_env(), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert 'gain.eps' in r.stderr and '1e-09' in r.stderr and '10.0' in r.stderr


def test_runtime_parameter_set_is_validated(procs):
    from rclpy.parameter import Parameter
    from rcl_interfaces.srv import GetParameters, SetParameters
    from dds import RosClient
    ctl = procs.start('controller', VENV / 'bin' / 'controller', '--ros-args', '--params-file',
                      CFG)
    client = RosClient(procs.env, 'param_client')
    try:
        node, call = client.node, client.call
        cli = node.create_client(SetParameters, '/controller/set_parameters')
        get = node.create_client(GetParameters, '/controller/get_parameters')
        assert cli.wait_for_service(timeout_sec=30.0)

        def set_one(name, value):
            req = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                    .to_parameter_msg()])
            return call(cli, req).results[0]

        # Refused with name, value and range (rclpy's range check or the schema's), and the
        # old value kept.
        res = set_one('gain.eps', -1.0)
        assert not res.successful
        for part in ('gain.eps', '-1.0', '1e-09', '10.0'):
            assert part in res.reason, res.reason
        res = set_one('switching.mode', 'tanh')
        assert not res.successful and "one of ('implicit', 'sign', 'sat')" in res.reason
        res = set_one('observer.L', [1.0, 2.0])
        assert not res.successful and 'needs 3 values' in res.reason
        val = call(get, GetParameters.Request(names=['gain.eps'])).values[0].double_value
        assert val == 0.05
        # A law parameter restarts the loop from zero: refused while commanding, with the
        # reason; taken once ~/enable false has stopped the commands.
        res = set_one('gain.eps', 0.04)
        assert not res.successful and '~/enable false' in res.reason, res.reason
        assert call(get, GetParameters.Request(names=['gain.eps'])).values[0].double_value == 0.05
        from std_srvs.srv import SetBool
        enable = node.create_client(SetBool, '/controller/enable')
        assert enable.wait_for_service(timeout_sec=30.0)
        assert call(enable, SetBool.Request(data=False)).success
        assert set_one('gain.eps', 0.04).successful
        assert call(get, GetParameters.Request(names=['gain.eps'])).values[0].double_value == 0.04
        assert call(enable, SetBool.Request(data=True)).success
        # Read at start-up only: refused with the reason, not accepted and ignored (a
        # cmd_vel type changed under a live publisher used to kill the node).
        res = set_one('cmd_vel_stamped', True)
        assert not res.successful and 'read-only' in res.reason, res.reason
        res = set_one('reference.type', 'path')
        assert not res.successful and 'needs a restart' in res.reason, res.reason
        assert call(get, GetParameters.Request(names=['reference.type'])).values[0] \
            .string_value == 'paper'
        assert set_one('frame_id', 'map').successful  # applied to the odometry watch
    finally:
        client.close()
    assert procs.stop(ctl) == 0
    log = procs.log('controller')
    assert "['gain.eps'] applied while not commanding" in log, log[-2000:]
    assert "['frame_id'] applied (nothing reset)" in log, log[-2000:]


@pytest.mark.quiet
def test_controller_alone_against_a_plain_odom_robot_and_odom_timeout(procs, tmp_path):
    """
    The controller with its own reference and observer; coasting, then zero at the time-out.

    Quiet (run alone): in real time the recommended preset (the paper's gains, no limits)
    answers a stall of the node with a large command (|omega| 100 rad/s once beside the
    suite's other shards), which is not what this test is about.
    """
    bag = tmp_path / 'bag'
    b = VENV / 'bin'
    rec = procs.start('recorder', b / 'recorder', '--ros-args', '-p', f'bag.path:={bag}')
    # No observer, no reference node: the controller runs its own of both.
    ctl = procs.start('controller', b / 'controller', '--ros-args', '--params-file', CFG)
    time.sleep(2.0)
    sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '--params-file', CFG, '-p',
                      'lockstep.min_odom_subscribers:=2')
    time.sleep(6.0)
    procs.stop(sim)  # the robot goes silent
    time.sleep(1.5)
    procs.stop(ctl)
    procs.stop(rec)
    msgs = read_bag(bag)
    state = [m.data for _, _, m in msgs['/controller_state']]
    assert len(state) > 300
    s1, s2 = state[-1][1], state[-1][2]
    assert abs(s1) < 0.05 and abs(s2) < 0.05
    # Until odom_timeout (0.5 s) the law coasts on the predicted pose, once a period;
    # from then on, only zero velocity.
    last_odom = msgs['/odom'][-1][0]
    late = [(t, m) for t, _, m in msgs['/cmd_vel'] if t > last_odom]
    zero = [t for t, m in late if m.linear.x == 0.0 and m.angular.z == 0.0]
    assert zero, 'no stop after the odometry stopped'
    assert last_odom + 0.5e9 <= zero[0] <= last_odom + 0.6e9
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for t, m in late if t >= zero[0])
    coasted = [m for t, m in late if last_odom + 0.05e9 < t < zero[0]]
    assert len(coasted) >= 10 and all(0.0 < m.linear.x < 5.0 for m in coasted)
    ctl_log = procs.log('controller')
    assert 'internal observer' in ctl_log and 'zero velocity' in ctl_log
    assert 'driving on the predicted pose' in ctl_log
    assert all(math.isfinite(m.linear.x) for _, _, m in msgs['/cmd_vel'])


@pytest.mark.quiet
def test_diff_drive_example_on_a_twiststamped_robot(procs, tmp_path):
    """The real-robot file in real time; quiet: beside the other shards |s| reached 0.11 m once."""
    # The README's real-robot example file, against sim_robot speaking TwistStamped at
    # 50 Hz with no disturbance, remapped as for diff_drive_controller.
    bag = tmp_path / 'bag'
    b = VENV / 'bin'
    remap = ['-r', 'odom:=/diff_drive_controller/odom', '-r',
             'cmd_vel:=/diff_drive_controller/cmd_vel']
    rec = procs.start('recorder', b / 'recorder', '--ros-args', '-p', f'bag.path:={bag}',
                      '-p', 'cmd_vel_stamped:=true', '-p',
                      'bag.topics:=[/diff_drive_controller/odom,/diff_drive_controller/cmd_vel,'
                      'controller_state]')
    ctl = procs.start('controller', b / 'controller', '--ros-args', '--params-file',
                      ROOT / 'config' / 'diff_drive_robot.yaml', *remap)
    time.sleep(2.0)
    sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '-p', 'sim.rate:=50.0',
                      '-p', 'cmd_vel_stamped:=true', '-p', 'disturbance.type:=none',
                      '-p', 'sim.initial_pose:=[0.0, 0.0, 0.0]', *remap)
    time.sleep(8.0)
    for p in (sim, ctl, rec):
        procs.stop(p)
    msgs = read_bag(bag)
    cmds = [m for _, _, m in msgs['/diff_drive_controller/cmd_vel']]
    assert len(cmds) > 200
    assert all(m.header.frame_id == 'base_link' for m in cmds)
    assert max(abs(m.twist.linear.x) for m in cmds) <= 0.5 + 1e-12
    assert max(abs(m.twist.angular.z) for m in cmds) <= 1.5 + 1e-12
    state = [m.data for _, _, m in msgs['/controller_state']]
    late = state[len(state) // 2:]
    assert max(max(abs(s[1]), abs(s[2])) for s in late) < 0.05


@pytest.mark.load_free
def test_four_robots_in_four_namespaces_do_not_cross_talk(tmp_path):
    env = ros_env()  # one domain for both: isolation must come from the namespaces
    runs = {}
    poses = {'r1': -2.0, 'r2': -1.0, 'r3': 0.0, 'r4': 1.0}
    for ns, x0 in poses.items():
        pose = f'[{x0}, 2.0, 0.0]'
        f = tmp_path / f'{ns}.yaml'
        f.write_text(f'/**:\n  ros__parameters:\n    sim:\n      initial_pose: {pose}\n')
        runs[ns] = subprocess.Popen(
            ['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--namespace', ns, '--params', str(f),
             '--mode', 'lockstep', '--duration', '5', '--record', str(tmp_path / ns / 'bag'),
             '--logs', str(tmp_path / ns / 'logs')],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
    for ns, p in runs.items():
        out, _ = p.communicate(timeout=180)
        assert p.returncode == 0, out[-3000:]
    solo = {}
    for ns in runs:
        msgs = read_bag(tmp_path / ns / 'bag')
        assert {t for t in msgs if t != '/diagnostics'} <= {
            f'/{ns}/{n}' for n in ('odom', 'cmd_vel', 'reference', 'reference_path',
                                   'disturbance_estimate', 'disturbance', 'state_estimate',
                                   'controller_state')}
        odom = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m
                for _, _, m in msgs[f'/{ns}/odom']}
        missing = sorted(set(range(0, 5_000_000_001, 10_000_000)) - set(odom))
        assert len(odom) == 501, (  # its own 5 s at 100 Hz, no foreign stamps
            ns, f'{len(missing)} missing from {missing[:1]} to {missing[-1:]} ns',
            (tmp_path / ns / 'logs' / 'recorder.log').read_text()[-1500:],
            (tmp_path / ns / 'logs' / 'sim_robot.log').read_text()[-1500:])
        solo[ns] = odom[0].pose.pose.position.x
        state = [m.data for _, _, m in msgs[f'/{ns}/controller_state']]
        assert max(abs(state[-1][1]), abs(state[-1][2])) < 0.05
    assert solo == poses


@pytest.mark.load_free
def test_lockstep_waits_for_the_recorder_to_match_every_awaited_publisher(procs, tmp_path):
    """sim_robot's first step waits for recorder/ready, which waits for each awaited topic."""
    from dds import RosClient, wait_for
    from nav_msgs.msg import Odometry
    b = VENV / 'bin'
    bag = tmp_path / 'bag'
    rec = procs.start('recorder', b / 'recorder', '--ros-args', '-p', f'bag.path:={bag}',
                      '-p', 'bag.topics:=[odom, reference, state_estimate]',
                      '-p', 'bag.wait_for_publishers:=[odom, reference, plan]')
    sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '-p', 'clock.mode:=lockstep',
                      '-p', 'lockstep.min_odom_subscribers:=1', '-p',
                      'lockstep.wait_for_recorder:=true', '-p', 'lockstep.settle_time:=0.2',
                      '-p', 'sim.duration:=0.0')
    client = RosClient(procs.env)
    try:
        got = []
        client.node.create_subscription(Odometry, 'odom', got.append, 10)
        # Matched with sim_robot's odom, not yet with a reference publisher: no step.
        client.spin(4.0)
        assert got == [], 'lockstep started before the recorder was ready'
        pub = client.node.create_publisher(Odometry, 'reference', 10)
        end = time.monotonic() + 20.0
        while not got and time.monotonic() < end:
            client.spin(0.1)
        assert got, 'lockstep did not start once the recorder was matched'
        del pub
    finally:
        client.close()
    procs.stop(sim)
    procs.stop(rec)
    log = procs.log('recorder')
    assert 'not waiting for /plan, which bag.topics does not record' in log
    assert 'matched with a publisher on each of 2 awaited topics: ready' in log
    assert wait_for(lambda: (bag / 'metadata.yaml').exists(), 5.0)


@pytest.mark.load_free
def test_a_lockstep_resend_repeats_the_odometry_not_the_truth(procs):
    """With no command a step is sent again: odom and /clock again, ground_truth once."""
    from dds import RosClient
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    b = VENV / 'bin'
    client = RosClient(procs.env)
    try:
        got = {'odom': [], 'ground_truth': [], 'disturbance': []}
        for topic, kind in (('odom', Odometry), ('ground_truth', Odometry),
                            ('disturbance', TwistStamped)):
            client.node.create_subscription(
                kind, topic, lambda m, t=topic: got[t].append(stamp_ns(m.header.stamp)), 100)
        # 0.2 s at 50 Hz with nobody answering: each of the 11 steps sent 3 times (2
        # resends, 50 ms apart), then advanced on the last command.
        sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '-p',
                          'clock.mode:=lockstep', '-p', 'sim.rate:=50.0', '-p',
                          'sim.duration:=0.2', '-p', 'sim.exit_at_end:=true', '-p',
                          'clock.step_timeout:=0.05', '-p', 'clock.max_resends:=2', '-p',
                          'lockstep.min_odom_subscribers:=1', '-p', 'lockstep.settle_time:=0.5')
        end = time.monotonic() + 60.0
        while sim.poll() is None and time.monotonic() < end:
            client.spin(0.1)
        client.spin(0.5)
    finally:
        client.close()
    assert sim.wait(10) == 0, procs.log('sim_robot')[-2000:]
    steps = sorted(set(got['ground_truth']))
    assert len(steps) == 11 and np.all(np.diff(steps) == 20_000_000), steps
    assert sorted(got['ground_truth']) == steps and sorted(got['disturbance']) == steps
    assert sorted(got['odom']) == sorted(3 * steps), got['odom']
