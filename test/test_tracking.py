"""The tracking loop, command model and health monitor, without DDS."""

import math
from pathlib import Path

from btsmc_ros.core.actuation import CommandModel
from btsmc_ros.core.factory import make_tracking_loop
from btsmc_ros.core.health import ERROR, Health, OK, WARN
from btsmc_ros.core.horizon_share import HorizonShare
from btsmc_ros.core.params import load_preset
from btsmc_ros.core.tracking import prediction_share
import numpy as np
import pytest


def _loop(**over):
    p = load_preset('diff_drive_robot', over)
    p['expected_rate'] = 50.0
    return make_tracking_loop(p)


MS = 1_000_000  # ns


def test_command_model_delays_and_lags_by_hand():
    m = CommandModel(delay=0.02, lag=0.05)
    assert m.advance(0) == pytest.approx([0.0, 0.0])
    m.send((1.0, 0.5))          # acts from 20 ms on
    assert m.advance(20 * MS) == pytest.approx([0.0, 0.0])  # rest until then
    m.send((1.0, 0.5))
    a = math.exp(-0.02 / 0.05)
    mean = 1.0 - (0.05 / 0.02) * (1.0 - a)   # first-order lag from rest, averaged
    assert m.advance(40 * MS) == pytest.approx([mean, 0.5 * mean])
    assert m.velocity == pytest.approx([1.0 - a, 0.5 * (1.0 - a)])


def test_command_model_keeps_time_over_a_lost_sample():
    # 1 m/s sent at 0 and 2 m/s at 20 ms, both 30 ms late; the sample at 40 ms is lost.
    m = CommandModel(delay=0.03, lag=0.0)
    m.advance(0)
    m.send((1.0, 0.0))
    m.advance(20 * MS)
    m.send((2.0, 0.0))
    # Over [20, 60] ms: 10 ms at rest, 20 ms at 1 m/s, 10 ms at 2 m/s.
    assert m.advance(60 * MS) == pytest.approx([(0.0 + 0.02 + 0.02) / 0.04, 0.0])
    assert m.acting == pytest.approx([2.0, 0.0])


def test_prediction_drives_the_commands_in_flight():
    m = CommandModel(delay=0.2, lag=0.0)
    m.advance(0)
    m.send((1.0, 0.0))
    m.advance(100 * MS)
    q = m.predict([0.0, 0.0, 0.0], np.zeros(3))
    assert q == pytest.approx([0.1, 0.0, 0.0])  # rest to 200 ms, then 1 m/s to 300 ms
    assert m.predict([0.0, 0.0, 0.0], np.array([0.5, 0.0, 0.0])) == pytest.approx(
        [0.2, 0.0, 0.0])  # f_hat over the 200 ms ahead
    # Over a coasted gap alone (not the delay ahead): rest to 200 ms, 1 m/s to 250 ms.
    assert m.predict([0.0, 0.0, 0.0], np.zeros(3), 150 * MS, ahead=False) == pytest.approx(
        [0.05, 0.0, 0.0])
    assert m.predict([0.0, 0.0, 0.0], np.zeros(3), 0, ahead=False) == pytest.approx(
        [0.0, 0.0, 0.0])


def test_auto_predicts_the_pose_over_one_sample_then_learns_its_share():
    learned = HorizonShare()
    assert prediction_share('auto', 0.02, learned) == 1.0
    assert prediction_share('auto', 0.06, learned) == 0.0  # nothing checked yet
    assert prediction_share('pose', 0.06, learned) == 1.0
    assert prediction_share('feedforward', 0.02, learned) == 0.0
    # Two seconds in which the pose's prediction was right and the feedforward's 5 mm off.
    for k in range(100):
        t = 0.02 * k
        learned.check(t, [0.5 * t, 0.0])
        learned.add(t, 0.06, [0.5 * (t + 0.06), 0.0], [0.5 * (t + 0.06) + 0.005, 0.0])
    assert prediction_share('auto', 0.06, learned) == pytest.approx(1.0)
    assert prediction_share('feedforward', 0.06, learned) == 0.0
    loop = _loop(**{'compensation.delay': 0.1})  # the preset's auto
    assert loop.predict_form == 'feedforward'
    from btsmc_ros.nodes.loop_report import diagnostic_values
    vals = diagnostic_values(loop)
    assert vals['predicted'] == 'feedforward' and vals['delay_s'] == '0.100'
    assert vals['pose_share'] == '0.00'


