"""Lost, late, reordered, doubled and reset odometry: the link, the loop, the zoo, DDS."""

import math

from btsmc_ros import zoo
from btsmc_ros.core import factory
from btsmc_ros.core.factory import make_tracking_loop
from btsmc_ros.core.health import ERROR, WARN
from btsmc_ros.core.observer import LearningObserver, to_world
from btsmc_ros.core.params import load_preset
from btsmc_ros.core.pose_jump import Anchor, compose, inverse, REFINE
from btsmc_ros.core.tracking import LATE
from dds import read_bag, ROOT, VENV, write_params_file
import numpy as np
import pytest

MS = 1_000_000


def _link(**over):
    p = load_preset('recommended', over)
    return factory.make_odometry_link(p, np.random.default_rng(0))


def _through(link, n=500, period=20 * MS):
    got = []
    for k in range(n):
        link.send(k * period, np.array([0.01 * k, 0.0, 0.0]))
        got += link.deliver(k * period)
    return [t for t, _ in got]


def test_the_link_drops_delays_doubles_and_blacks_out():
    assert not _link().active and _through(_link()) == [k * 20 * MS for k in range(500)]
    lost = _through(_link(**{'faults.drop': 0.2}))
    assert 0.15 < 1.0 - len(lost) / 500 < 0.25
    late = _through(_link(**{'faults.jitter': 0.05}))
    assert sorted(late) != late  # overtaken: reordered
    assert len(_through(_link(**{'faults.duplicate': 1.0, 'faults.duplicate_window':
                                 [2.0, 4.0]}))) == 600
    dark = _through(_link(**{'faults.blackout_at': 4.0, 'faults.blackout_for': 0.5}))
    assert len(dark) == 475 and all(not 4.0 <= t * 1e-9 < 4.5 for t in dark)


def test_the_link_restarts_the_published_pose_at_zero():
    link = _link(**{'faults.reset_at': 1.0})
    link.send(980 * MS, np.array([1.0, 2.0, 0.5]))
    link.send(1000 * MS, np.array([1.1, 2.0, 0.5]))
    link.send(1020 * MS, np.array([1.1, 2.1, 0.6]))
    (_, a), (_, b), (_, c) = link.deliver(1020 * MS)
    assert a == pytest.approx([1.0, 2.0, 0.5]) and b == pytest.approx([0.0, 0.0, 0.0])
    assert c == pytest.approx(compose(inverse([1.1, 2.0, 0.5]), [1.1, 2.1, 0.6]))


def test_a_gap_restarts_the_observer_keeping_what_it_learned():
    obs = LearningObserver(2.0, 0.1, 0.05, 1.0, frame='body')
    q = np.zeros(3)
    for k in range(2000):  # 20 % of the speed lost along the heading
        obs.update(q, (0.5, 0.0), 0.02)
        q = q + 0.02 * np.array([0.4, 0.0, 0.0])
    learned = obs.f_hat.copy()
    assert learned[0] == pytest.approx(-0.1, abs=5e-3)
    obs.restart()
    assert obs.update(q + [1.0, 0.0, 0.0], (0.5, 0.0), 0.5) == pytest.approx(learned)


def test_a_restart_goes_on_from_the_drift_it_is_given():
    obs = LearningObserver(2.0, 0.1, 0.05, 1.0, frame='body')
    q = np.zeros(3)
    for _ in range(100):
        obs.update(q, (0.0, 0.0), 0.02)
    obs.restart([0.0, 0.04, 0.0], 0.5)  # world frame, at the heading 0.5 rad
    assert obs.update([0.0, 0.0, 0.5], (0.0, 0.0), 0.3) == pytest.approx([0.0, 0.04, 0.0])
    assert obs.f_body == pytest.approx([0.04 * math.sin(0.5), 0.04 * math.cos(0.5), 0.0])


