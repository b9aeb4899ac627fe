"""Identification of the command path: known robots in, their delay, lag and gain out."""

import math
import subprocess
import time

from btsmc_ros import zoo
from btsmc_ros.bags.writer import BagWriter
from btsmc_ros.core import factory, identification as idn
from btsmc_ros.core.actuation import CommandModel
from btsmc_ros.core.excitation import Excitation
from btsmc_ros.core.params import load_preset, read_params_file
from btsmc_ros.core.simulation import simulate_excitation
from dds import VENV
import numpy as np
import pytest
import yaml

B = VENV / 'bin'


def first_order_robot(delay, lag, gain, rate=50.0, noise=0.001, seed=0, duration=24.0,
                      w_amp=1.2):
    """
    Simulate a robot written independently of the fit: Euler at 0.1 ms, delay, lag.

    Commands are random steps (held 0.4-1.2 s) in v and omega at once, sent at each
    odometry sample; returns a Recording.
    """
    rng = np.random.default_rng(seed)
    h, period = 1e-4, 1.0 / rate
    n = int(duration / period)
    levels = []
    t = 0.0
    while t < duration:
        levels.append((t, rng.uniform(-0.4, 0.4), rng.uniform(-w_amp, w_amp)))
        t += rng.uniform(0.4, 1.2)
    lt = np.array([lv[0] for lv in levels])
    t_ns = np.round(np.arange(n) * period * 1e9).astype(np.int64)
    u = np.array([levels[np.searchsorted(lt, k * period, side='right') - 1][1:]
                  for k in range(n)])
    x = np.zeros(2)
    pose = np.zeros(3)
    q = np.zeros((n, 3))
    steps = int(round(period / h))
    for k in range(n):
        q[k] = pose + rng.normal(0.0, noise, 3)
        for i in range(steps):
            tt = k * period + i * h - delay
            j = int(math.floor(tt / period + 1e-9))
            uc = u[j] if j >= 0 else np.zeros(2)
            x += h * (uc - x) / np.array(lag)
            v, w = gain[0] * x[0], gain[1] * x[1]
            pose += h * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
    return idn.Recording(t_odom=t_ns, q=q, t_cmd=t_ns.copy(), u=u)


def test_fit_recovers_a_known_first_order_robot():
    rec = first_order_robot(delay=0.04, lag=(0.08, 0.04), gain=(0.97, 1.05))
    ident = idn.identify(rec)
    assert ident.rate_hz == pytest.approx(50.0)
    for fit, lag, gain in ((ident.v, 0.08, 0.97), (ident.omega, 0.04, 1.05)):
        assert abs(fit.delay - 0.04) < 0.005, idn.summary(ident)
        assert abs(fit.lag - lag) < 0.1 * lag, idn.summary(ident)
        assert abs(fit.gain - gain) < 0.01, idn.summary(ident)
        assert fit.r2 > 0.99
        assert fit.delay_range[0] <= 0.04 <= fit.delay_range[1]
    assert abs(ident.delay - 0.04) < 0.005
    assert ident.noise[0] == pytest.approx(0.001, rel=0.15)
    assert not ident.warnings, ident.warnings


def test_a_recording_that_does_not_excite_says_so():
    """A constant command (a circle at one speed) cannot tell delay from lag."""
    rec = first_order_robot(delay=0.02, lag=(0.05, 0.03), gain=(1.0, 1.0))
    rec.u[:] = (0.2, 0.2)
    ident = idn.identify(rec)
    assert any('changed too little' in w for w in ident.warnings), ident.warnings


def zoo_truth(p):
    """Delay (s) and lags (s) of a zoo robot with P servos, from its parameters."""
    r_t = p['robot.track'] * (1.0 + p['robot.track_error'])
    T = p['robot.servo_time_constant']
    # (m/2) dv/dt = (kv / r^2)(u - v) sets kv; the same kv turns the body with
    # I dw/dt = (kv b_t^2 / 2 r^2)(u b / b_t - w): a time constant 4 I T / (m b_t^2).
    return (p['robot.delay'] / p['sim.rate'], T,
            4.0 * p['robot.inertia'] * T / (p['robot.mass'] * r_t * r_t))


@pytest.mark.parametrize('effect,rate', [('all', 50.0), ('all_servo150', 50.0),
                                         ('all_delay3', 100.0)])
