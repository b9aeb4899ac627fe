"""The online fit of the servos' lag (core/lag_fit.py), alone and in the closed loop."""

import math

from btsmc_ros import zoo
from btsmc_ros.core.identification import travelled
from btsmc_ros.core.lag_fit import LagFit
import numpy as np
import pytest

RATE = 50.0
DT = 1.0 / RATE


def _drive(fit, true_lag, commands, noise=0.002, seed=0, vel=(0.0, 0.0), delay=0, trace=None):
    """
    Run a first-order unicycle through the fit; return the lags over time.

    The plant applies each command ``delay`` samples after it was sent; ``trace``, a
    list, gets the fit's delay after each sample.
    """
    rng = np.random.default_rng(seed)
    q = np.zeros(3)
    vel = np.array(vel, dtype=float)
    q_prev = None
    out = []
    t_ns = 0
    for k, sent in enumerate(commands):
        fit.sent(t_ns, np.asarray(sent, dtype=float))
        u = np.asarray(commands[k - delay] if k >= delay else (0.0, 0.0), dtype=float)
        # Exact first-order response over the interval (the command held), then the pose.
        a = np.exp(-DT / np.asarray(true_lag))
        dist = u * DT + (vel - u) * np.asarray(true_lag) * (1.0 - a)
        vel = u + (vel - u) * a
        th_mid = q[2] + 0.5 * dist[1]
        q = q + [dist[0] * math.cos(th_mid), dist[0] * math.sin(th_mid), dist[1]]
        meas = q + rng.normal(0.0, noise, 3)
        step = int(round(DT * 1e9))
        out.append(fit.update(t_ns, t_ns + step,
                              None if q_prev is None else travelled(q_prev, meas)).copy())
        t_ns += step
        q_prev = meas
        if trace is not None:
            trace.append(fit.delay)
    return np.array(out)


def _steps(n, seed=1):
    """Commands that change every 0.5-1 s: v in +-0.4 m/s, omega in +-1.2 rad/s."""
    rng = np.random.default_rng(seed)
    cmds, u = [], np.zeros(2)
    for k in range(n):
        if k % int(rng.integers(25, 50)) == 0:
            u = rng.uniform([-0.4, -1.2], [0.4, 1.2])
        cmds.append(u.copy())
    return cmds


@pytest.mark.parametrize('true_lag', [(0.3, 0.3), (0.15, 0.25)])
def test_a_slower_servo_is_found(true_lag):
    fit = LagFit((0.05, 0.05))
    lags = _drive(fit, true_lag, _steps(int(30 * RATE)))
    # Within 20 % of the truth, from a configured value 3-6 times too small.
    assert lags[-1] == pytest.approx(true_lag, rel=0.2)


def test_nothing_moves_before_the_warmup():
    # A 300 ms servo against 50 ms configured: after 3 s of data the 2 s warm-up has
    # moved the lags, a 5 s one (reached after 7 s with the 10 s memory) has not.
    cmds = _steps(int(3 * RATE))
    early = _drive(LagFit((0.05, 0.05), warmup=2.0), (0.3, 0.3), cmds)
    late = _drive(LagFit((0.05, 0.05), warmup=5.0), (0.3, 0.3), cmds)
    assert np.all(late == 0.05)
    assert np.all(early[:int(2 * RATE)] == 0.05)
    assert np.all(early[-1] > 0.1)


def test_the_configured_lag_stays_when_it_is_right():
    fit = LagFit((0.05, 0.05))
    lags = _drive(fit, (0.05, 0.05), _steps(int(30 * RATE)))
    assert np.all(np.abs(np.log(lags / 0.05)) < math.log(1.3))


def test_without_excitation_nothing_moves():
    # A constant command, the robot (and the fit's candidates) already at it, shows no
    # lag at all: the fit keeps the configured one, exactly.
    fit = LagFit((0.05, 0.08))
    fit._x[:] = np.array([[0.2], [0.1]])
    lags = _drive(fit, (0.3, 0.3), [(0.2, 0.1)] * int(30 * RATE), vel=(0.2, 0.1))
    assert np.all(lags[-1] == (0.05, 0.08))


def test_a_pose_jump_is_not_compared():
    fit = LagFit((0.05, 0.05))
    cmds = _steps(int(30 * RATE))
    lags = _drive(fit, (0.3, 0.3), cmds[:600])
    # A 2 m jump given as None (what the loop passes on a jump) leaves the fit as it was;
    # given as motion it would wreck the sums.
    before = fit.lag.copy()
    fit.sent(600 * 20_000_000, cmds[600])
    assert np.all(fit.update(600 * 20_000_000, 601 * 20_000_000, None) == before)
    assert fit._ring == []
    assert lags.shape == (600, 2)


@pytest.mark.parametrize('samples', [3, 8])
def test_a_longer_delay_is_found_with_the_lag(samples):
    # 60 and 160 ms of delay where 20 ms is configured: the delay to the nearest candidate
    # (0.06; 0.15-0.175 s) and the lag within 20 %, not the delay taken for lag.
    fit = LagFit((0.05, 0.05), 0.02, fit_delay=True)
    lags = _drive(fit, (0.1, 0.1), _steps(int(30 * RATE)), delay=samples)
    assert abs(fit.delay - samples * DT) <= 0.015
    assert lags[-1] == pytest.approx((0.1, 0.1), rel=0.2)