@pytest.mark.parametrize('predict', ['pose', 'feedforward', 'auto'])
def test_what_the_law_takes_the_delay_ahead(predict):
    # 100 ms of delay, no lag, no integral: the law's position error is the predicted one
    # against the reference 100 ms ahead (pose), or the one measured now (feedforward),
    # or (auto, its share held at 0.3 here) 0.3 of the way from the second to the first;
    # the reference the law follows (its velocity) is 100 ms ahead in all.
    loop = _loop(**{'compensation.delay': 0.1, 'compensation.lag': 0.0,
                    'compensation.lag_omega': 0.0, 'compensation.fit_lag': False,
                    'control.k_i': 0.0, 'compensation.predict': predict,
                    'progress.enable': False})
    w = {'pose': 1.0, 'feedforward': 0.0, 'auto': 0.3}[predict]
    loop.horizon_share.share = lambda default: w
    q = np.zeros(3)
    for k in range(25):
        t = k * 0.02
        st = loop.step(t, q)
        assert st.ok
        assert st.ref.t == pytest.approx(st.now.t + 0.1)
        here = q[:2] - st.now.pos
        # The law predicted before this step's command went into the model: without it.
        sent = loop.model.in_flight.pop()
        ahead = loop.model.predict(q, st.f_hat)[:2] - st.ref.pos
        # The reference moves 20 mm in 100 ms, the prediction almost as far on the
        # commands in flight: the two errors differ, by 1 mm or more.
        assert np.hypot(*(here - ahead)) > 5e-4
        assert st.out.s[:2] == pytest.approx((1.0 - w) * here + w * ahead, abs=1e-12)
        loop.model.in_flight.append(sent)


def test_disabled_loop_learns_nothing_and_restarts_from_rest():
    loop = _loop()
    q = np.zeros(3)
    for k in range(50):
        loop.step(0.02 * k, q)
    loop.set_enabled(False)
    seen = []
    for k in range(50, 200):       # 3 s disabled, the robot standing still
        st = loop.step(0.02 * k, q)
        assert (st.v, st.omega) == (0.0, 0.0) and st.status == 'disabled'
        seen.append(st.f_hat)
    # The observer is told that zeros went out, and the robot stands: what it learned while
    # the commands did not move the robot decays (fed the stale last command instead, it
    # would converge to f_hat = -S(q) u_prev and feed that forward on re-enable).
    assert np.linalg.norm(seen[-1]) < 0.2 * np.linalg.norm(seen[0])
    loop.set_enabled(True)
    st = loop.step(0.02 * 200, q)
    assert st.ok and np.all(st.f_hat == 0.0)  # re-enabled from a clean observer
    assert abs(st.v) <= 1.0 * 0.02 + 1e-12   # a_max from rest, not from a stale command


def test_refused_samples_send_zero_and_gaps_restart():
    loop = _loop()
    first = loop.step(0.0, [0.0, 0.0, 0.0])
    assert loop.step(0.02, [math.nan, 0.0, 0.0]).status == 'non-finite odometry'
    assert loop.step(0.0, [0.0, 0.0, 0.0]) is first  # a resend: the same answer
    a = loop.arrive(0, [0.0, 0.0, 0.0], answered=False)  # nothing went out for it
    assert a.action == 'refuse' and 'did not advance' in a.why
    assert loop.overdue(int(0.6e9)) is not None  # silence past odom_timeout: zero went out
    st = loop.step(5.0, [0.0, 0.0, 0.0])
    assert st.ok and loop.watch.counts['gaps'] == 1 and loop.events[-1][1].startswith(
        'odometry gap of 5.000 s: resuming from rest')
    assert loop.watch.counts['nonfinite_odom'] == 1
    assert loop.watch.counts['stamp_not_advancing'] == 1


def test_a_late_sample_is_dropped_and_the_last_command_stands():
    loop = _loop()
    for k in range(20):
        st = loop.step(0.02 * k, [0.0, 0.0, 0.0])
    assert st.ok and st.v != 0.0
    late = loop.step(0.02 * 18.5, [0.0, 0.0, 0.0])  # reordered: older than the newest
    assert late.status == 'late sample dropped' and not late.ok
    assert (late.v, late.omega) == (st.v, st.omega)  # not a stop
    assert loop.watch.counts['late_dropped'] == 1 and loop.last_t == 0.02 * 19
    assert loop.step(0.02 * 20, [0.0, 0.0, 0.0]).ok


