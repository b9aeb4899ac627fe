"""
The paper scenario, offline: the recommended preset at 100 Hz, the paper preset as it is.

Figures are pinned to independent values where they exist (the observer's bias from its
transfer function) and otherwise to within 20 % of the measured values (docs/results.md:
t_c 0.27 s, max |x_e|, |y_e| after the onset 0.0125 / 0.0167 m, recovery 0.15 s).
"""

import cmath

from btsmc_ros.core.params import load_preset
from btsmc_ros.core.simulation import simulate
import pytest


@pytest.fixture(scope='module')
def proposed():
    return simulate(load_preset('recommended')).metrics()


@pytest.fixture(scope='module')
def tlo():
    return simulate(load_preset('recommended', {'observer.type': 'tlo'})).metrics()


def within(value, measured, share=0.2):
    return (1 - share) * measured <= value <= (1 + share) * measured


def test_recommended_tracks_inside_the_band_through_the_disturbance(proposed):
    m = proposed
    assert not m['diverged']
    assert m['t_c'] is not None and within(m['t_c'], 0.27)
    assert max(m['max_abs_e_pre'][:2]) <= 0.05
    assert within(m['max_abs_e_post'][0], 0.0125) and within(m['max_abs_e_post'][1], 0.0167)
    assert m['recovery_s'] is not None and within(m['recovery_s'], 0.15)


def test_recommended_estimates_within_band_and_beats_tlo(proposed, tlo):
    assert max(proposed['max_abs_f_tilde']) <= 0.05
    assert max(tlo['max_abs_f_tilde']) > max(proposed['max_abs_f_tilde'])
    assert sum(tlo['rms_f_tilde']) > sum(proposed['rms_f_tilde'])


def bias_amplitude(L, K2, K3, k1, rate, omega, amplitude):
    """
    Steady amplitude of f - f_hat for f = amplitude sin(omega t), from the transfer function.

    The observer's error equations (docs/method.md) in z: e (z - 1 + tau L) = F - tau f_hat,
    f_hat (z - k1) = (K2 z + K3) e, where F is the integral of f over a sample; so
    f_hat / F = (K2 z + K3) / ((z - k1)(z - 1 + tau L) + tau (K2 z + K3)).
    """
    tau = 1.0 / rate
    z = cmath.exp(1j * omega * tau)
    h = (K2 * z + K3) / ((z - k1) * (z - 1 + tau * L) + tau * (K2 * z + K3))
    return amplitude * abs(1 - (z - 1) / (1j * omega) * h)


@pytest.mark.parametrize('observer, K3', [('proposed', 0.48), ('tlo', 0.0)])
def test_paper_gains_leave_the_observer_biased_as_derived(observer, K3):
    m = simulate(load_preset('paper', {'switching.mode': 'implicit', 'sim.rate': 100.0,
                                       'observer.type': observer})).metrics()
    # k1 = 0.75 < 1: f_hat settles short of f. On f2 = 4.8 sin(0.2 t): 1.822 m/s of error
    # (paper gains), 2.404 m/s with K3 = 0 (TLO); about (1 - k1) L / ((1 - k1) L + K2 + K3)
    # of the peak, as the fixed point for a constant f says (0.379 and 0.5).
    want = bias_amplitude(3.0, 0.75, K3, 0.75, 100.0, 0.2, 4.8)
    assert want == pytest.approx(1.822 if K3 else 2.404, abs=1e-3)
    assert m['max_abs_f_tilde'][1] == pytest.approx(want, abs=1e-3)


def test_no_observer_leaves_the_whole_disturbance():
    m = simulate(load_preset('paper', {'switching.mode': 'implicit', 'sim.rate': 100.0,
                                       'observer.type': 'none'})).metrics()
    assert m['max_abs_f_tilde'][1] == pytest.approx(4.8, abs=1e-3)


def test_paper_sign_switching_at_100hz_diverges_through_theta_d():
    """The literal law diverges; its gains with theta_d from the smooth part do not."""
    r = simulate(load_preset('paper', {'sim.rate': 100.0, 'sim.duration': 20.0}))
    m = r.metrics()
    assert m['diverged'] and m['diverged_at_s'] < 20.0
    # The cause: theta_d from the switching terms turns by about 1 rad a sample.
    th = r.theta_d[:200]
    jumps = abs((th[1:] - th[:-1] + 3.14159) % 6.28318 - 3.14159)
    assert jumps.max() > 0.5


@pytest.fixture(scope='module')
def smooth_sgn():
    """
    Run the paper's sgn law (gains, no cap) with theta_d from the smooth part, 1 kHz.

    36 s: the disturbance from 30 s and 6 s of it (every figure asserted below is the same
    as over the scenario's 60 s but the fixed gain's f_tilde, 0.108 against 0.139).
    """
    return {law: simulate(load_preset('paper_smooth', {'gain.law': law,
                                                       'sim.duration': 36.0})).metrics()
            for law in ('barrier', 'classic', 'fixed')}


def test_smooth_theta_d_makes_the_papers_sgn_law_converge(smooth_sgn):
    m = smooth_sgn['barrier']
    assert not m['diverged']
    assert m['t_c'] is not None and m['t_c'] <= 0.5
    assert max(m['max_abs_e_post'][:2]) <= 0.03
    assert m['recovery_s'] is not None and m['recovery_s'] <= 0.5
    assert max(m['max_abs_f_tilde']) <= 0.035


def test_under_sgn_the_barrier_gain_beats_classic_asmc_and_a_fixed_gain(smooth_sgn):
    # Classic ASMC keeps integrating |s| under chattering until K tau is too large.
    assert smooth_sgn['classic']['diverged']
    fixed, barrier = smooth_sgn['fixed'], smooth_sgn['barrier']
    assert not fixed['diverged']
    assert max(fixed['max_abs_e_post'][:2]) > 1.3 * max(barrier['max_abs_e_post'][:2])
    assert max(fixed['max_abs_f_tilde']) > 5 * max(barrier['max_abs_f_tilde'])


def test_no_observer_is_worse_on_y_than_the_proposed(proposed):
    none = simulate(load_preset('recommended', {'observer.type': 'none'})).metrics()
    assert none['max_abs_e_post'][1] > proposed['max_abs_e_post'][1]


def test_odometry_noise_keeps_position_inside_the_band():
    # Implicit switching passes measured noise to u with gain 1/tau, so theta_d (and the
    # heading error against it) jitters; the position stays well inside the band.
    r = simulate(load_preset('recommended', {'sim.odom_noise_std': [0.001, 0.001, 0.002],
                                             'sim.duration': 10.0}))
    assert not r.diverged
    e = r.errors[r.t >= 5.0]
    assert abs(e[:, :2]).max() < 0.05
