"""Metrics on hand-made series."""

from btsmc_ros.core.metrics import compute_metrics, total_variation_rate
import numpy as np
import pytest


def series():
    t = np.arange(0, 60.01, 0.01)
    e = np.zeros((t.size, 3))
    e[t < 2.0] = 0.5            # converges at t = 2
    e[(t >= 10) & (t < 10.5), 1] = 0.02   # inside eps: no effect on t_c
    e[(t >= 30) & (t < 30.4), 2] = 0.3    # disturbance transient, recovers at 30.4
    f = np.zeros((t.size, 3))
    f_hat = np.zeros((t.size, 3))
    f[t >= 30, 1] = 1.0
    f_hat[t >= 30, 1] = 0.97
    return t, e, f, f_hat


def test_convergence_recovery_and_windows():
    t, e, f, f_hat = series()
    m = compute_metrics(t, e, np.zeros_like(t), np.zeros_like(t), f, f_hat)
    assert m['t_c'] == pytest.approx(2.0)
    assert m['max_abs_e_pre'] == pytest.approx([0.0, 0.02, 0.0])
    assert m['max_abs_e_post'] == pytest.approx([0.0, 0.0, 0.3])
    assert m['recovery_s'] == pytest.approx(0.4)
    assert m['max_abs_f_tilde'] == pytest.approx([0.0, 0.03, 0.0])
    assert m['rms_f_tilde'] == pytest.approx([0.0, 0.03, 0.0])


def test_never_converging_and_never_recovering_are_none():
    t = np.arange(0, 60.01, 0.01)
    e = np.full((t.size, 3), 0.1)
    m = compute_metrics(t, e, t, t)
    assert m['t_c'] is None and m['recovery_s'] is None
    assert m['max_abs_e_pre'] == pytest.approx([0.1] * 3)


def test_total_variation_rate():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    assert total_variation_rate(t, np.array([0.0, 1.0, -1.0, -1.0])) == pytest.approx(3.0 / 4.0)