def test_after_a_coasted_gap_the_observer_goes_on_from_the_drift_carried():
    """A slide fixed in the world turns in the robot's frame while the robot turns."""
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    drift = np.array([0.0, 0.04, 0.0])  # world frame, across the circle

    def move(q, v, w, h):
        return q + h * (np.array([v * math.cos(q[2]), v * math.sin(q[2]), w]) + drift)
    q = np.zeros(3)
    for k in range(750):  # 15 s round the preset's circle: the heading turns 3 rad
        st = loop.step(k * 0.02, q.copy())
        q = move(q, st.v, st.omega, 0.02)
    last, cmd = 749 * 20 * MS, (st.v, st.omega)
    for now in range(last + 10 * MS, last + 460 * MS, 10 * MS):  # 0.44 s without odometry
        q = move(q, *cmd, 0.01)
        got = loop.tick(now)
        if got is not None:
            cmd = (got[1].v, got[1].omega)
    assert loop.counts['coasted_steps'] > 15
    _, f_hat, steady, drift_at = loop.coast_from
    assert callable(drift_at)  # fitted by heading
    kept = to_world(loop.obs.f_body, q[2])  # what a restart keeping f_hat goes on from
    loop.step((last + 460 * MS) * 1e-9, q.copy())
    assert loop.counts['observer_restarts'] == 1
    carried = loop.obs.f_hat
    assert carried == pytest.approx(f_hat + drift_at(q[2]) - steady)
    # Off the slide by f_hat's own lag only, not also by the turn over the gap.
    off = np.linalg.norm(carried[:2] - drift[:2])
    assert off < 0.6 * np.linalg.norm(kept[:2] - drift[:2]) and off < 0.005


def _unicycle_run(loop, seconds, reset_at=None, dt=0.02, shift=None):
    """
    Close the loop on an ideal unicycle; the odometry restarts at zero at reset_at.

    With ``shift`` (3,) it restarts at the pose it had plus shift instead.
    """
    q, origin, errors, steps = np.zeros(3), None, [], []
    for k in range(int(seconds / dt)):
        t = k * dt
        if reset_at is not None and t >= reset_at and origin is None:
            origin = q.copy()
            start = np.zeros(3) if shift is None else q + shift
        meas = q if origin is None else compose(start, compose(inverse(origin), q))
        st = loop.step(t, meas)
        steps.append(st)
        r = loop.ref.sample(t - loop.origin)
        errors.append(math.hypot(q[0] - r.pos[0], q[1] - r.pos[1]))
        q = q + dt * np.array([st.v * math.cos(q[2]), st.v * math.sin(q[2]), st.omega])
    return np.array(errors), steps


def test_an_odometry_reset_keeps_the_robot_on_the_same_physical_path():
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    err, _ = _unicycle_run(loop, 30.0, reset_at=15.0)
    assert loop.counts['pose_jumps'] == 1 and loop.anchor.jumps == 1
    assert loop.events[-1][0] == WARN and 're-anchored' in loop.events[-1][1]
    before, after = err[500:750].max(), err[750:].max()
    assert after < 2.0 * before + 2e-3, (before, after)


def test_a_reset_that_turns_the_heading_alone_is_a_jump():
    """An odometry restart near its origin: the position hardly moves, the heading does."""
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    err, _ = _unicycle_run(loop, 30.0, reset_at=15.0, shift=np.array([0.02, -0.01, 1.2]))
    assert loop.counts['pose_jumps'] == 1 and 're-anchored' in loop.events[-1][1]
    assert 'rad' in loop.events[-1][1] and '1.2' in loop.events[-1][1]
    before, after = err[500:750].max(), err[750:].max()
    assert after < 2.0 * before + 2e-3, (before, after)


def test_an_unlimited_robot_quicker_than_the_model_makes_no_jump():
    """The paper's curve from 2 m off, no limits: the first commands move metres a second."""
    run = {'effect': 'ideal', 'rate_hz': 50.0, 'reference': 'paper', 'disturbance': 'none',
           'controller': 'real_robot', 'seed': 0}
    rec = zoo.run_one(run)
    assert rec['max_error_m'] < 0.01  # a false jump at the start re-anchored 0.1 m off: 2 m