def test_zoo_robots_within_one_sample_and_a_quarter_of_the_lag(effect, rate):
    p = zoo.run_params({'effect': effect, 'rate_hz': rate, 'reference': 'circle',
                        'disturbance': 'none', 'controller': 'real_robot', 'seed': 1})
    ident = idn.identify(simulate_excitation(p, Excitation(20.0, p['limits.v_max'],
                                                           p['limits.omega_max'])))
    delay, lag_v, lag_w = zoo_truth(p)
    assert abs(ident.delay - delay) <= 1.0 / rate, idn.summary(ident)
    assert abs(ident.v.lag - lag_v) <= 0.25 * lag_v, idn.summary(ident)
    assert abs(ident.omega.lag - lag_w) <= 0.25 * lag_w, idn.summary(ident)
    # The calibration error: radii +3 % / -1 % (mean +1 %), track +3 %; the servos hold
    # the wheels at the commanded speeds, so v is 1.01 and omega 1.01 / 1.03 of the command.
    assert ident.v.gain == pytest.approx(1.01, abs=0.01)
    assert ident.omega.gain == pytest.approx(1.01 / 1.03, abs=0.01)


def test_params_rescale_the_observer_to_the_rate_and_keep_seen_limits():
    rec = first_order_robot(delay=0.01, lag=(0.05, 0.03), gain=(1.0, 1.0), rate=100.0,
                            duration=20.0, w_amp=1.6)
    ident = idn.identify(rec)
    base = load_preset('diff_drive_robot')
    params, notes = factory.controller_params(ident, base)
    assert params['expected_rate'] == pytest.approx(100.0)
    # Per-sample gains tuned at 50 Hz, at 100 Hz: times (50 / 100) ** 0.25.
    assert params['observer.K2'] == pytest.approx([k / 2.0 ** 0.25
                                                   for k in base['observer.K2']], abs=1e-6)
    assert params['compensation.lag_omega'] == pytest.approx(0.03, abs=0.005)
    # The steps reached 0.4 m/s of the preset's 0.5 (v_max narrowed) and more than its
    # 1.5 rad/s (omega_max kept: never widened).
    assert params['limits.v_max'] < 0.45 and 'limits.v_max' in notes[0]
    assert 'limits.omega_max' not in params
    load_preset('diff_drive_robot', params)  # every value within its range


def test_command_model_lags_each_axis_by_its_own_time_constant():
    m = CommandModel(delay=0.0, lag=0.1, lag_omega=0.02)
    m.advance(0)
    m.send((1.0, 1.0))
    m.advance(50_000_000)
    assert m.velocity[0] == pytest.approx(1.0 - math.exp(-0.5))
    assert m.velocity[1] == pytest.approx(1.0 - math.exp(-2.5))


def _write_bag(path, rec, odom_latency_ns=3_000_000, cmd_latency_ns=4_000_000):
    """Store the recording as ros2 bag record would: log times after the stamps."""
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    w = BagWriter(path, chunk_size=64 * 1024)
    w.add_topic('/diff_drive_controller/odom', 'nav_msgs/msg/Odometry')
    w.add_topic('/diff_drive_controller/cmd_vel', 'geometry_msgs/msg/TwistStamped')
    w.add_topic('/tf_static', 'tf2_msgs/msg/TFMessage')
    z36 = np.zeros(36)
    vec = T['geometry_msgs/msg/Vector3']
    events = [(int(t) + odom_latency_ns, 0, k) for k, t in enumerate(rec.t_odom)]
    events += [(int(t) + cmd_latency_ns, 1, k) for k, t in enumerate(rec.t_cmd)]
    for log_ns, kind, k in sorted(events):
        if kind == 0:
            t = int(rec.t_odom[k])
            x, y, th = rec.q[k]
            msg = T['nav_msgs/msg/Odometry'](
                header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                    sec=t // 10**9, nanosec=t % 10**9), frame_id='odom'),
                child_frame_id='base_link',
                pose=T['geometry_msgs/msg/PoseWithCovariance'](
                    pose=T['geometry_msgs/msg/Pose'](
                        position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                        orientation=T['geometry_msgs/msg/Quaternion'](
                            x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))),
                    covariance=z36),
                twist=T['geometry_msgs/msg/TwistWithCovariance'](
                    twist=T['geometry_msgs/msg/Twist'](linear=vec(x=0.0, y=0.0, z=0.0),
                                                       angular=vec(x=0.0, y=0.0, z=0.0)),
                    covariance=z36))
            w.write('/diff_drive_controller/odom', log_ns,
                    ts.serialize_cdr(msg, 'nav_msgs/msg/Odometry'))
        else:
            v, om = rec.u[k]
            msg = T['geometry_msgs/msg/TwistStamped'](
                header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                    sec=0, nanosec=0), frame_id=''),  # a teleop that does not stamp
                twist=T['geometry_msgs/msg/Twist'](linear=vec(x=v, y=0.0, z=0.0),
                                                   angular=vec(x=0.0, y=0.0, z=om)))
            w.write('/diff_drive_controller/cmd_vel', log_ns,
                    ts.serialize_cdr(msg, 'geometry_msgs/msg/TwistStamped'))
    w.close()
    return path


