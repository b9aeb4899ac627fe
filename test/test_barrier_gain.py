"""Adaptive barrier gain: phases, re-entry, barrier values, cap and counters."""

import math

from btsmc_ros.core.barrier_gain import (AdaptiveBarrierGain, BARRIER, ClassicAdaptiveGain,
                                         REACHING)
import pytest


def gain(**kw):
    args = {'adaptation_rate': 1000.0, 'K_a0': 10.0, 'F': 0.05, 'eps': 0.05}
    args.update(kw)
    return AdaptiveBarrierGain(**args)


def test_reaching_phase_integrates_kbar_abs_s():
    g = gain()
    assert g.update(0.5, 0.01) == 10.0  # K_a(0)
    assert g.phase == REACHING
    assert g.update(0.5, 0.01) == pytest.approx(10.0 + 0.01 * 1000.0 * 0.5)
    assert g.update(0.2, 0.01) == pytest.approx(15.0 + 0.01 * 1000.0 * 0.5)
    assert g.update(0.3, 0.01) == pytest.approx(20.0 + 0.01 * 1000.0 * 0.2)


def test_switches_to_barrier_at_half_eps_and_back_at_eps():
    g = gain()
    assert g.update(0.0251, 0.01) == 10.0  # K_a(0); then K_a = 10 + 0.01 * 1000 * 0.0251
    assert g.phase == REACHING
    k_a = 10.251
    assert g.update(0.025, 0.01) == pytest.approx(0.05 / (0.05 - 0.025))
    assert g.phase == BARRIER
    assert g.update(-0.049, 0.01) == pytest.approx(0.05 / 0.001)
    assert g.phase == BARRIER and g.exits == 0
    # |s| reaches eps: back to reaching, K_a continues from its last value.
    assert g.update(0.05, 0.01) == pytest.approx(k_a)
    assert g.phase == REACHING and g.exits == 1


def test_semidefinite_barrier_is_zero_at_zero():
    g = gain(barrier='semidefinite')
    g.update(0.0, 0.01)
    assert g.phase == BARRIER
    assert g.update(0.0, 0.01) == 0.0
    assert g.update(0.02, 0.01) == pytest.approx(0.05 * 0.02 / 0.03)


def test_cap_is_applied_and_counted():
    g = gain(K_max=20.0)
    g.update(0.01, 0.01)  # barrier phase now
    assert g.update(0.0499999, 0.01) == 20.0
    assert g.caps == 1
    g2 = gain(K_max=12.0)
    for _ in range(5):
        k = g2.update(1.0, 0.01)
    assert k == 12.0 and g2.K_a == 12.0 and g2.caps >= 1


def test_reset_restores_initial_state():
    g = gain()
    for s in (1.0, 0.01, 0.06):
        g.update(s, 0.01)
    g.reset()
    assert (g.phase, g.K_a, g.caps, g.exits) == (REACHING, 10.0, 0, 0)


def test_invalid_settings_refused():
    with pytest.raises(ValueError, match='barrier'):
        gain(barrier='linear')
    with pytest.raises(ValueError):
        gain(eps=0.0)


def test_classic_gain_keeps_adapting_for_all_time():
    g = ClassicAdaptiveGain(adaptation_rate=100.0, K_a0=1.0, K_max=math.inf)
    ks = [g.update(0.001, 0.01) for _ in range(3)]
    assert ks == pytest.approx([1.0, 1.001, 1.002])