def test_a_reset_anchor_averages_the_samples_after_the_jump():
    # A robot driving straight at 0.2 m/s, its odometry (2 mm, 2 mrad of noise) restarted
    # at zero; the jump anchored on its true pose. Each sample after the jump carries its
    # own noise into the transform, so their mean is about 5x closer than the first alone.
    rng = np.random.default_rng(3)
    worst_first, worst_mean = 0.0, 0.0
    for _ in range(20):
        true = [np.array([1.0 + 0.004 * k * math.cos(0.3), 0.5 + 0.004 * k * math.sin(0.3),
                          0.3]) for k in range(REFINE)]
        noisy = [q + rng.normal(0.0, 0.002, 3) for q in true]
        origin = noisy[0]
        odom = [compose(inverse(origin), q) for q in noisy]
        a = Anchor(0.1, 0.2)
        a.take_up(odom[0], true[0])
        first = np.abs(compose(inverse(origin), a.T)).max()
        for q in odom[1:]:
            a.refine(q, (0.2, 0.0), 0.02)
        assert not a.refining
        worst_first = max(worst_first, first)
        worst_mean = max(worst_mean, np.abs(compose(inverse(origin), a.T)).max())
    assert worst_mean < 0.4 * worst_first and worst_mean < 2e-3, (worst_first, worst_mean)


def test_an_odometry_reset_can_stop_the_robot_until_reset():
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0,
                                                               'odom_jump.action': 'stop'}))
    _, steps = _unicycle_run(loop, 20.0, reset_at=15.0)
    stopped = list(steps[750:])
    assert all(s.v == 0.0 and s.omega == 0.0 for s in stopped)
    assert 'stopped until ~/reset' in stopped[-1].status and loop.status()[0] == ERROR
    loop.reset()
    assert loop.step(20.0, np.zeros(3)).ok


def test_a_reset_with_an_external_reference_stops():
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    ref = loop.ref
    for k in range(100):
        st = loop.step(0.02 * k, [0.0, 0.0, 0.0], ref=ref.sample(0.02 * k))
    st = loop.step(2.0, [1.5, -0.5, 2.0], ref=ref.sample(2.0))
    assert st.v == 0.0 and 'stopped until ~/reset' in st.status
    assert 'reference from a topic' in loop.events[-1][1]


def test_a_command_acting_a_sample_late_is_no_pose_jump():
    """
    Drive the paper preset on a robot whose command acts one sample late: not a reset.

    No limits and metres-per-second start-up commands, as a realtime robot on its own
    clock sees them (a DDS test once stopped on such a false jump).
    """
    from btsmc_ros.core.model import wrap
    from btsmc_ros.core.factory import make_tracking_loop
    p = load_preset('recommended')
    loop = make_tracking_loop(p)
    q = np.array(p['sim.initial_pose'], dtype=float)
    u_late, tau, biggest = (0.0, 0.0), 0.01, 0.0
    for k in range(300):
        st = loop.step(k * tau, q)
        assert 'jumped' not in st.status, (k, st.status)
        biggest = max(biggest, abs(st.v))
        v, w = u_late
        q = q + tau * np.array([v * np.cos(q[2]), v * np.sin(q[2]), w])
        q[2] = wrap(q[2])
        u_late = (st.v, st.omega)
    assert loop.counts['pose_jumps'] == 0 and biggest > 10.0  # metres per second: the case


def test_reordered_samples_never_send_zero():
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    link = factory.make_odometry_link(load_preset('recommended', {'faults.jitter': 0.05}),
                                      np.random.default_rng(1))
    zeros = late = 0
    for k in range(500):
        link.send(k * 20 * MS, np.array([0.0, 0.0, 0.0]))
        for t_ns, q in link.deliver(k * 20 * MS):
            st = loop.step(t_ns * 1e-9, q)
            late += st.status == LATE
            zeros += k > 10 and st.v == 0.0 and st.omega == 0.0
    assert late > 50 and zeros == 0


def _driven(loop, n, period=20 * MS, t0=0):
    """Step a loop on a perfect unicycle for n samples; return (q, the last clock ns)."""
    q = np.zeros(3)  # on the preset's circle (radius 1 m at 0.2 m/s), facing along it
    for k in range(n):
        st = loop.step((t0 + k * period) * 1e-9, q.copy())  # arriving at its stamp
        q = q + 0.02 * np.array([st.v * math.cos(q[2]), st.v * math.sin(q[2]), st.omega])
    return q, t0 + (n - 1) * period


