"""The online fit of the servos' lag (core/lag_fit.py), alone and in the closed loop."""

import math

from btsmc_ros import zoo
from btsmc_ros.core.identification import travelled
from btsmc_ros.core.lag_fit import LagFit
import numpy as np
import pytest

RATE = 50.0
DT = 1.0 / RATE


def _drive(fit, true_lag, commands, noise=0.002, seed=0, vel=(0.0, 0.0)):
    """Run a first-order unicycle (delay 0) through the fit; return the lags over time."""
    rng = np.random.default_rng(seed)
    q = np.zeros(3)
    vel = np.array(vel, dtype=float)
    q_prev = None
    out = []
    for u in commands:
        u = np.asarray(u, dtype=float)
        # Exact first-order response over the interval (the command held), then the pose.
        a = np.exp(-DT / np.asarray(true_lag))
        dist = u * DT + (vel - u) * np.asarray(true_lag) * (1.0 - a)
        vel = u + (vel - u) * a
        th_mid = q[2] + 0.5 * dist[1]
        q = q + [dist[0] * math.cos(th_mid), dist[0] * math.sin(th_mid), dist[1]]
        meas = q + rng.normal(0.0, noise, 3)
        out.append(fit.update([(DT, u)], None if q_prev is None else travelled(q_prev, meas)))
        q_prev = meas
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
    assert np.all(fit.update([(DT, cmds[600])], None) == before)
    assert fit._ring == []
    assert lags.shape == (600, 2)


def _path_on_a_slow_servo(fit_lag):
    run = {'effect': 'all', 'rate_hz': RATE, 'reference': 'path', 'disturbance': 'none',
           'controller': 'real_robot', 'seed': 0}
    return zoo.run_one(run, overrides={'robot.servo_time_constant': 0.3,
                                       'compensation.fit_lag': fit_lag})


def test_a_300_ms_servo_no_longer_rings_on_the_path():
    # The real-robot preset models 50 ms servos. On 300 ms ones the learning observer took
    # the unmodelled lag for a disturbance and the heading rang at +-0.6 rad after the
    # corner (0.12 m off the goal over the last 10 s); with the fit it holds the goal.
    fitted = _path_on_a_slow_servo(True)
    assert not fitted['diverged'] and fitted['max_error_m'] < 0.01
    fixed = _path_on_a_slow_servo(False)
    assert fixed['max_error_m'] > 5 * fitted['max_error_m']