def test_btsmc_identify_reads_a_bag_and_writes_a_params_file(tmp_path):
    rec = first_order_robot(delay=0.04, lag=(0.08, 0.04), gain=(1.0, 1.0), duration=20.0)
    bag = _write_bag(tmp_path / 'robot', rec)
    out = tmp_path / 'robot.yaml'
    r = subprocess.run([B / 'btsmc-identify', bag, '--out', out], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert '/diff_drive_controller/odom' in r.stdout
    params = read_params_file(out)
    # The command's log time, moved by the odometry's latency: the delay as the
    # controller counts it (from the stamp of the odometry a command answers), less the
    # 1 ms the command took to reach the bag after the odometry.
    assert params['compensation.delay'] == pytest.approx(0.039, abs=0.003)
    assert params['compensation.lag'] == pytest.approx(0.08, rel=0.1)
    assert params['expected_rate'] == pytest.approx(50.0)
    text = out.read_text()
    assert text.startswith('# Identified by btsmc_ros') and 'ros__parameters' in text
    assert yaml.safe_load(text)['/**']['ros__parameters']['compensation']['lag_omega'] > 0


def test_btsmc_identify_names_what_a_bag_lacks(tmp_path):
    rec = first_order_robot(delay=0.02, lag=(0.05, 0.03), gain=(1.0, 1.0), duration=2.0)
    bag = tmp_path / 'odom_only'
    w = BagWriter(bag)
    w.add_topic('/odom', 'nav_msgs/msg/Odometry')
    w.close()
    r = subprocess.run([B / 'btsmc-identify', bag], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1
    assert 'no cmd-vel topic' in r.stderr and "'/odom'" in r.stderr
    r = subprocess.run([B / 'btsmc-identify', _write_bag(tmp_path / 'short', rec), '--odom',
                        '/odom'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and 'no topic /odom' in r.stderr


@pytest.mark.dds
def test_identify_node_excites_sim_robot_and_writes_the_file(procs, tmp_path):
    from dds import ROOT, write_params_file
    run = {'effect': 'all_servo100', 'rate_hz': 50.0, 'reference': 'circle',
           'disturbance': 'none', 'controller': 'real_robot', 'seed': 2}
    p = zoo.run_params(run)
    robot = {k: v for k, v in p.items() if k.split('.')[0] in ('robot', 'sim')}
    robot.update({'clock.mode': 'lockstep', 'cmd_vel_stamped': True, 'sim.duration': 0.0,
                  'lockstep.min_odom_subscribers': 1})
    cfg = write_params_file(tmp_path / 'robot.yaml', robot)
    out = tmp_path / 'identified.yaml'
    remap = ['-r', 'odom:=/diff_drive_controller/odom', '-r',
             'cmd_vel:=/diff_drive_controller/cmd_vel']
    ident = procs.start('identify', B / 'identify', '--ros-args', '--params-file',
                        ROOT / 'config' / 'diff_drive_robot.yaml', '-p',
                        'identify.duration:=13.4', '-p', f'identify.output:={out}', *remap)
    sim = procs.start('sim_robot', B / 'sim_robot', '--ros-args', '--params-file', cfg, *remap)
    assert ident.wait(180) == 0, procs.log('identify')[-3000:]
    procs.stop(sim)
    params = read_params_file(out)
    delay, lag_v, lag_w = zoo_truth(p)
    assert abs(params['compensation.delay'] - delay) <= 0.02, out.read_text()
    assert abs(params['compensation.lag'] - lag_v) <= 0.25 * lag_v, out.read_text()
    assert abs(params['compensation.lag_omega'] - lag_w) <= 0.25 * lag_w, out.read_text()
    assert 'wrote' in procs.log('identify')
    # The file layers on the preset the README names: every value within its range.
    load_preset('diff_drive_robot', params)


@pytest.mark.dds
def test_identify_node_stops_on_lost_odometry(procs, tmp_path):
    from dds import ROOT
    out = tmp_path / 'identified.yaml'
    ident = procs.start('identify', B / 'identify', '--ros-args', '--params-file',
                        ROOT / 'config' / 'diff_drive_robot.yaml', '-p',
                        f'identify.output:={out}')
    sim = procs.start('sim_robot', B / 'sim_robot', '--ros-args', '-p', 'robot.model:=diff_drive',
                      '-p', 'sim.rate:=50.0')
    deadline = time.monotonic() + 60
    while 'starting the excitation' not in procs.log('identify') and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    procs.stop(sim)
    assert ident.wait(30) == 1, procs.log('identify')[-3000:]
    assert 'no odometry for' in procs.log('identify') and not out.exists()


def test_the_file_fixes_a_slow_servo_the_preset_was_not_set_for(tmp_path, capsys):
    """
    Track the 150 ms servo at 100 Hz under the push better with the identified file.

    The preset's 50 ms / 20 ms / 50 Hz values give 1.2x the file's error there (4.8 against
    4.0 mm; they rang, 53 mm, before the observer's damping went from L = 2 to 3).
    """
    from btsmc_ros import bench
    rc = bench.main(['--zoo', '--identify', '--effects', 'all_servo150', '--rates', '100',
                     '--references', 'circle', '--disturbances', 'push', '--seeds', '1',
                     '--jobs', '1', '--json', str(tmp_path / 'id.json')])
    assert rc == 0
    out = capsys.readouterr().out
    assert '| all_servo150 | 100 |' in out and 'yes |' in out
    import json
    runs = {r['controller']: r for r in json.loads((tmp_path / 'id.json').read_text())['runs']}
    hand, fit = runs['real_robot']['max_error_m'], runs['identified']['max_error_m']
    assert fit < 0.9 * hand and fit < 0.01, (hand, fit)


def test_btsmc_identify_writes_no_file_from_a_recording_the_model_does_not_explain(tmp_path):
    """A robot carried by a disturbance the commands know nothing of (the demo's kind)."""
    rec = first_order_robot(delay=0.02, lag=(0.05, 0.03), gain=(1.0, 1.0), duration=20.0)
    t = (rec.t_odom - rec.t_odom[0]) * 1e-9
    rec.q[:, 0] += 0.5 * np.sin(0.7 * t) + 0.3 * t  # drift the commands did not ask for
    out = tmp_path / 'robot.yaml'
    r = subprocess.run([B / 'btsmc-identify', _write_bag(tmp_path / 'carried', rec), '--out',
                        out], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and 'no params file' in r.stderr, r.stdout + r.stderr
    assert 'v: the model explains' in r.stdout and not out.exists()


@pytest.mark.parametrize('effect,rate,warned', [('all_pi_servo250', 100.0, True),
                                                ('all_delay3', 100.0, False),
                                                ('all', 50.0, False)])
def test_a_pi_servo_read_as_delay_is_warned_of(effect, rate, warned):
    """The turn fitted with no lag and several samples of delay beside v's lag: not first order."""
    p = zoo.run_params({'effect': effect, 'rate_hz': rate, 'reference': 'circle',
                        'disturbance': 'none', 'controller': 'real_robot', 'seed': 1})
    ident = idn.identify(simulate_excitation(p, Excitation(20.0, p['limits.v_max'],
                                                           p['limits.omega_max'])))
    said = [w for w in ident.warnings if 'not first order' in w]
    assert bool(said) == warned, idn.summary(ident)
    if warned:  # the PI servo's true delay is one sample, 10 ms; the fit's far more
        assert ident.delay > 0.05 and ident.omega.lag <= idn.NO_LAG, idn.summary(ident)


def test_a_pure_delay_is_not_taken_for_a_pi_servo():
    """Three samples of delay and (almost) no lag on either channel: no such warning."""
    ident = idn.identify(first_order_robot(delay=0.06, lag=(0.002, 0.002), gain=(1.0, 1.0)))
    assert abs(ident.delay - 0.06) < 0.005, idn.summary(ident)
    assert not [w for w in ident.warnings if 'not first order' in w], idn.summary(ident)
