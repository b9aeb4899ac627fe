"""Bad input and faults: never a bad command, a clear message, a clean restart."""

import math
import subprocess

from btsmc_ros.core import factory
from btsmc_ros.core.params import load_preset
from btsmc_ros.core.references import ReferenceSample
from dds import Procs, ROOT, ros_env, RosClient, VENV, wait_for
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

B = VENV / 'bin'
CFG = ROOT / 'config' / 'recommended.yaml'
finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)


# -- the core, property-based ------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(q=st.tuples(finite, finite, finite), pos=st.tuples(finite, finite),
       vel=st.tuples(finite, finite), f=st.tuples(finite, finite, finite),
       tau=st.floats(1e-4, 1.0), mode=st.sampled_from(['implicit', 'sign', 'sat']))
def test_controller_output_is_finite_and_limited_for_any_finite_input(q, pos, vel, f, tau,
                                                                      mode):
    p = load_preset('recommended', {'switching.mode': mode, 'limits.v_max': 1.0,
                                    'limits.omega_max': 2.0, 'limits.a_max': 3.0})
    ctl = factory.make_controller(p)
    ref = ReferenceSample(0.0, np.array(pos), np.array(vel), np.zeros(2))
    for _ in range(3):
        out = ctl.compute(np.array(q), ref, np.array(f), tau)
        assert math.isfinite(out.v) and math.isfinite(out.omega)
        assert abs(out.v) <= 1.0 and abs(out.omega) <= 2.0


@settings(max_examples=100, deadline=None)
@given(qs=st.lists(st.tuples(finite, finite, finite), min_size=2, max_size=20),
       u=st.tuples(finite, finite), tau=st.floats(1e-4, 1.0))
def test_observer_stays_finite_for_any_finite_input(qs, u, tau):
    obs = factory.make_observer(load_preset('recommended'))
    for q in qs:
        assert np.all(np.isfinite(obs.update(q, u, tau)))


# -- parameters refused at start-up, every node -------------------------------------------
@pytest.mark.parametrize('node, param, value, fragment', [
    ('sim_robot', 'sim.rate', '0.0', 'sim.rate'),
    ('reference', 'reference.type', 'spiral', "one of ('paper', 'line'"),
    ('observer', 'observer.k1', '2.0', 'observer.k1'),
    ('controller', 'limits.v_max', '-1.0', 'limits.v_max'),
    ('recorder', 'bag.compression', 'rar', "one of ('zstd', 'lz4', 'none')"),
    ('replay', 'replay.rate', '0.0', 'replay.rate'),
])
@pytest.mark.load_free
def test_every_node_refuses_a_bad_parameter_at_start_up(node, param, value, fragment):
    r = subprocess.run([B / node, '--ros-args', '-p', f'{param}:={value}'], env=ros_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and 'invalid parameter' in r.stderr


# -- the controller process under attack ----------------------------------------------------
def _odom(t_ns, x, y, yaw, frame='odom', raw_quaternion=False):
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    m = Odometry()
    m.header.stamp = Time(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))
    m.header.frame_id = frame
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    if raw_quaternion:  # whatever a broken driver may send, NaN and inf included
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = yaw, 1.0
    else:
        m.pose.pose.orientation.z = math.sin(yaw / 2)
        m.pose.pose.orientation.w = math.cos(yaw / 2)
    return m


@pytest.fixture
def live_controller(tmp_path):
    procs = Procs(ros_env(), tmp_path / 'logs')
    ctl = procs.start('controller', B / 'controller', '--ros-args', '--params-file', CFG,
                      '-p', 'limits.v_max:=1.0', '-p', 'limits.omega_max:=2.0',
                      '-p', 'use_sim_time:=true', '-p', 'odom_timeout:=0.5')
    client = RosClient(procs.env)
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    got = {'cmd': [], 'state': []}
    client.node.create_subscription(Twist, 'cmd_vel', got['cmd'].append, 100)
    client.node.create_subscription(Float64MultiArray, 'controller_state', got['state'].append,
                                    100)
    pub = client.node.create_publisher(Odometry, 'odom', 100)
    clock = client.node.create_publisher(Clock, '/clock', 10)
    assert wait_for(lambda: (client.spin(0.05), pub.get_subscription_count() > 0)[1], 30.0)
    client.spin(0.5)

    def send(t_ns, msg):
        from builtin_interfaces.msg import Time
        clock.publish(Clock(clock=Time(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9))))
        pub.publish(msg)
        client.spin(0.004)

    yield procs, ctl, client, send, got
    client.close()
    procs.stop_all()