def test_the_configured_delay_stays_when_it_is_right():
    fit = LagFit((0.05, 0.05), 0.02, fit_delay=True)
    trace = []
    _drive(fit, (0.05, 0.05), _steps(int(30 * RATE)), delay=1, trace=trace)
    assert set(trace) == {0.02}


def test_without_excitation_the_delay_stays():
    fit = LagFit((0.05, 0.05), 0.02, fit_delay=True)
    fit._x[:] = np.array([[0.2], [0.1]])
    fit.hold((0.2, 0.1))
    trace = []
    _drive(fit, (0.3, 0.3), [(0.2, 0.1)] * int(30 * RATE), vel=(0.2, 0.1), delay=8,
           trace=trace)
    assert set(trace) == {0.02}


def test_the_delay_grid_alone_reproduces_the_lag_fit():
    # With the configured delay as the only candidate the fit is the lag fit it was; a
    # grid of delays leaves the lags where the configured delay stays (the same sums).
    cmds = _steps(int(20 * RATE))
    alone = _drive(LagFit((0.05, 0.05), 0.02), (0.2, 0.2), cmds, delay=1)
    grid = LagFit((0.05, 0.05), 0.02, fit_delay=True)
    trace = []
    both = _drive(grid, (0.2, 0.2), cmds, delay=1, trace=trace)
    assert set(trace) == {0.02}
    assert np.array_equal(alone, both)


def _path_on_a_slow_servo(fit_lag, calm_at_goal, k_lat=2.0):
    run = {'effect': 'all', 'rate_hz': RATE, 'reference': 'path', 'disturbance': 'none',
           'controller': 'real_robot', 'seed': 0}
    return zoo.run_one(run, overrides={'robot.servo_time_constant': 0.3,
                                       'compensation.fit_lag': fit_lag,
                                       'observer.calm_at_goal': calm_at_goal,
                                       'control.k_lat': k_lat})


def test_a_300_ms_servo_no_longer_rings_on_the_path():
    # The real-robot preset models 50 ms servos. On 300 ms ones the learning observer took
    # the unmodelled lag for a disturbance and, learning at the full rate at the goal, the
    # heading rang at +-0.6 rad (0.12 m off the goal over the last 10 s); with the fit it
    # holds the goal, and so does the calm learning rate at the goal without the fit, at
    # the lateral gain k_p. (Without the fit the preset's k_lat 2 stays, scaled by the
    # configured 50 ms: against 300 ms that rang, 32 mm; the fit is what finds the lag.)
    fitted = _path_on_a_slow_servo(True, False)
    assert not fitted['diverged'] and fitted['max_error_m'] < 0.01
    fixed = _path_on_a_slow_servo(False, False)
    assert fixed['max_error_m'] > 5 * fitted['max_error_m']
    assert _path_on_a_slow_servo(False, True, k_lat=-1.0)['max_error_m'] < 0.01


def _lemniscate_late(fit_delay):
    run = {'effect': 'all', 'rate_hz': RATE, 'reference': 'lemniscate', 'disturbance': 'none',
           'controller': 'real_robot', 'seed': 0}
    return zoo.run_one(run, overrides={'robot.delay': 10, 'compensation.fit_delay': fit_delay})


def test_a_200_ms_delay_no_longer_rings():
    # Ten samples of delay where the preset models one: with the lag fitted alone the
    # heading rang (0.06 m off the lemniscate over the last 10 s); with the delay fitted too
    # it tracks as on the robot the preset was tuned for.
    fitted = _lemniscate_late(True)
    assert not fitted['diverged'] and fitted['max_error_m'] < 0.004
    lag_only = _lemniscate_late(False)
    assert lag_only['max_error_m'] > 5 * fitted['max_error_m']


def test_the_loop_models_and_reports_the_fitted_delay():
    # The preset's loop on a unicycle that applies each command 8 samples (160 ms) late,
    # with 2 mm / 2 mrad odometry noise: the model takes the delay up (on the circle
    # only the turns excite it, and 0.125 s with 35-65 ms of lag explains them as well
    # as 0.15-0.175 s would), beyond 0.03 s the prediction's share is learned, and the log
    # says so once.
    from btsmc_ros.core.factory import make_tracking_loop
    from btsmc_ros.core.params import load_preset
    from btsmc_ros.nodes.loop_report import diagnostic_values
    p = load_preset('diff_drive_robot', {})
    loop = make_tracking_loop(p)
    rng = np.random.default_rng(0)
    q = np.zeros(3)
    sent = [(0.0, 0.0)] * 8
    said = []
    for k in range(int(30 * RATE)):
        st = loop.step(k * DT, q + rng.normal(0.0, 0.002, 3))
        said += [text for _, text in loop.events]
        loop.events.clear()
        sent.append((st.v, st.omega))
        v, w = sent[-9]
        q = q + DT * np.array([v * math.cos(q[2] + 0.5 * DT * w),
                               v * math.sin(q[2] + 0.5 * DT * w), w])
    assert 0.1 <= loop.model.delay <= 0.2
    # A kinematic robot with pure dead time and no load: the command model's prediction is
    # the better one, and the position takes most of it (docs/method.md 6.8; measured 0.75,
    # the fitted delay a grid step off the true 160 ms).
    assert loop.predict_share > 0.5
    vals = diagnostic_values(loop)
    assert vals['delay_s'] == f'{loop.model.delay:.3f}'
    assert vals['pose_share'] == f'{loop.predict_share:.2f}'
    fitted = [s for s in said if s.startswith('command delay fitted at')]
    assert len(fitted) == 1 and f'{loop.model.delay:.3f} s' in fitted[0]
