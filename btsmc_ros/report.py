"""
btsmc-report: the run metrics (docs/method.md, section 7) and plots from a recorded bag.

Reads, without DDS, any rosbag2 bag with the package's topics (bags/reader.py: MCAP or sqlite3),
rebuilds the time series on the controller's sample stamps and writes, into --out:
metrics.json, report.md and PNG plots (path against reference; errors with the +-eps
band and the disturbance onset; f against f_hat per channel; v and omega).
"""

import argparse
import json
import math
from pathlib import Path
import sys

import numpy as np

from . import topics
from .bags.reader import BagError, open_bag
from .core.controller import STATE_FIELDS
from .core.metrics import compute_metrics, jsonable
from .core.model import wrap_angle, yaw_from_quaternion
from .core.params import load_preset

NEEDED = ('odom', 'controller_state')
EXPECTED_TYPES = {n: topics.readable_types(n) for n in (
    'odom', 'controller_state', 'disturbance', 'disturbance_estimate', 'reference', 'cmd_vel',
    'diagnostics')}


class BagContentError(ValueError):
    """The bag lacks topics the report needs; the message lists what it has."""


def _stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def _xyzw(q):
    return q.x, q.y, q.z, q.w


def read_series(bag, namespace=''):
    """Return a dict of numpy arrays from the bag's package topics (stamps in ns)."""
    from .bags.writer import typestore
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    want = {f'{ns}/{n}': n for n in ('odom', 'controller_state', 'disturbance',
                                     'disturbance_estimate', 'reference', 'cmd_vel')}
    want['/diagnostics'] = 'diagnostics'  # always absolute
    rows = {n: [] for n in want.values()}
    log_t = {n: [] for n in want.values()}
    rd = open_bag(bag)
    have = sorted(rd.topics)
    missing = [n for n in NEEDED if f'{ns}/{n}' not in have]
    if missing:
        raise BagContentError(f"{bag}: no topic {missing} (the package's topics); it has "
                              f'{have}')
    store = typestore()
    types = {}
    for name in want:
        if name in rd.topics:
            types[name] = rd.topics[name].msgtype
            expect = EXPECTED_TYPES[want[name]]
            if types[name] not in expect:
                raise BagContentError(f'{bag}: topic {name} has type {types[name]}, expected '
                                      f'{" or ".join(expect)}')
    for t, name, raw in rd.messages([n for n in want if n in rd.topics]):
        try:
            msg = store.deserialize_cdr(raw, types[name])
        except Exception as exc:  # noqa: B902 - a damaged message raises anything
            raise BagContentError(f'{bag}: a {types[name]} message on {name} at {t} ns does '
                                  f'not decode ({type(exc).__name__}); the bag is damaged: '
                                  f'try: btsmc-bag check --repair {bag}') from None
        rows[want[name]].append(msg)
        log_t[want[name]].append(t)
    out = {}
    odom = rows['odom']
    out['odom_t'] = np.array([_stamp(m.header) for m in odom], dtype=np.int64)
    out['odom_log_t'] = np.array(log_t['odom'], dtype=np.int64)
    cmds = [getattr(m, 'twist', m) for m in rows['cmd_vel']]
    out['cmd_log_t'] = np.array(log_t['cmd_vel'], dtype=np.int64)
    out['cmd'] = np.array([[m.linear.x, m.angular.z] for m in cmds]).reshape(-1, 2)
    out['odom_q'] = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                               yaw_from_quaternion(*_xyzw(m.pose.pose.orientation))]
                              for m in odom])
    st = np.array([list(m.data) for m in rows['controller_state']])
    out['state'] = {f: st[:, i] for i, f in enumerate(STATE_FIELDS)} if st.size else {}
    for name in ('disturbance', 'disturbance_estimate'):
        msgs = rows[name]
        out[name + '_t'] = np.array([_stamp(m.header) for m in msgs], dtype=np.int64)
        out[name] = np.array([[m.twist.linear.x, m.twist.linear.y, m.twist.angular.z]
                              for m in msgs]).reshape(-1, 3)
    ref = rows['reference']
    out['reference_t'] = np.array([_stamp(m.header) for m in ref], dtype=np.int64)
    out['reference'] = np.array([[m.pose.pose.position.x, m.pose.pose.position.y]
                                 for m in ref]).reshape(-1, 2)
    out['diagnostics'] = {}
    for arr in rows['diagnostics']:
        for s in arr.status:
            if s.name.endswith(topics.CONTROLLER_DIAGNOSTIC):
                out['diagnostics'] = {kv.key: kv.value for kv in s.values}
    return out