def test_a_gap_shorter_than_the_time_out_is_coasted_on_the_prediction():
    p = load_preset('diff_drive_robot', {'expected_rate': 50.0})
    loop = make_tracking_loop(p)
    q, last = _driven(loop, 250)
    sent = []
    for now in range(last + 10 * MS, last + 400 * MS, 10 * MS):  # a node's timer
        got = loop.tick(now)
        assert loop.overdue(now) is None
        if got is not None:
            sent.append((now, *got))
    # The first 1.5 periods wait for the sample; then one command a period, each
    # stamped as a sample arriving then would be, the law's own and within the limits.
    assert sent[0][0] == last + 30 * MS and len(sent) == 19
    assert all(b[0] - a[0] == 20 * MS for a, b in zip(sent, sent[1:]))
    assert [t for _, t, _ in sent] == [now for now, _, _ in sent]
    lim = loop.ctl.limits
    assert all(st.status == 'ok' and abs(st.v) <= lim.v_max and abs(st.omega) <= lim.omega_max
               for _, _, st in sent)
    assert loop.counts['coasted_steps'] == 19
    level, message = loop.status()
    assert level == WARN and 'no odometry for 0.3' in message and 'predicted' in message
    # The commands follow the reference: the circle's speed and turn, not the last held.
    assert [st.v for _, _, st in sent] == pytest.approx([0.2] * 19, abs=0.01)
    assert [st.omega for _, _, st in sent] == pytest.approx([0.2] * 19, abs=0.01)
    # Past odom_timeout the robot is stopped, and nothing is coasted any more.
    assert loop.overdue(last + 520 * MS) is not None and loop.tick(last + 530 * MS) is None
    off = make_tracking_loop({**p, 'odom_gap.coast': False})
    _, last = _driven(off, 250)
    assert all(off.tick(now) is None for now in range(last, last + 400 * MS, 10 * MS))


def test_a_sample_taken_before_its_clock_message_is_not_coasted_over():
    """On /clock a sample may be taken while the node clock still reads the period before."""
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    q = np.zeros(3)
    for k in range(50):  # each taken 20 ms early on the node clock, as lockstep can
        stamp = k * 20 * MS
        assert loop.arrive(stamp, q, now_ns=stamp - 20 * MS).action == 'step'
        loop.step_ns(stamp, q)
        # The next /clock tick: 40 ms after arrival, 20 ms after the stamp; no coast.
        assert loop.tick(stamp + 20 * MS) is None
    assert loop.counts['coasted_steps'] == 0
    assert loop.tick(49 * 20 * MS + 30 * MS) is not None  # 1.5 periods by the stamp


def test_a_late_sample_after_a_coasted_step_is_taken_and_time_does_not_go_back():
    loop = make_tracking_loop(load_preset('diff_drive_robot', {'expected_rate': 50.0}))
    assert loop.progress is not None  # the preset's progress control: its time is checked
    q, last = _driven(loop, 100)
    t_coast, _ = loop.tick(last + 30 * MS)  # the next sample is 10 ms late
    assert t_coast == last + 30 * MS
    late = last + 20 * MS  # arrives at +40 ms, stamped before the coasted step
    a = loop.arrive(late, q, now_ns=last + 40 * MS)
    assert a.action == 'step'
    st = loop.step_ns(late, q)
    assert st.status == 'ok' and math.isfinite(st.v)
    loop.arrive(last + 40 * MS, q, now_ns=last + 40 * MS)
    st = loop.step_ns(last + 40 * MS, q)
    # On schedule: a reference time that went back at the late sample would have come
    # forward twice (20 ms, 10 mm at this speed, ahead of the clock).
    assert abs(loop.progress.lag) < 1e-3


def test_a_send_after_a_coasted_one_keeps_the_commands_in_order():
    from btsmc_ros.core.actuation import CommandModel
    m = CommandModel(delay=0.02)
    m.advance(20 * MS)
    m.send_at((0.3, 0.0), 50 * MS)  # coasted at 50 ms
    m.advance(40 * MS)              # then a late sample stamped 40 ms
    m.send((0.4, 0.1))              # sent after the coasted one: acts after it
    assert [t for t, _ in m.in_flight] == [70 * MS, 70 * MS]
    m.advance(100 * MS)
    assert list(m.acting) == [0.4, 0.1]


