"""Model: S(q), angle wrapping, and the plant's integration under a held command."""

import math

from btsmc_ros.core.disturbances import from_spec
from btsmc_ros.core.model import input_matrix, kinematics, Plant, wrap, wrap_angle
from hypothesis import given, strategies as st
import numpy as np
import pytest


def test_input_matrix_hand_values():
    s = input_matrix([1.0, 2.0, math.pi / 2])
    assert s == pytest.approx(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), abs=1e-15)
    assert kinematics([0, 0, 0.0], [2.0, 0.5], [0.1, 0.2, 0.3]) == pytest.approx(
        [2.1, 0.2, 0.8])


@pytest.mark.parametrize('a, w', [(math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
                                  (0.5, 0.5), (2 * math.pi + 0.1, 0.1), (-2.0 * math.pi, 0.0)])
def test_wrap_hand_values(a, w):
    assert wrap(a) == pytest.approx(w, abs=1e-12)
    assert wrap_angle(a) == pytest.approx(w, abs=1e-12)


@given(st.floats(-1e4, 1e4))
def test_wrap_range_and_equivalence(a):
    w = wrap(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    assert math.isclose(wrap_angle(a), w, abs_tol=1e-12)


def test_plant_held_command_follows_circle_arc():
    # v, omega constant and f = 0: exact arc of radius v/omega.
    v, w, T = 1.5, 0.8, 2.0
    p = Plant([0.0, 0.0, 0.0], from_spec('none'), max_step=1e-3)
    q = p.advance(0.0, (v, w), T)
    r = v / w
    assert q == pytest.approx([r * math.sin(w * T), r * (1 - math.cos(w * T)), w * T], abs=1e-9)


def test_plant_adds_world_frame_disturbance():
    p = Plant([1.0, 1.0, 0.3], from_spec({'type': 'constant', 'value': [0.2, -0.1, 0.05]}))
    q = p.advance(0.0, (0.0, 0.0), 2.0)
    assert q == pytest.approx([1.4, 0.8, 0.4], abs=1e-12)


def test_plant_splits_interval_into_substeps():
    # A coarse step must still integrate a fast rotation accurately (sub-stepping).
    p = Plant([0.0, 0.0, 0.0], from_spec('none'), max_step=1e-3)
    q = p.advance(0.0, (1.0, 10.0), 0.1)
    assert q == pytest.approx([0.1 * math.sin(1.0), 0.1 * (1 - math.cos(1.0)), 1.0], abs=1e-9)