def _at(t_ns, src_t, src_v):
    """Values of src at the stamps t_ns: exact stamp, else linear interpolation."""
    if src_v.size == 0:
        return np.full((t_ns.size, src_v.shape[1] if src_v.ndim > 1 else 1), np.nan)
    idx = np.searchsorted(src_t, t_ns)
    idx = np.clip(idx, 0, src_t.size - 1)
    exact = src_t[idx] == t_ns
    if exact.all():
        return src_v[idx]
    cols = [np.interp(t_ns, src_t, src_v[:, j]) for j in range(src_v.shape[1])]
    return np.column_stack(cols)


def trace_from_series(s):
    """Align everything on the controller's sample stamps; return the trace dict."""
    st = s['state']
    t_ns = np.round(st['stamp'] * 1e9).astype(np.int64)
    q = _at(t_ns, s['odom_t'], s['odom_q'])
    t0 = s['odom_t'][0] if s['odom_t'].size else t_ns[0]
    e = np.column_stack([q[:, 0] - st['xd'], q[:, 1] - st['yd'],
                         wrap_angle(q[:, 2] - st['theta_d'])])
    f_hat = np.column_stack([st['f1_hat'], st['f2_hat'], st['f3_hat']])
    f = _at(t_ns, s['disturbance_t'], s['disturbance']) if s['disturbance'].size else None
    return {'t': (t_ns - t0) * 1e-9, 'q': q, 'ref': np.column_stack([st['xd'], st['yd']]),
            'e': e, 'f': f, 'f_hat': f_hat, 'v': st['v'], 'omega': st['omega'],
            'K': np.column_stack([st['K1'], st['K2'], st['K3']])}


def commands_per_sample(s):
    """
    u_k (N, 2) held after each odometry sample k, and the sample stamps (N,).

    From controller_state when the bag has it (the command computed for that stamp), else
    from cmd_vel by arrival: the last command received before the next odometry.
    """
    st = s['state']
    t_ns, idx = np.unique(s['odom_t'], return_index=True)
    q = s['odom_q'][idx]
    if st:
        u_t = np.round(st['stamp'] * 1e9).astype(np.int64)
        u = _at(t_ns, u_t, np.column_stack([st['v'], st['omega']]))
        return t_ns, q, u
    if s['cmd'].size == 0:
        raise BagContentError('re-estimation needs controller_state or cmd_vel in the bag')
    log = s['odom_log_t'][idx]
    nxt = np.append(log[1:], np.iinfo(np.int64).max)
    k = np.searchsorted(s['cmd_log_t'], nxt) - 1
    u = np.where(k[:, None] >= 0, s['cmd'][np.clip(k, 0, None)], 0.0)
    return t_ns, q, u


