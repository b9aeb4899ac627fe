"""Learning observer: fixed point equals the bias formula (docs/method.md); TLO; first sample."""

import math

from btsmc_ros.core.disturbances import from_spec
from btsmc_ros.core.model import Plant
from btsmc_ros.core.observer import fast_scale, LearningObserver, NullObserver, \
    steady_state_ratio
from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest


def run_observer(obs, f, u=(0.5, 0.2), tau=0.01, seconds=40.0):
    plant = Plant([0.0, 0.0, 0.0], from_spec({'type': 'constant', 'value': f}))
    f_hat = obs.update(plant.q, u, tau)
    for k in range(int(seconds / tau)):
        q = plant.advance(k * tau, u, tau)
        f_hat = obs.update(q, u, tau)
    return f_hat


def test_paper_gains_converge_to_the_biased_fixed_point():
    f = np.array([0.8, -1.5, 0.1])
    obs = LearningObserver([3.0] * 3, [0.75] * 3, [0.48] * 3, 0.75)
    ratio = steady_state_ratio(3.0, 0.75, 0.48, 0.75)
    assert ratio == pytest.approx(1.0 / (1.0 + 3.0 * 0.25 / 1.23))
    assert ratio == pytest.approx(0.62, abs=0.005)  # docs/method.md: 0.621 f
    # u = 0 isolates the fixed point from the observer's Euler prediction of S(q) u.
    assert run_observer(obs, f, u=(0.0, 0.0)) == pytest.approx(ratio * f, rel=1e-6)


@settings(max_examples=15, deadline=None)
@given(L=st.floats(0.5, 10.0), K2=st.floats(0.1, 1.0), K3=st.floats(0.0, 1.0),
       k1=st.floats(0.3, 1.0))
def test_fixed_point_matches_formula_for_any_stable_gains(L, K2, K3, k1):
    # Stable means both roots of the error dynamics' polynomial (docs/method.md, section 2)
    # (z - k1)(z - 1 + tau L) + tau (K2 z + K3) inside the unit circle, with margin enough to
    # settle in 20 s (0.99^2000 = 2e-9); L = K2 = K3 = k1 = 1 at 100 Hz, for one, has
    # both roots on it.
    tau = 0.01
    roots = np.roots([1.0, -k1 - 1.0 + tau * L + tau * K2, k1 * (1.0 - tau * L) + tau * K3])
    assume(np.abs(roots).max() < 0.99)
    f = np.array([0.3, -0.2, 0.05])
    obs = LearningObserver([L] * 3, [K2] * 3, [K3] * 3, k1)
    got = run_observer(obs, f, u=(0.0, 0.0), tau=0.01, seconds=20.0)
    assert got == pytest.approx(steady_state_ratio(L, K2, K3, k1) * f, rel=1e-3, abs=1e-6)


def test_k1_one_is_unbiased_while_moving():
    f = np.array([0.8, -1.5, 0.1])
    obs = LearningObserver([10.0] * 3, [2.0] * 3, [1.0] * 3, 1.0)
    assert run_observer(obs, f, u=(1.0, 0.3)) == pytest.approx(f, abs=2e-3)


def test_first_sample_initialises_without_estimate():
    obs = LearningObserver([1.0] * 3, [1.0] * 3, [1.0] * 3, 1.0)
    assert obs.update([5.0, 6.0, 3.0], (1.0, 1.0), 0.01) == pytest.approx([0, 0, 0])
    assert obs.q_hat == pytest.approx([5.0, 6.0, 3.0])


def test_one_step_by_hand():
    obs = LearningObserver([2.0] * 3, [0.5] * 3, [0.25] * 3, 0.9)
    obs.update([0.0, 0.0, 0.0], (0.0, 0.0), 0.1)
    # q_hat_1 = q_hat_0 + tau (S(q_0) u_0 + L e_0 + f_hat_0) = [0.1, 0, 0] with u_0 = [1, 0].
    f_hat = obs.update([0.2, 0.0, 0.0], (1.0, 0.0), 0.1)
    assert obs.q_hat == pytest.approx([0.1, 0.0, 0.0])
    assert f_hat == pytest.approx([0.5 * 0.1, 0.0, 0.0])
    # Second step uses k1 f_hat + K2 e_2 + K3 e_1.
    f_hat2 = obs.update([0.4, 0.0, 0.0], (1.0, 0.0), 0.1)
    q_hat2 = 0.1 + 0.1 * (1.0 + 2.0 * 0.1 + 0.05)
    e2 = 0.4 - q_hat2
    assert f_hat2[0] == pytest.approx(0.9 * 0.05 + 0.5 * e2 + 0.25 * 0.1)