def test_health_levels_and_reasons():
    h = Health(eps=0.05, band_time=1.0, limited_share=0.5, error_limit=0.5)
    for k in range(60):
        h.update(0.02 * k, [0.01, 0.0, 0.0], False, [1.0, 1.0, 1.0], 2.0)
    assert h.level == OK and h.message == 'tracking'
    for k in range(60, 200):
        h.update(0.02 * k, [0.1, 0.0, 0.0], k % 4 != 0, [1.0, 1.0, 1.0], 2.0)
    assert h.level == WARN and '|s| above eps' in h.message and 'limited' in h.message
    h.update(4.0, [0.06, 0.0, 0.0], False, [2.0, 1.0, 1.0], 2.0)
    assert 'K_max' not in h.message  # the gain touching its cap: the adaptation at work
    for k in range(201, 260):  # ... held there for over band_time: reported
        h.update(0.02 * k, [0.06, 0.0, 0.0], False, [2.0, 1.0, 1.0], 2.0)
    h.update(5.2, [0.6, 0.0, 0.0], False, [2.0, 1.0, 1.0], 2.0)
    assert h.level == ERROR and 'position error 0.600 m' in h.message
    assert 'gain at K_max on x' in h.message


def test_health_converging_start_and_held_changes():
    h = Health(eps=0.05, band_time=1.0, limited_share=0.5, error_limit=0.5)
    h.update(0.0, [2.0, 1.0, 0.0], False, [1.0] * 3, 2.0)
    # The first sample of a start away from the trajectory: not yet judged.
    assert h.level == WARN and 'converging' in h.message and not h.changed
    for k in range(1, 100):  # a start 2.2 m away, closing at 0.5 m/s
        h.update(0.02 * k, [2.0 - 0.01 * k, 1.0, 0.0], False, [1.0] * 3, 2.0)
    assert h.level == WARN and 'converging: position error' in h.message
    h.update(2.0, [2.0, 1.0, 0.0], False, [1.0] * 3, 2.0)  # growing again: ERROR
    assert h.level == ERROR and h.changed
    # From rest a robot answers late (delay, servo lag, a_max): not judged for a second.
    h = Health(eps=0.05, band_time=1.0, limited_share=0.5, error_limit=0.5)
    levels = []
    for k in range(80):  # 1.1 m away and not closing at all
        h.update(0.02 * k, [1.1, 0.0, 0.0], False, [1.0] * 3, 2.0)
        levels.append(h.level)
    assert set(levels[:50]) == {WARN} and levels[50:] == [ERROR] * 30
    # A reason that comes and goes faster than HOLD is not logged each time.
    h = Health(eps=0.05, band_time=1.0, limited_share=0.5, error_limit=0.5)
    changes = 0
    for k in range(200):
        cap = 2.0 if k % 10 < 5 else 1.0
        h.update(0.02 * k, [0.01, 0.0, 0.0], False, [1.0, 1.0, cap], 2.0)
        changes += h.changed
    assert changes == 0
    for k in range(200, 350):  # at the cap for 3 s: WARN after band_time, logged after HOLD
        h.update(0.02 * k, [0.01, 0.0, 0.0], False, [1.0, 1.0, 2.0], 2.0)
        changes += h.changed
    assert changes == 1 and h.level == WARN


# Each run-time parameter, a new value and where the running loop must show it.
DYNAMIC_CASES = {
    'limits.v_max': (0.3, lambda lp: lp.ctl.limits.v_max),
    'limits.omega_max': (1.0, lambda lp: lp.ctl.limits.omega_max),
    'limits.a_max': (0.5, lambda lp: lp.ctl.limits.a_max),
    'limits.alpha_max': (2.0, lambda lp: lp.ctl.limits.alpha_max),
    'diagnostics.band_time': (2.5, lambda lp: lp.health.band_time),
    'diagnostics.limited_share': (0.7, lambda lp: lp.health.limited_share),
    'diagnostics.error_limit': (0.3, lambda lp: lp.health.error_limit),
    'progress.warn_lag': (4.0, lambda lp: lp.cfg.warn_lag),
    'reference.goal_tolerance': (0.02, lambda lp: lp.goal.cfg.tolerance),
    'reference.goal_heading_tolerance': (0.2, lambda lp: lp.goal.cfg.heading_tolerance),
    'reference.goal_steer': (100.0, lambda lp: lp.goal.cfg.steer),
    'reference.align_angle': (0.9, lambda lp: lp.goal.cfg.align_angle),
    'odom_gap.coast': (False, lambda lp: lp.cfg.coast),
    'odom_jump.action': ('stop', lambda lp: lp.cfg.jump_action),
    'odom_jump.distance': (0.25, lambda lp: lp.anchor.distance),
    'odom_jump.angle': (0.5, lambda lp: lp.anchor.angle),
    'odom_timeout': (0.8, lambda lp: lp.watch.timeout_ns * 1e-9),
    'frame_id': ('map', lambda lp: lp.watch.frame_id),
}