def reestimate(s, variants, onset):
    """
    Run the learning observer over the recorded odometry and commands.

    variants: {name: parameter dict} (observer.* read through factory.make_observer,
    compensation.* for the command model).
    Returns {name: figures} comparing each estimate
    with the recorded one and, when the bag has it, with the true disturbance over
    [onset + 1, end].
    """
    from .core.factory import make_command_model, make_observer
    from .core.identification import travelled
    t_ns, q, u = commands_per_sample(s)
    t = (t_ns - t_ns[0]) * 1e-9
    rec = _at(t_ns, s['disturbance_estimate_t'], s['disturbance_estimate']) \
        if s['disturbance_estimate'].size else None
    truth = _at(t_ns, s['disturbance_t'], s['disturbance']) if s['disturbance'].size else None
    win = t >= onset + 1.0
    out, series = {}, {}
    for name, p in variants.items():
        # As the controller does: the observer driven by the velocity that acted over each
        # interval, through the same command model (delay and lag, fitted as it fits them
        # with compensation.fit_*), not the command sent.
        obs = make_observer(p)
        model = make_command_model(p)
        f_hat = np.zeros((t_ns.size, 3))
        for k in range(t_ns.size):
            tau = 0.0 if k == 0 else (t_ns[k] - t_ns[k - 1]) * 1e-9
            acted = model.advance(int(t_ns[k]))
            if k > 0:
                model.learn(travelled(q[k - 1], q[k]))
            f_hat[k] = obs.update(q[k], acted, tau)
            model.send(u[k])
        fig = {}
        if rec is not None:
            fig['max_abs_vs_recorded'] = [float(x) for x in np.nanmax(np.abs(f_hat - rec), 0)]
        if truth is not None and win.any():
            ft = truth[win] - f_hat[win]
            fig['max_abs_f_tilde'] = [float(x) for x in np.max(np.abs(ft), axis=0)]
            fig['rms_f_tilde'] = [float(x) for x in np.sqrt(np.mean(ft ** 2, axis=0))]
        out[name] = fig
        series[name] = f_hat
    return out, {'t': t, 'recorded': rec, 'truth': truth, 'estimates': series}