def test_a_blackout_is_coasted_closer_than_the_last_command_holds():
    run = {'rate_hz': 50.0, 'reference': 'lemniscate', 'disturbance': 'none',
           'controller': 'real_robot', 'seed': 0, 'effect': 'all_blackout'}
    free = zoo.run_one(dict(run, effect='all'))['max_error_m']
    coasted = zoo.run_one(run)['max_error_m']
    held = zoo.run_one(run, overrides={'odom_gap.coast': False})['max_error_m']
    print(f'0.5 s blackout: {1e3 * coasted:.1f} mm coasted, {1e3 * held:.1f} held, '
          f'{1e3 * free:.1f} without it')
    # 2.1 against 3.5 mm held: 0.61x (0.58x before the learning share was held after a
    # load, observer.load_hold, which moves the yaw channel's learning here).
    assert coasted <= 2.0 * free and coasted < 0.65 * held


def _blackout_and_free(reference):
    """Return {effect: worst of 3 seeds' max error (m)} for 'all' and 'all_blackout', calm."""
    return {effect: max(zoo.run_one({
        'rate_hz': 50.0, 'reference': reference, 'disturbance': 'none',
        'controller': 'real_robot', 'seed': seed, 'effect': effect})['max_error_m']
        for seed in range(3)) for effect in ('all', 'all_blackout')}


def test_a_blackout_is_coasted_from_the_position_less_the_last_samples_noise():
    """The zoo's 0.5 s blackout, calm lemniscate, 3 seeds: the coast starts off the noise."""
    worst = _blackout_and_free('lemniscate')
    # Measured 1.70 against 1.47 mm (1.16x); 2.23 (1.52x) when the coast started from the
    # last raw sample (its 2 mm of noise carried, and steered to, over the whole gap).
    assert worst['all_blackout'] <= 1.3 * worst['all'], worst
    p = zoo.run_params({'rate_hz': 50.0, 'reference': 'circle', 'disturbance': 'none',
                        'controller': 'real_robot', 'seed': 0, 'effect': 'noise'})
    loop = make_tracking_loop(p)
    rng = np.random.default_rng(4)
    q = np.array(p['sim.initial_pose'], dtype=float)
    off, noise = [], []
    for k in range(500):
        truth, noisy = q.copy(), q + rng.normal(0.0, 0.002, 3)
        st = loop.step(k * 0.02, noisy)
        q = q + 0.02 * np.array([st.v * math.cos(q[2]), st.v * math.sin(q[2]), st.omega])
        if k >= 100:
            off.append(np.hypot(*(loop.coast_from[0][:2] - truth[:2])))
            noise.append(np.hypot(*(noisy[:2] - truth[:2])))
    q_from = loop.coast_from[0]
    # The observer's position less the noise, the law's heading (the sample's: state measured).
    assert q_from[:2] == pytest.approx(loop.obs.q_hat[:2] + loop.obs.e_recent[:2])
    assert q_from[2] == noisy[2]
    rms = [math.sqrt(np.mean(np.square(x))) for x in (off, noise)]
    print(f'coast start {1e3 * rms[0]:.2f} mm rms off the truth, a sample {1e3 * rms[1]:.2f}')
    assert rms[0] < 0.6 * rms[1], rms