@pytest.mark.parametrize('name', sorted(DYNAMIC_CASES))
def test_a_run_time_parameter_is_applied_in_place_and_keeps_what_was_learned(name):
    from btsmc_ros.core.factory import apply_dynamic, DYNAMIC
    assert set(DYNAMIC) == set(DYNAMIC_CASES)  # a test for every dynamic parameter
    p = load_preset('diff_drive_robot', {'expected_rate': 50.0})
    loop = make_tracking_loop(p)
    for k in range(150):  # a robot 5 cm off the circle's start, pushed sideways
        q = np.array([0.0, -0.05 + 0.001 * k, 0.0])
        loop.step_ns(20 * MS * k, q)
    f_hat, gains = loop.obs.f_hat.copy(), [g.K for g in loop.ctl.gains]
    assert np.abs(f_hat).max() > 1e-3  # something was learned
    value, shown = DYNAMIC_CASES[name]
    assert shown(loop) != pytest.approx(value) if isinstance(value, float) else \
        shown(loop) != value
    apply_dynamic(loop, {**p, name: value})
    assert shown(loop) == (pytest.approx(value) if isinstance(value, float) else value)
    assert np.array_equal(loop.obs.f_hat, f_hat) and [g.K for g in loop.ctl.gains] == gains
    st = loop.step_ns(20 * MS * 150, np.array([0.0, 0.1, 0.0]))
    assert np.all(np.isfinite([st.v, st.omega]))


def test_the_sideways_fade_acts_on_a_path_only():
    # The law's stop_fade is for references that end at rest: the loop turns it on for
    # a path (it has a goal) and leaves it off on a trajectory.
    waypoints = str(Path(__file__).resolve().parents[1] / 'config' / 'waypoints_example.yaml')
    for kind, to_rest in (('path', True), ('circle', False)):
        loop = _loop(**{'reference.type': kind, 'reference.waypoints_file': waypoints})
        loop.step_ns(0, np.zeros(3))
        loop.step_ns(20 * MS, np.zeros(3))
        assert loop.ctl.to_rest is to_rest and loop.ctl.stop_fade == 0.2
        # And the response time the law's k_lat_lag reads: the command model's delay and
        # turn lag as they stand (the preset's 20 + 50 ms before the fits move them; k_lat
        # 2 on the path only).
        assert loop.ctl.turn_lag == loop.model.delay + loop.model.lag[1] == 0.07
        assert loop.ctl.k_lat_now == (2.0 if to_rest else 1.5)
        slow = _loop(**{'reference.type': kind, 'reference.waypoints_file': waypoints,
                        'compensation.lag_omega': 0.14})
        slow.step_ns(0, np.zeros(3))
        slow.step_ns(20 * MS, np.zeros(3))
        assert slow.ctl.turn_lag == pytest.approx(0.16)
        assert slow.ctl.k_lat_now == 1.5  # 0.2 / 0.16 < k_p


def test_the_integral_is_given_the_innovations_white_part_as_noise():
    # control.i_state filtered: the noise the law's integral leaves out is q less the
    # observer's unbiased estimate, e - e_mean; measured: none.
    rng = np.random.default_rng(3)
    for state in ('filtered', 'measured'):
        loop = _loop(**{'control.i_state': state})
        for k in range(100):
            q = np.array([0.0, 0.0, 0.0]) + rng.normal(0.0, 0.002, 3)
            loop.step(0.02 * k, q)
            noise = loop.ctl.i_noise.copy()
        if state == 'measured':
            assert np.all(noise == 0.0)
        else:
            obs = loop.obs
            assert noise == pytest.approx((obs.e - obs.e_mean)[:2])
            assert np.hypot(*noise) > 0.0


def test_the_integral_on_a_path_takes_its_own_pose():
    # control.i_state_path: the same filter on a path, or the measured pose there while a
    # trajectory keeps the filtered one; 'same' follows control.i_state.
    waypoints = str(Path(__file__).resolve().parents[1] / 'config' / 'waypoints_example.yaml')
    rng = np.random.default_rng(4)
    for kind, on_path, filtered in (('path', 'measured', False), ('path', 'same', True),
                                    ('circle', 'measured', True), ('path', 'filtered', True)):
        loop = _loop(**{'reference.type': kind, 'reference.waypoints_file': waypoints,
                        'control.i_state': 'measured' if on_path == 'filtered' else 'filtered',
                        'control.i_state_path': on_path})
        for k in range(50):
            loop.step(0.02 * k, rng.normal(0.0, 0.002, 3))
        assert bool(np.hypot(*loop.ctl.i_noise) > 0.0) is filtered, (kind, on_path)
