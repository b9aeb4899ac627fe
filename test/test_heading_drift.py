"""The drift carried over a coast as the heading turns (core/heading_drift.py)."""

import math

from btsmc_ros.core.heading_drift import HeadingDrift
from btsmc_ros.core.observer import to_body, to_world
import numpy as np
import pytest


def _drift(theta, force=(0.0, 40.0), k_along=500.0, k_across=1000.0, loss=-0.02, yaw=-0.07):
    """Return the drift of a world-fixed force through responses along and across, plus a loss."""
    h = np.array([math.cos(theta), math.sin(theta)])
    n = np.array([-math.sin(theta), math.cos(theta)])
    along = float(np.dot(force, h)) / k_along + loss
    across = float(np.dot(force, n)) / k_across
    return to_world([along, across, yaw], theta)


def test_a_world_force_through_two_responses_is_predicted_at_a_new_heading():
    hd = HeadingDrift()
    for k in range(300):  # 6 s of a 0.25 rad/s turn: 1.5 rad
        t = 0.02 * k
        hd.add(t, 0.25 * t, _drift(0.25 * t))
    drift_at = hd.model()
    assert drift_at is not None
    for theta in (1.5, 1.8, 2.2):  # ahead of the last heading, as a coast goes
        assert drift_at(theta) == pytest.approx(_drift(theta), abs=1e-12)
    # Neither frame holds it: carried from the last heading (1.5 rad) to 2.2 rad as it
    # was in the world frame or in the robot's, the drift is 6-10 mm/s off.
    held_world = _drift(1.5)
    held_body = to_world(to_body(_drift(1.5), 1.5), 2.2)
    assert np.abs(held_world - _drift(2.2)).max() > 0.005
    assert np.abs(held_body - _drift(2.2)).max() > 0.005


def test_the_fit_passes_through_the_last_sample_and_waits_for_a_turn():
    hd = HeadingDrift()
    rng = np.random.default_rng(0)
    for k in range(400):  # straight: the heading has not turned
        hd.add(0.02 * k, 0.3, _drift(0.3) + rng.normal(0.0, 1e-3, 3))
    assert hd.model() is None
    hd.reset()
    last = None
    for k in range(600):
        t = 0.02 * k
        last = _drift(0.2 * t) + rng.normal(0.0, 1e-3, 3)
        hd.add(t, 0.2 * t, last)
    drift_at = hd.model()
    assert drift_at(0.2 * 0.02 * 599) == pytest.approx(last, abs=1e-12)
    # Only the window's samples count: the last 8 s of 12.
    kept = hd.samples[-1][0] - hd.samples[0][0]
    assert kept <= 8.0 < kept + 0.02 + 1e-9 and len(hd.samples) < 600