def test_a_gap_at_a_held_goal_sends_only_the_learned_load():
    """Over a gap at the goal the command answers the load learned, not the last noise."""
    from btsmc_ros.core.goal import GOAL
    from btsmc_ros.core.observer import to_body
    p = zoo.run_params({'effect': 'ideal', 'rate_hz': 50.0, 'reference': 'path',
                        'disturbance': 'none', 'controller': 'real_robot', 'seed': 0})
    loop = make_tracking_loop(p)
    rng = np.random.default_rng(3)
    q = np.array(p['sim.initial_pose'], dtype=float)
    drift = np.array([0.0, 0.02, 0.05])  # world m/s and rad/s the robot is carried by
    for k in range(1250):  # 25 s: the L's goal at about 14 s, then held
        noisy = q + rng.normal(0.0, [0.002, 0.002, 0.002])
        st = loop.step(k * 0.02, noisy)
        q = q + 0.02 * (np.array([st.v * math.cos(q[2]), st.v * math.sin(q[2]), st.omega])
                        + drift)
    assert st.status == GOAL
    last = k * 20 * MS
    sent = [got for now in range(last + 10 * MS, last + 400 * MS, 10 * MS)
            if (got := loop.tick(now)) is not None]
    assert len(sent) == 19 and all(s.status == GOAL for _, s in sent)
    f_hat = sent[0][1].f_hat
    # Learned: the drift, within the noise; what holds it is sent, the same each period.
    assert f_hat == pytest.approx(drift, abs=0.01)
    v = -to_body(f_hat, loop.q_prev[2])[0]
    w = loop.goal.held_load(float(f_hat[2]))
    assert w == pytest.approx(-drift[2], abs=0.02)
    assert all(s.v == pytest.approx(v) and s.omega == pytest.approx(w) for _, s in sent)
    # The last command answered the last sample's noise as well; it no longer stands.
    assert abs(st.v - v) > 1e-4 or abs(st.omega - w) > 1e-4
    level, message = loop.status()
    assert level == WARN and 'holding the goal on the learned load' in message


def test_a_blackout_at_a_held_goal_keeps_it():
    """The zoo's 0.5 s blackout on the goal: held within 2x the fault-free run, 3 seeds."""
    worst = _blackout_and_free('path')
    # Measured 1.8 against 1.8 mm; 3.1 when the last command stood (seed 2 drove off the
    # goal backwards at the last sample's noise, 7 mm/s for 0.5 s).
    assert worst['all_blackout'] < 2.5e-3 and worst['all_blackout'] <= 2.0 * worst['all'], worst


@pytest.mark.parametrize('effect', ['all_drop20', 'all_jitter', 'all_duplicate', 'all_blackout'])
def test_zoo_faults_stay_within_twice_the_fault_free_run(effect):
    run = {'rate_hz': 50.0, 'reference': 'circle', 'disturbance': 'push',
           'controller': 'real_robot', 'seed': 1}
    free = zoo.run_one(dict(run, effect='all'))['max_error_m']
    faulty = zoo.run_one(dict(run, effect=effect))['max_error_m']
    assert faulty <= 2.0 * free, (effect, faulty, free)


