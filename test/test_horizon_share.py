"""The learned share of the delay's prediction (horizon_share.py), on synthetic predictions."""

from btsmc_ros.core.horizon_share import HorizonShare
import numpy as np
import pytest

DT = 0.02   # s: 50 Hz
D = 0.15    # s: the horizon


def drive(share, seconds, pose_error, ff_error, noise=0.0, speed=0.5, t0=0.0, seed=0):
    """
    Drive a robot at ``speed`` along x; each sample predicts D ahead with these errors (m).

    ``pose_error`` / ``ff_error``: functions of the rng giving each prediction's error (2,);
    ``noise``: the odometry noise (m) on the checking samples, the same for both.
    """
    rng = np.random.default_rng(seed)
    t = t0
    for _ in range(int(round(seconds / DT))):
        true = np.array([speed * t, 0.0])
        share.check(t, true + rng.normal(0.0, noise, 2))
        ahead = np.array([speed * (t + D), 0.0])
        share.add(t, D, ahead + pose_error(rng), ahead + ff_error(rng))
        t += DT
    return t


def const(x, y=0.0):
    return lambda rng: np.array([x, y])


def test_the_right_prediction_takes_the_whole_share():
    s = HorizonShare()
    drive(s, 10.0, const(0.0), const(0.005, -0.002))
    assert s.share(0.0) == pytest.approx(1.0)
    s = HorizonShare()
    drive(s, 10.0, const(0.004), const(0.0))
    assert s.share(1.0) == pytest.approx(0.0)


def test_two_equally_wrong_predictions_share_evenly():
    s = HorizonShare()
    drive(s, 20.0, lambda rng: rng.normal(0.0, 0.003, 2), lambda rng: rng.normal(0.0, 0.003, 2))
    assert 0.4 < s.share(0.0) < 0.6
    # One half as wrong: the least-squares mix is 1 / (1 + 1/4) = 0.8 of it.
    s = HorizonShare()
    drive(s, 20.0, lambda rng: rng.normal(0.0, 0.0015, 2), lambda rng: rng.normal(0.0, 0.003, 2))
    assert 0.72 < s.share(0.0) < 0.88


def test_the_checking_samples_noise_is_common_and_drops_out():
    # 10 mm of odometry noise against a 1 mm bias of the feedforward form: still all pose.
    s = HorizonShare()
    drive(s, 20.0, const(0.0), const(0.001), noise=0.010)
    assert s.share(0.0) > 0.9


def test_a_prediction_is_checked_at_its_own_time_between_samples():
    # Due 13 ms after a sample at 1 m/s: against the nearer sample the exact prediction
    # would be 7-13 mm off, and the 1 mm-wrong one would win.
    s = HorizonShare()
    rng = np.random.default_rng(0)
    for k in range(500):
        t = k * DT
        s.check(t, np.array([t, 0.0]))
        s.add(t, 0.133, np.array([t + 0.133, 0.0]), np.array([t + 0.133 + 0.001, 0.0]))
    assert s.share(0.0) == pytest.approx(1.0)
    del rng


def test_the_default_until_a_second_of_checks_and_after_reset():
    s = HorizonShare()
    drive(s, D + 0.5, const(0.0), const(0.005))
    assert s.share(0.3) == 0.3  # 0.5 s of checks
    drive(s, 1.0, const(0.0), const(0.005), t0=D + 0.5)
    assert s.share(0.3) == pytest.approx(1.0)
    s.reset()
    assert s.share(0.3) == 0.3 and s.weight == 0.0


def test_forgotten_and_overtaken_predictions_are_not_checked():
    s = HorizonShare()
    s.check(0.0, [0.0, 0.0])
    s.add(0.0, D, [9.0, 9.0], [0.0, 0.0])  # wildly wrong: would take the share to 0
    s.forget()
    s.check(0.2, [0.0, 0.0])
    assert s.weight == 0.0
    # Made before a gap and due inside it: dropped, not checked against a stale pose.
    s.add(0.2, 0.05, [9.0, 9.0], [0.0, 0.0])
    s.check(0.6, [0.0, 0.0])
    s.check(0.62, [0.0, 0.0])
    assert s.weight == 0.0


def test_the_sums_forget_with_time():
    s = HorizonShare(memory=2.0)
    t = drive(s, 20.0, const(0.0), const(0.005))
    assert s.share(0.5) == pytest.approx(1.0)
    drive(s, 10.0, const(0.005), const(0.0), t0=t)  # the robot changed: 5 memories later
    assert s.share(0.5) < 0.05