def plot_reestimate(re, out, title, onset):
    """Write reestimate.png: truth, recorded estimate and each re-estimate per channel."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t = re['t']
    for i, unit in enumerate(('m/s', 'm/s', 'rad/s')):
        a = axs[i]
        if re['truth'] is not None:
            a.plot(t, re['truth'][:, i], 'k', lw=1.2, label='true f')
        if re['recorded'] is not None:
            a.plot(t, re['recorded'][:, i], 'C1', lw=1.0, label='recorded f_hat')
        for j, (name, f_hat) in enumerate(re['estimates'].items()):
            a.plot(t, f_hat[:, i], f'C{j + 2}--', lw=0.9, label=f're-estimated: {name}')
        a.axvline(onset, color='C3', ls=':', label='disturbance onset')
        a.set_ylabel(f'f{i + 1} ({unit})')
        a.legend(loc='upper left', fontsize=7)
    axs[-1].set_xlabel('time (s)')
    axs[0].set_title(f'{title}: learning observer re-run over the recorded odometry')
    return _save(fig, Path(out) / 'reestimate.png')


def bag_metrics(tr, onset, eps, end=None):
    """Section-6 metrics of a trace."""
    m = compute_metrics(tr['t'], tr['e'], tr['v'], tr['omega'], tr['f'], tr['f_hat'],
                        onset=onset, eps=eps, f_window=(onset + 1.0, end or tr['t'][-1]),
                        end=end)
    m['samples'] = int(tr['t'].size)
    m['duration_s'] = float(tr['t'][-1]) if tr['t'].size else 0.0
    return m


def plot(tr, out, title, onset, eps):
    """Write trajectory.png, errors.png, disturbance.png and commands.png into out."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = Path(out)
    t = tr['t']
    files = []

    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(tr['ref'][:, 0], tr['ref'][:, 1], 'k--', lw=1.2, label='reference')
    ax.plot(tr['q'][:, 0], tr['q'][:, 1], 'C0', lw=1.0, label='robot (odom)')
    ax.plot(tr['q'][0, 0], tr['q'][0, 1], 'C0o', label='start')
    k = np.searchsorted(t, onset)
    if k < t.size:
        ax.plot(tr['q'][k, 0], tr['q'][k, 1], 'C3x', ms=9, label=f'disturbance onset {onset:g} s')
    ax.set(xlabel='x (m)', ylabel='y (m)', title=f'{title}: path')
    ax.axis('equal')
    ax.legend()
    files.append(_save(fig, out / 'trajectory.png'))

    # Left the whole run on limits that leave the start-up transient out; right the few
    # seconds around the disturbance onset, where the transient is a vertical line on 60 s.
    fig, axs = plt.subplots(3, 2, figsize=(11, 7), sharex='col',
                            gridspec_kw={'width_ratios': (3, 2)})
    near = (t >= onset - 1.0) & (t <= onset + 4.0)
    for i, (lab, unit) in enumerate((('x_e', 'm'), ('y_e', 'm'), ('theta_e', 'rad'))):
        for j, a in enumerate(axs[i]):
            sel = slice(None) if j == 0 else near
            a.plot(t[sel], tr['e'][sel, i], 'C0', lw=0.8, label=lab)
            a.axhspan(-eps, eps, color='C2', alpha=0.15, label=f'+-eps = {eps:g}')
            a.axvline(onset, color='C3', ls=':', label='disturbance onset')
            a.set_ylim(-_robust_limit(t, tr['e'][:, i], 4 * eps),
                       _robust_limit(t, tr['e'][:, i], 4 * eps))
        axs[i, 0].set_ylabel(f'{lab} ({unit})')
        axs[i, 0].legend(loc='upper right', fontsize=7)
    for a in axs[-1]:
        a.set_xlabel('time (s)')
    axs[0, 0].set_title(f'{title}: tracking errors (start-up off the scale)')
    axs[0, 1].set_title('around the disturbance onset')
    files.append(_save(fig, out / 'errors.png'))

    if tr['f'] is not None:
        fig, axs = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, unit in enumerate(('m/s', 'm/s', 'rad/s')):
            axs[i].plot(t, tr['f'][:, i], 'k', lw=1.2, label=f'f{i + 1} (true)')
            axs[i].plot(t, tr['f_hat'][:, i], 'C1--', lw=1.0, label=f'f{i + 1}_hat')
            axs[i].axvline(onset, color='C3', ls=':', label='disturbance onset')
            axs[i].set_ylabel(f'f{i + 1} ({unit})')
            axs[i].legend(loc='upper left', fontsize=7)
        axs[-1].set_xlabel('time (s)')
        axs[0].set_title(f'{title}: disturbance and its estimate')
        files.append(_save(fig, out / 'disturbance.png'))

    fig, axs = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for a, key, unit, color in ((axs[0], 'v', 'm/s', 'C0'), (axs[1], 'omega', 'rad/s', 'C1')):
        x = np.asarray(tr[key], dtype=float)
        a.plot(t, x, color, lw=0.8, label=key)
        lim = _robust_limit(t, x, 0.1)
        a.set_ylim(-lim, lim)
        peak = float(np.nanmax(np.abs(x))) if x.size else 0.0
        if peak > lim:
            a.text(0.01, 0.04, f'peak |{key}| {peak:.3g} {unit} (transients) off the scale',
                   transform=a.transAxes, fontsize=7)
        a.set_ylabel(f'{key} ({unit})')
        a.axvline(onset, color='C3', ls=':', label='disturbance onset')
        a.legend(loc='upper right', fontsize=7)
    axs[-1].set_xlabel('time (s)')
    axs[0].set_title(f'{title}: commands (cmd_vel)')
    files.append(_save(fig, out / 'commands.png'))
    return files


def _robust_limit(t, x, floor, settle=2.0):
    """
    Return a y limit for x(t) that a few samples of transient do not set.

    1.5 times the 99th percentile of |x| after the first settle s (the start-up spike and
    a step at the disturbance onset are a handful of samples), and at least floor.
    """
    x = np.asarray(x, dtype=float)
    later = x[t >= min(settle, t[-1])] if t.size else x
    later = np.abs(later[np.isfinite(later)])
    return max(floor, 1.5 * float(np.percentile(later, 99))) if later.size else floor


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def _fmt(v):
    if v is None:
        return '-'
    if isinstance(v, list):
        return ', '.join(_fmt(x) for x in v)
    if isinstance(v, float):
        return 'nan' if not math.isfinite(v) else f'{v:.4g}'
    return str(v)