@pytest.mark.dds
def test_sim_robot_faults_over_dds(procs, tmp_path):
    """Lost, reordered, doubled odometry and a reset through sim_robot; tracking holds."""
    run = {'effect': 'all', 'rate_hz': 50.0, 'reference': 'circle', 'disturbance': 'push',
           'controller': 'real_robot', 'seed': 0}
    p = zoo.run_params(run)
    robot = {k: v for k, v in p.items() if k.split('.')[0] in ('robot', 'push', 'sim')}
    robot.update({'sim.duration': 16.0, 'push.start': 2.0, 'sim.exit_at_end': True,
                  'clock.mode': 'scaled', 'clock.rate_factor': 1.0, 'cmd_vel_stamped': True,
                  'faults.drop': 0.2, 'faults.drop_window': [4.0, 7.0],
                  'faults.jitter': 0.04, 'faults.jitter_window': [7.0, 10.0],
                  'faults.duplicate': 1.0, 'faults.duplicate_window': [10.0, 12.0],
                  'faults.reset_at': 13.0, 'faults.blackout_at': 14.5,
                  'faults.blackout_for': 0.35})
    cfg = write_params_file(tmp_path / 'robot.yaml', robot)
    bag = tmp_path / 'bag'
    b = VENV / 'bin'
    rec = procs.start('recorder', b / 'recorder', '--ros-args', '-p', f'bag.path:={bag}',
                      '-p', 'cmd_vel_stamped:=true', '-p', 'use_sim_time:=true', '-p',
                      'bag.topics:=[cmd_vel,ground_truth,controller_state,/diagnostics,'
                      'disturbance_estimate]')
    # An observer node beside it, on the same faulty odometry: the reset is not learned.
    obs = procs.start('observer', b / 'observer', '--ros-args', '--params-file',
                      ROOT / 'config' / 'diff_drive_robot.yaml', '-p', 'use_sim_time:=true')
    ctl = procs.start('controller', b / 'controller', '--ros-args', '--params-file',
                      ROOT / 'config' / 'diff_drive_robot.yaml', '-p', 'use_sim_time:=true',
                      '-p', 'diagnostics_period:=0.5')
    sim = procs.start('sim_robot', b / 'sim_robot', '--ros-args', '--params-file', cfg)
    assert sim.wait(120) == 0, procs.log('sim_robot')[-3000:]
    for x in (ctl, obs, rec):
        procs.stop(x)
    log = procs.log('controller')
    assert 're-anchored' in log, log[-3000:]
    assert 'odometry jumped: observer pose restarted' in procs.log('observer')
    msgs = read_bag(bag)
    diag = [s for _, _, m in msgs['/diagnostics'] for s in m.status if s.name.endswith(
        'barrier SMC')]
    last = {kv.key: kv.value for kv in diag[-1].values}
    assert int(last['late_dropped']) > 10 and int(last['loop_pose_jumps']) == 1
    # The blackout (0.35 s, shorter than odom_timeout) coasted: about 16 steps at 50 Hz.
    assert int(last['loop_coasted_steps']) >= 8, last
    from btsmc_ros.core.controller import STATE_FIELDS
    from btsmc_ros.core.factory import make_reference
    ref = make_reference(p)
    truth = [m for _, _, m in msgs['/ground_truth']]
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in truth])
    order = np.argsort(t)
    q = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in truth])[order]
    t = t[order] - t[order][0]
    # The trajectory's time starts at the first odometry the controller took: read its
    # origin off the first controller_state row (the reference at that sample's stamp).
    row = np.array(msgs['/controller_state'][0][2].data)
    t_row = row[0] - (truth[order[0]].header.stamp.sec
                      + 1e-9 * truth[order[0]].header.stamp.nanosec)
    xd = row[[STATE_FIELDS.index('xd'), STATE_FIELDS.index('yd')]]
    grid = np.arange(0.0, 3.0, 0.001)
    gap = [math.hypot(*(ref.sample(g).pos - xd)) for g in grid]
    origin = t_row - grid[int(np.argmin(gap))]
    d = np.array([ref.sample(tk - origin).pos for tk in t])
    e = np.hypot(q[:, 0] - d[:, 0], q[:, 1] - d[:, 1])
    faulty = e[(t >= 4.0) & (t < 16.0)].max()
    print(f'DDS under faults: max {faulty:.4f} m over [4, 16) s')
    # Same physical circle through all of it (zoo offline: a few mm; the clock is not
    # lockstep here, so a looser bound).
    assert faulty < 0.03
    # No stop on a reordered sample: the commands stay under way through the faults.
    # The controller's last command is the zero it sends as it exits (stamped at the
    # run's end, 16 s), not a stop under way.
    stamped = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.twist.linear.x)
               for _, _, m in msgs['/cmd_vel']]
    under_way = [v for t, v in stamped[100:] if t < 15.9]
    assert len(under_way) > 500 and sum(1 for v in under_way if v == 0.0) == 0
    dark = [t for t, _ in stamped if 14.55 < t < 14.85]
    assert len(dark) >= 8, dark  # commands through the blackout, on the prediction
    # The observer node's estimate through the faults and the reset: a jump of about a
    # metre learned as a disturbance would be metres per second.
    est = msgs['/disturbance_estimate']
    t_est = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, _, m in est])
    f = np.array([[m.twist.linear.x, m.twist.linear.y] for _, _, m in est])
    t_est = t_est - t_est[0]
    mag = np.hypot(*f.T)
    before, after = mag[(t_est > 8.0) & (t_est < 12.5)], mag[t_est > 12.5]
    print(f'observer node |f_hat|: max {before.max():.4f} m/s before the reset, '
          f'{after.max():.4f} after')
    assert after.max() < 2.0 * before.max() + 0.02