def test_theta_error_is_wrapped():
    obs = LearningObserver([1.0] * 3, [1.0] * 3, [0.0] * 3, 1.0)
    obs.update([0.0, 0.0, math.pi - 0.01], (0.0, 0.0), 0.01)
    f_hat = obs.update([0.0, 0.0, -math.pi + 0.01], (0.0, 0.0), 0.01)
    assert f_hat[2] == pytest.approx(0.02, abs=1e-9)


def test_tlo_is_k3_zero_and_null_observer_is_zero():
    tlo = LearningObserver([3.0] * 3, [0.75] * 3, [0.0] * 3, 0.75)
    ratio = steady_state_ratio(3.0, 0.75, 0.0, 0.75)
    f = np.array([0.5, 0.5, 0.05])
    assert run_observer(tlo, f, u=(0.0, 0.0)) == pytest.approx(ratio * f, rel=1e-6)
    assert NullObserver().update([1, 2, 3], (1, 1), 0.01) == pytest.approx([0, 0, 0])


PRESET_GAINS = ([3.0] * 3, [0.1] * 3, [0.05] * 3, 1.0)  # config/diff_drive_robot.yaml
TAU = 0.02  # s: 50 Hz


def noisy_rest(obs, f, load_from, samples=1500, sd=0.002, tau=0.02, seed=3):
    """Feed a robot at rest (zero command) with f (m/s) acting from a sample on; noisy."""
    rng = np.random.default_rng(seed)
    q_true = np.zeros(3)
    f_hats, shares, est = [], [], []
    for k in range(samples):
        if k >= load_from:
            q_true = q_true + tau * np.asarray(f)
        f_hats.append(obs.update(q_true + rng.normal(0.0, sd, 3), (0.0, 0.0), tau))
        shares.append(obs.share.copy())
        if obs.samples > 1:
            est.append((obs.estimate(0.2, 1.0, unbiased=True) - q_true,
                        obs.estimate(0.2, 1.0) - q_true))
    return np.array(f_hats), np.array(shares), est


def test_calm_gain_is_validated():
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError, match='calm_gain'):
            LearningObserver(*PRESET_GAINS, calm_gain=bad)


def test_calm_gain_learns_noise_slower_and_a_load_at_the_full_rate():
    # Odometry noise alone: the learning rate sits near calm_gain, and f_hat's own noise
    # (what it feeds into the command) is well below the full-rate observer's.
    full, _, _ = noisy_rest(LearningObserver(*PRESET_GAINS), [0.0] * 3, load_from=10**9)
    calm, share, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25), [0.0] * 3,
                                load_from=10**9)
    assert share[200:, :2].mean() < 0.4  # 0.31 measured
    assert calm[200:, :2].std() < 0.75 * full[200:, :2].std()  # 0.65 measured
    # A 0.05 m/s drift from sample 500: the rate goes to the full one within 10 samples
    # (0.2 s) and f_hat has it within 5 % after 4 s, as the full-rate observer does.
    f = [0.05, -0.05, 0.0]
    full, _, _ = noisy_rest(LearningObserver(*PRESET_GAINS), f, load_from=500)
    calm, share, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25), f,
                                load_from=500)
    assert share[505:515, :2].max() == pytest.approx(1.0)
    for got in (full, calm):
        assert got[700:, :2].mean(axis=0) == pytest.approx(f[:2], rel=0.05)
    late = np.abs(calm[500:700, :2] - f[:2]).mean()
    assert late < 1.3 * np.abs(full[500:700, :2] - f[:2]).mean()


def test_fast_scale_holds_up_to_its_response_and_fades_to_one_by_a_quarter_more():
    assert fast_scale(None, 1.5, 10.0) == 1.0  # no response modelled: as tuned
    assert fast_scale(3.5, 1.5, 10.0) == pytest.approx(1.5)
    assert fast_scale(10.0, 1.5, 10.0) == pytest.approx(1.5)
    assert fast_scale(11.25, 1.5, 10.0) == pytest.approx(1.25)
    assert fast_scale(12.5, 1.5, 10.0) == pytest.approx(1.0)
    assert fast_scale(20.0, 1.5, 10.0) == 1.0
    assert fast_scale(3.5, 1.0, 10.0) == 1.0
    for gain, response in ((0.9, 0.2), (1.5, 0.0)):
        with pytest.raises(ValueError, match='fast_gain'):
            LearningObserver(*PRESET_GAINS, fast_gain=gain, fast_samples=response)


