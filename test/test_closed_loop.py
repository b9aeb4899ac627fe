"""The paper scenario, offline: what must hold at 100 Hz, and the paper preset as it is."""

from btsmc_ros.core.params import load_preset
from btsmc_ros.core.simulation import simulate
import pytest


@pytest.fixture(scope='module')
def proposed():
    return simulate(load_preset('recommended')).metrics()


@pytest.fixture(scope='module')
def tlo():
    return simulate(load_preset('recommended', {'observer.type': 'tlo'})).metrics()


def test_recommended_tracks_inside_the_band_through_the_disturbance(proposed):
    m = proposed
    assert not m['diverged']
    assert m['t_c'] is not None and m['t_c'] <= 10.0
    assert max(m['max_abs_e_pre'][:2]) <= 0.05
    assert max(m['max_abs_e_post'][:2]) <= 0.05
    assert m['recovery_s'] is not None and m['recovery_s'] <= 1.0


def test_recommended_estimates_within_band_and_beats_tlo(proposed, tlo):
    assert max(proposed['max_abs_f_tilde']) <= 0.05
    assert max(tlo['max_abs_f_tilde']) > max(proposed['max_abs_f_tilde'])
    assert sum(tlo['rms_f_tilde']) > sum(proposed['rms_f_tilde'])


def test_paper_gains_leave_the_observer_biased():
    m = simulate(load_preset('paper', {'switching.mode': 'implicit', 'sim.rate': 100.0,
                                       'sim.duration': 45.0})).metrics()
    # SPEC: f_hat -> 0.62 f, so about 1.8 m/s of error on f2 (4.8 m/s peak), not 0.05.
    assert m['max_abs_f_tilde'][1] > 1.0


def test_paper_sign_switching_at_100hz_diverges():
    m = simulate(load_preset('paper', {'sim.rate': 100.0, 'sim.duration': 20.0})).metrics()
    assert m['diverged'] and m['diverged_at_s'] < 20.0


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