def markdown(m, title, files):
    """Render report.md."""
    lines = [f'# {title}', '', '| metric | value |', '|---|---|']
    lines += [f'| {k} | {_fmt(v)} |' for k, v in m.items()]
    lines += [''] + [f'![{Path(f).stem}]({Path(f).name})' for f in files]
    return '\n'.join(lines) + '\n'


def report(bag, out, preset='recommended', namespace='', title=None, variants=None):
    """
    Compute metrics and plots for a bag; return the metrics dict.

    variants: {name: parameter dict} of observers to re-run over the recorded
    odometry (``--reestimate``), or None.
    """
    p = load_preset(preset)
    onset, eps = p['disturbance.start'], p['gain.eps']
    series = read_series(bag, namespace)
    if not series['state']:
        raise BagContentError(f'bag {bag} has no messages on controller_state')
    tr = trace_from_series(series)
    m = bag_metrics(tr, onset, eps)
    diag = series['diagnostics']
    for k in ('gain_caps', 'barrier_exits', 'velocity_clips', 'input_waits', 'timeouts'):
        if k in diag:
            m[k] = int(diag[k])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    title = title or f'{Path(bag).name} ({Path(str(preset)).stem} preset)'
    files = plot(tr, out, title, onset, eps)
    if variants:
        figs, re = reestimate(series, variants, onset)
        m['reestimate'] = figs
        files.append(plot_reestimate(re, out, title, onset))
    (out / 'metrics.json').write_text(json.dumps(jsonable(m), indent=1))
    (out / 'report.md').write_text(markdown(m, title, files))
    return m


def main(argv=None):
    """Entry point of btsmc-report."""
    ap = argparse.ArgumentParser(prog='btsmc-report', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', help='rosbag2 folder')
    ap.add_argument('--out', default=None, help='output folder (default: BAG/../report)')
    ap.add_argument('--preset', default='recommended',
                    help='preset (or params file) giving the onset and eps')
    ap.add_argument('--namespace', default='', help='robot namespace of the topics')
    ap.add_argument('--reestimate', action='store_true',
                    help="re-run the learning observer (the preset's gains and TLO) over the "
                    'recorded odometry and commands, and compare')
    ap.add_argument('--gains', action='append', default=[], metavar='NAME=L,K2,K3,k1',
                    help='also re-estimate with these gains (repeatable)')
    a = ap.parse_args(argv)
    out = a.out or str(Path(a.bag).resolve().parent / 'report')
    variants = None
    if a.reestimate or a.gains:
        variants = {name: load_preset(a.preset, {'observer.type': name})
                    for name in ('proposed', 'tlo')}
        for g in a.gains:
            name, _, vals = g.partition('=')
            try:
                gl, g2, g3, gk = (float(x) for x in vals.split(','))
                variants[name] = load_preset(a.preset, {
                    'observer.type': 'proposed', 'observer.L': [gl] * 3,
                    'observer.K2': [g2] * 3, 'observer.K3': [g3] * 3, 'observer.k1': gk})
            except ValueError as exc:  # ParameterError too: its name and range
                ap.error(f'--gains {g!r}: expected NAME=L,K2,K3,k1 ({exc})')
    try:
        m = report(a.bag, out, a.preset, a.namespace, variants=variants)
    except (BagContentError, BagError, FileNotFoundError) as exc:
        sys.stderr.write(f'btsmc-report: {exc}\n')
        return 2
    for k, v in m.items():
        if k == 'reestimate':
            for name, figs in v.items():
                for fk, fv in figs.items():
                    print(f'{"re-est " + name:>16}: {fk} {_fmt(fv)}')
            continue
        print(f'{k:>16}: {_fmt(v)}')
    print(f'written: {out}/metrics.json, report.md, *.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