def test_fast_gain_scales_only_the_loaded_part_of_the_learning_share():
    obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, fast_gain=1.5)
    obs.response = 3.5  # periods: 70 ms at 50 Hz
    share = np.array([0.25, 0.625, 1.0])  # calm, half loaded, fully loaded
    assert obs._scheduled(share, TAU) == pytest.approx([0.25, 0.625 * 1.25, 1.5])
    # By the loaded part's mean over 0.5 s: one loaded sample after calm ones hardly counts.
    obs.loaded = np.zeros(3)
    assert obs._scheduled(np.ones(3), TAU) == pytest.approx(1.0 + 0.5 * TAU / 0.5)
    obs.response = 15.0  # past the fade: as tuned
    assert obs._scheduled(share, TAU) is share
    obs.response, obs.on_path = 3.5, True  # not on a path
    assert obs._scheduled(share, TAU) is share

    def run(fast_gain, response, f, load_from):
        obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, fast_gain=fast_gain)
        obs.response = response
        return noisy_rest(obs, f, load_from)[0]

    # A load is learned sooner (90 % of it 33 samples after its onset against 40; the
    # faster loop overshoots more, 1.20 against 1.14 of it); past the fade nothing changes.
    f = [0.05, -0.05, 0.0]
    plain, fast = run(1.0, 3.5, f, 500), run(1.5, 3.5, f, 500)
    assert np.array_equal(run(1.5, 15.0, f, 500), plain)
    reached = [int(np.argmax(got[500:, 0] >= 0.9 * f[0])) for got in (plain, fast)]
    assert 0 < reached[1] <= reached[0] - 5
    assert fast[800:, :2].mean(axis=0) == pytest.approx(f[:2], rel=0.05)
    # Noise alone, read as a load for a sample or two now and then, is learned about as
    # before: the scale follows the loaded part's mean over 0.5 s (1.41x by each sample's).
    plain, fast = run(1.0, 3.5, [0.0] * 3, 10**9), run(1.5, 3.5, [0.0] * 3, 10**9)
    assert fast[200:, :2].std() < 1.15 * plain[200:, :2].std()  # 1.07 measured


def test_load_z_sets_how_far_out_the_innovations_mean_must_stand_per_channel():
    # observer.load_z [2, 1, 1]: on noise alone the first channel learns at calm_gain more
    # of the time than the others (the z-score of a white mean passes 1 a third of the time,
    # 2 a twentieth); a 0.05 m/s drift stands out of both within 10 samples.
    obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, load_z=[2.0, 1.0, 1.0])
    _, share, _ = noisy_rest(obs, [0.0] * 3, load_from=10**9)
    _, same, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25), [0.0] * 3,
                            load_from=10**9)
    assert np.array_equal(share[:, 1:], same[:, 1:])  # each channel on its own
    assert share[200:, 0].mean() < 0.27 < same[200:, 0].mean()  # 0.25, 0.31 measured
    _, share, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25,
                                              load_z=[2.0, 1.0, 1.0]),
                             [0.05, -0.05, 0.0], load_from=500)
    assert share[505:515, :2].max(axis=0) == pytest.approx([1.0, 1.0])


def test_load_hold_lets_the_share_rise_at_once_and_fall_back_over_its_time():
    # observer.load_hold 0.5 s: the share falls back to the sample's own value as
    # exp(-t / 0.5), so from the full rate after the start it stays above
    # calm_gain + 0.75 exp(-t / 0.5); on noise alone it switches far less often (0.1-0.3
    # against 1.2-1.8 times a second measured) at a higher mean (0.50 against 0.31); a
    # drift still reaches the full rate within 10 samples; on a path (on_path, set by the
    # loop) the hold is off unless load_hold_paths.
    for bad in (-0.1, float('nan')):
        with pytest.raises(ValueError, match='load_hold'):
            LearningObserver(*PRESET_GAINS, calm_gain=0.25, load_hold=bad)
    _, plain, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25), [0.0] * 3,
                             load_from=10**9)
    held_obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, load_hold=0.5)
    _, held, _ = noisy_rest(held_obs, [0.0] * 3, load_from=10**9)
    t = (np.arange(len(held)) - 1) * 0.02  # the share is first computed at the 3rd sample
    floor = 0.25 + 0.75 * np.exp(-np.maximum(t, 0.0) / 0.5)
    assert np.all(held[1:] >= floor[1:, None] - 1e-12)
    assert plain[2:30].min() < 0.3 < held[2:30].min()  # the plain share drops at once

    def switches(share):
        return (np.abs(np.diff(share[200:], axis=0)) > 0.3).sum(axis=0)
    assert np.all(switches(held) < 0.3 * switches(plain))
    assert held[200:].mean() < 0.6
    _, loaded, _ = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25, load_hold=0.5),
                              [0.05, -0.05, 0.0], load_from=500)
    assert loaded[505:515, :2].max(axis=0) == pytest.approx([1.0, 1.0])
    for paths, same in ((False, True), (True, False)):
        obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, load_hold=0.5,
                               load_hold_paths=paths)
        obs.on_path = True
        _, share, _ = noisy_rest(obs, [0.0] * 3, load_from=10**9)
        assert np.array_equal(share, plain) == same