@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(samples=st.lists(st.tuples(st.integers(-2, 20), anything, anything, anything,
                                  st.sampled_from(['odom', 'odom', 'map'])),
                        min_size=5, max_size=40))
def test_fuzzed_odometry_never_gives_a_bad_command(live_controller, samples):
    procs, ctl, client, send, got = live_controller
    t = 10**9 * (1 + len(got['state']) + len(got['cmd']))  # time moves on between examples
    newest = t
    for dt, x, y, yaw, frame in samples:
        t += dt * 10_000_000  # steps of -20 ms .. 200 ms: repeats, reversals, gaps
        newest = max(newest, t)
        send(t, _odom(t, x, y, yaw, frame, raw_quaternion=True))
    client.spin(0.3)
    assert ctl.poll() is None, procs.log('controller')
    # ... and it still answers: a good sample after the fuzz gets a command.
    n = len(got['cmd'])
    for k in range(1, 4):
        send(newest + k * 20_000_000, _odom(newest + k * 20_000_000, 0.0, 0.0, 0.0))
    assert wait_for(lambda: (client.spin(0.05), len(got['cmd']) > n)[1], 5.0), \
        procs.log('controller')[-2000:]
    for m in got['cmd']:
        assert math.isfinite(m.linear.x) and math.isfinite(m.angular.z)
        assert abs(m.linear.x) <= 1.0 and abs(m.angular.z) <= 2.0


def test_time_jump_back_and_odometry_return_restart_cleanly(live_controller):
    procs, ctl, client, send, got = live_controller
    step = 10_000_000
    for k in range(1, 101):  # 1 s on a straight approach to the paper's trajectory
        send(k * step, _odom(k * step, -1.0 + 0.01 * k, 1.0, 0.0))
    client.spin(0.3)
    n_before = len(got['state'])
    assert n_before >= 95
    for k in range(1, 51):  # time starts again from zero (a replay that loops)
        send(k * step, _odom(k * step, -1.0, 1.0, 0.0))
    client.spin(0.3)
    log = procs.log('controller')
    assert 'jumped back' in log and 'clean state' in log
    after = got['state'][n_before:]
    assert len(after) >= 45, 'the controller stopped answering after the jump'
    assert after[0].data[6] == 10.0  # K_a(0): the gains restarted
    # A 1 s gap whose odometry arrives before the clock moves on (no time-out can fire):
    # stepped as it is, and said.
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    clock = client.node.create_publisher(Clock, '/clock', 10)
    t = 50 * step + 10**9
    odom_pub = client.node.create_publisher(type(_odom(t, 0.0, 0.0, 0.0)), 'odom', 100)
    assert wait_for(lambda: (client.spin(0.05), odom_pub.get_subscription_count() > 0)[1], 10)
    odom_pub.publish(_odom(t, -1.0, 1.0, 0.0))
    client.spin(0.3)
    clock.publish(Clock(clock=Time(sec=int(t // 10**9), nanosec=int(t % 10**9))))
    client.spin(0.1)
    assert 'before the time-out fired' in procs.log('controller')
    # Silence on a running clock: the time-out stops the robot; odometry coming back
    # resumes from rest.
    for k in range(1, 21):
        tk = t + k * 50_000_000
        clock.publish(Clock(clock=Time(sec=int(tk // 10**9), nanosec=int(tk % 10**9))))
        client.spin(0.02)
    n_cmd = len(got['cmd'])
    client.spin(0.3)
    log = procs.log('controller')
    assert 'no odometry for' in log and got['cmd'][-1].linear.x == 0.0
    t += 2 * 10**9
    send(t, _odom(t, -1.0, 1.0, 0.0))
    client.spin(0.3)
    assert 'resuming from rest (learned disturbance kept)' in procs.log('controller')
    assert len(got['cmd']) > n_cmd
    assert all(math.isfinite(m.linear.x) for m in got['cmd'])
