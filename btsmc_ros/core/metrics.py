"""
Tracking and estimation metrics (docs/method.md, section 7).

One definition, used by tests, benchmarks and bag reports.

Inputs are time series sampled at the control instants: t (N,) in s, errors e (N, 3)
= [x_e (m), y_e (m), theta_e (rad)], disturbance f and estimate f_hat (N, 3), commands
v (N,) in m/s and omega (N,) in rad/s.
"""

import math

import numpy as np


def _first_time_staying_below(t, err, band, t_from, t_to):
    """First t in [t_from, t_to) after which every |err| < band until t_to; None if never."""
    mask = (t >= t_from) & (t < t_to)
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    bad = np.any(np.abs(err[idx]) >= band, axis=1) | ~np.all(np.isfinite(err[idx]), axis=1)
    if not bad.any():
        return float(t[idx[0]])
    last = np.flatnonzero(bad)[-1]
    if last + 1 >= idx.size:
        return None
    return float(t[idx[last + 1]])


def _max_abs(x, mask):
    if not mask.any():
        return [math.nan] * x.shape[1]
    return [float(v) for v in np.max(np.abs(x[mask]), axis=0)]


def jsonable(x):
    """Return x with every non-finite float replaced by None (JSON has no NaN), recursively."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, list):
        return [jsonable(v) for v in x]
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    return x


def total_variation_rate(t, x):
    """Total variation of x per second: sum |x_k+1 - x_k| / (t_end - t_start)."""
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return float(np.sum(np.abs(np.diff(x))) / (t[-1] - t[0]))


def compute_metrics(t, e, v, omega, f=None, f_hat=None, onset=30.0, eps=0.05,
                    recovery_band=0.05, f_window=(31.0, 60.0), end=None):
    """
    Return the section-6 metrics as a dict of plain floats, lists and None.

    t_c: first time after which |x_e|, |y_e|, |theta_e| < eps stay until ``onset``;
    max_abs_e_pre over [t_c, onset) (over [t_0, onset) when t_c is None),
    max_abs_e_post over [onset, end], over the samples there are (a diverged run stops);
    recovery_s: time after onset until all three errors are < recovery_band and stay;
    max_abs_f_tilde / rms_f_tilde: |f - f_hat| over f_window; tv_v, tv_omega: total
    variation per second of v and omega.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    end = float(t[-1]) if end is None else end
    t_c = _first_time_staying_below(t, e, eps, t[0], onset)
    # Without convergence, report the whole pre-onset window so the failure shows.
    pre = (t >= (t_c if t_c is not None else t[0])) & (t < onset)
    post = (t >= onset) & (t <= end)
    rec = _first_time_staying_below(t, e, recovery_band, onset, math.inf)
    out = {
        't_c': t_c,
        'max_abs_e_pre': _max_abs(e, pre),
        'max_abs_e_post': _max_abs(e, post),
        'recovery_s': None if rec is None else rec - onset,
        'tv_v': total_variation_rate(t, np.asarray(v, dtype=float)),
        'tv_omega': total_variation_rate(t, np.asarray(omega, dtype=float)),
        'max_abs_f_tilde': [math.nan] * 3,
        'rms_f_tilde': [math.nan] * 3,
    }
    if f is not None and f_hat is not None:
        ft = np.asarray(f, dtype=float) - np.asarray(f_hat, dtype=float)
        win = (t >= f_window[0]) & (t <= f_window[1])
        out['max_abs_f_tilde'] = _max_abs(ft, win)
        if win.any():
            out['rms_f_tilde'] = [float(x) for x in np.sqrt(np.mean(ft[win] ** 2, axis=0))]
    return out