def test_unbiased_estimate_filters_the_noise_not_the_lag():
    # While the observer learns a drift its prediction lags: the plain estimate carries 0.8
    # of that lag, the unbiased one takes the innovation's recent mean off it (that mean
    # lags too, so later it overshoots a little). Both halve the 2 mm odometry noise or better.
    _, _, est = noisy_rest(LearningObserver(*PRESET_GAINS, calm_gain=0.25), [0.1, 0.0, 0.0],
                           load_from=500)
    unbiased = np.abs([e[0][0] for e in est])
    plain = np.abs([e[1][0] for e in est])
    assert unbiased[520:560].mean() < 0.6 * plain[520:560].mean()  # 0.4-1.2 s after onset
    assert unbiased[499:700].max() < 0.75 * plain[499:700].max()  # the transient's peak
    for filtered in (unbiased, plain):
        assert filtered[100:490].std() < 0.001 and filtered[800:].max() < 0.003


def test_urgent_learns_at_the_full_rate():
    # The loop sets urgent while the robot is more than half the band off: not noise.
    obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25)
    rng = np.random.default_rng(0)
    for k in range(300):
        obs.urgent = k >= 200
        obs.update(rng.normal(0.0, 0.002, 3), (0.0, 0.0), 0.02)
        if k == 199:
            assert obs.share[:2].min() < 1.0
    assert obs.share == pytest.approx(np.ones(3))


def _noise_drift(restart, seed, windows=200, sigma=0.002, tau=0.02):
    """RMS change of f_hat (m/s) over 1 s windows of odometry noise alone, shape ()."""
    rng = np.random.default_rng(seed)
    obs = LearningObserver(3.0, 0.1, 0.05, 1.0, frame='body', calm_gain=0.25)
    for _ in range(500):
        obs.update(rng.normal(0.0, sigma, 3) * [1, 1, 0], (0.0, 0.0), tau)
    d = []
    for _ in range(windows):
        f0 = obs.f_hat.copy()
        if restart:
            obs.restart()
        for _ in range(int(1.0 / tau)):
            obs.update(rng.normal(0.0, sigma, 3) * [1, 1, 0], (0.0, 0.0), tau)
        d.append(obs.f_hat[:2] - f0[:2])
    return float(np.sqrt(np.mean(np.square(d))))


@pytest.mark.parametrize('seed', [0, 1])
def test_a_restart_learns_no_drift_from_its_first_noisy_sample(seed):
    # q_hat restarts at one noisy measurement; learning that offset's decay moved f_hat
    # 2.8x as much as the noise alone does (the weight 1 / n on the innovation: 1.3x,
    # the learning statistics starting again).
    calm, restarted = _noise_drift(False, seed), _noise_drift(True, seed)
    assert 0.5e-3 < calm < 1.5e-3
    assert restarted < 1.6 * calm


def test_a_restart_keeps_the_lag_under_a_load_it_has_not_learned():
    # No learning (K2 = K3 = 0): a drift d is carried by L e alone, e = d / L in steady
    # state. Restarted at q - e_mean, the innovation stays there instead of starting at 0.
    d, L, tau = np.array([0.05, -0.02, 0.01]), 3.0, 0.02
    obs = LearningObserver(L, 0.0, 0.0, 1.0)
    q = np.zeros(3)
    for _ in range(1000):
        obs.update(q, (0.0, 0.0), tau)
        q = q + tau * d
    assert obs.e == pytest.approx(d / L, rel=1e-6)
    obs.restart()
    q = q + 0.3 * d  # a gap of 0.3 s
    for _ in range(20):
        obs.update(q, (0.0, 0.0), tau)
        q = q + tau * d
        assert obs.e == pytest.approx(d / L, rel=1e-3)


def test_a_held_goal_learns_at_the_calm_rate_with_calm_at_goal():
    # A load from sample 500 would take the rate to the full one; while the loop says the
    # goal is held (resting) it stays at calm_gain, urgent or not, with calm_at_goal only.
    f = [0.05, -0.05, 0.0]
    for calm_at_goal in (True, False):
        obs = LearningObserver(*PRESET_GAINS, calm_gain=0.25, calm_at_goal=calm_at_goal)
        obs.resting = obs.urgent = True
        _, share, _ = noisy_rest(obs, f, load_from=500)
        assert share[505:] == pytest.approx(0.25 if calm_at_goal else 1.0)
