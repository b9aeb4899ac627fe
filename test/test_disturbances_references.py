"""Disturbance profiles and reference trajectories: values, derivatives, errors."""

import math
from pathlib import Path

from btsmc_ros.core import disturbances, reference_spec
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_paper_disturbance_zero_before_onset_then_profile():
    d = disturbances.from_spec('paper')
    assert d.value(29.99) == pytest.approx([0, 0, 0])
    t = 40.0
    assert d.value(t) == pytest.approx([0.8 * math.cos(0.2 * t), 4.8 * math.sin(0.2 * t), 0.1])


def test_sum_composes_and_step_window():
    d = disturbances.from_spec({'type': 'sum', 'terms': [
        {'type': 'step', 'value': [1, 0, 0], 'start': 1.0, 'end': 2.0},
        {'type': 'constant', 'value': [0, 2, 0]}]})
    assert d.values(np.array([0.5, 1.5, 2.5])) == pytest.approx(
        np.array([[0, 2, 0], [1, 2, 0], [0, 2, 0]]))


def test_noise_is_seeded_and_has_requested_std():
    spec = {'type': 'noise', 'std': [0.1, 0.2, 0.0], 'cutoff_hz': 2.0, 'seed': 7}
    a = disturbances.from_spec(spec).values(np.linspace(0, 500, 50001))
    b = disturbances.from_spec(spec).values(np.linspace(0, 500, 50001))
    assert np.array_equal(a, b)
    assert np.std(a, axis=0) == pytest.approx([0.1, 0.2, 0.0], rel=0.25, abs=1e-12)


def test_bad_specs_are_refused_with_names():
    with pytest.raises(ValueError, match='disturbance type must be one of'):
        disturbances.from_spec({'type': 'gust'})
    with pytest.raises(ValueError, match='step'):
        disturbances.from_spec({'type': 'step', 'amplitude': 1})
    with pytest.raises(ValueError, match='reference type must be one of'):
        reference_spec.from_spec('spiral')
    with pytest.raises(ValueError, match='radius'):
        reference_spec.from_spec({'type': 'circle', 'radius': -1.0})


SPECS = ['paper', {'type': 'line', 'start': [1, 2], 'heading': 0.7, 'speed': 0.4},
         {'type': 'circle', 'center': [1, -1], 'radius': 2.0, 'omega': 0.3, 'phase': 0.2},
         {'type': 'lemniscate', 'center': [0, 1], 'size': 3.0, 'omega': 0.4, 't0': 2.0}]


@pytest.mark.parametrize('spec', SPECS)
@settings(max_examples=25, deadline=None)
@given(t=st.floats(0.0, 100.0))
def test_reference_derivatives_match_finite_differences(spec, t):
    ref = reference_spec.from_spec(spec)
    h = 1e-5
    a, b, c = ref.sample(t - h), ref.sample(t), ref.sample(t + h)
    assert b.vel == pytest.approx((c.pos - a.pos) / (2 * h), abs=1e-6)
    assert b.acc == pytest.approx((c.vel - a.vel) / (2 * h), abs=1e-5)
    if b.speed > 1e-3:
        dh = math.remainder(c.heading - a.heading, 2 * math.pi) / (2 * h)
        assert b.heading_rate == pytest.approx(dh, abs=1e-4)


def test_paper_reference_hand_values():
    s = reference_spec.from_spec('paper').sample(2.0)
    assert s.pos == pytest.approx([2.0, math.sin(1.0) + 2.0])
    assert s.vel == pytest.approx([1.0, 0.5 * math.cos(1.0) + 0.5])


@pytest.mark.parametrize('name', ['reference.type', 'disturbance.type', 'controller.type'])
def test_every_choice_offered_builds_something_that_works(name):
    """What a parameter offers, the factory builds, and the object answers in numbers."""
    from btsmc_ros.core import factory
    from btsmc_ros.core.params import load_preset, SPECS
    for choice in SPECS[name].choices:
        extra = ({'reference.waypoints_file': str(ROOT / 'config' / 'waypoints_example.yaml')}
                 if choice == 'path' else {})
        p = load_preset('diff_drive_robot', {name: choice, **extra})
        if name == 'reference.type':
            sample = factory.make_reference(p).sample(1.0)
            assert np.all(np.isfinite(sample.pos)), choice
        elif name == 'disturbance.type':
            assert np.all(np.isfinite(factory.make_disturbance(p).value(40.0))), choice
        else:
            out = factory.make_controller(p).compute(
                np.zeros(3), reference_spec.from_spec('circle').sample(1.0), np.zeros(3), 0.02)
            assert np.isfinite(out.v) and np.isfinite(out.omega), choice
