"""
btsmc-bench: the paper's comparison table, reproduced and extended, offline.

Runs the paper scenario for every sensible combination of controller (barrier SMC, ASMC,
a fixed gain, Kanayama), observer (proposed, TLO, none), preset, switching and control
rate, in one run, and prints a Markdown table of the run metrics (docs/method.md,
section 7). ``--json PATH`` writes the same figures (schema in docs/results.md).
"""

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import functools
import itertools
import json
import math
import os
import platform
import sys
import time

from btsmc_ros.core.metrics import jsonable
from btsmc_ros.core.params import load_preset
from btsmc_ros.core.simulation import simulate

CONTROLLERS = ('barrier_smc', 'asmc', 'fixed_gain', 'kanayama')
OBSERVERS = ('proposed', 'tlo', 'none')
PRESETS = ('paper', 'recommended', 'paper_smooth')
SWITCHING = ('sign', 'implicit', 'sat')
RATES = (2000.0, 1000.0, 500.0, 100.0, 50.0)
GAIN_LAW = {'barrier_smc': 'barrier', 'asmc': 'classic', 'fixed_gain': 'fixed'}
# The paper's law with theta_d from the smooth part: run under the paper's sgn switching,
# with every gain law side by side and at the high rates it needs.
SMOOTH_PRESET = 'paper_smooth'
HIGH_RATES = (2000.0, 500.0)


def plan(controllers, observers, presets, switching, rates):
    """
    Return the runs (dicts) that make sense among the requested combinations.

    Barrier SMC: every observer, preset, switching and rate. ASMC: the proposed observer
    (the paper compares controllers, not observers, there). Kanayama: no switching and
    no gain; its observer only estimates (the law ignores f_hat), one preset. The
    paper_smooth preset (theta_d from the smooth part): sgn switching and the proposed
    observer only, with the fixed gain beside the barrier and classic ones; 500 Hz and
    2 kHz are run for it alone.
    """
    runs = []
    for c, o, p, s, r in itertools.product(controllers, observers, presets, switching, rates):
        smooth = p == SMOOTH_PRESET
        if smooth and (s != 'sign' or o != 'proposed' or c == 'kanayama'):
            continue
        if (r in HIGH_RATES or c == 'fixed_gain') and not smooth:
            continue
        if c == 'asmc' and o != 'proposed':
            continue
        if c == 'kanayama' and (o != 'proposed' or p != 'recommended' or s != switching[0]):
            continue
        sw = '-' if c == 'kanayama' else s
        runs.append({'name': f'{c}/{o}/{p}/{sw}/{int(r)}Hz', 'controller': c, 'observer': o,
                     'preset': p, 'switching': sw, 'rate_hz': r})
    return runs


def run_one(run, noise_std=None, duration=None):
    """Simulate one planned run; return its JSON record."""
    over = {'observer.type': run['observer'], 'sim.rate': run['rate_hz']}
    if run['controller'] == 'kanayama':
        over['controller.type'] = 'kanayama'
    else:
        over['switching.mode'] = run['switching']
        over['gain.law'] = GAIN_LAW[run['controller']]
    if noise_std is not None:
        over['sim.odom_noise_std'] = noise_std
    if duration is not None:
        over['sim.duration'] = duration
    t0 = time.perf_counter()
    p = load_preset(run['preset'], over)
    res = simulate(p)
    rec = dict(run)
    rec['theta_d'] = p['control.theta_d']
    rec.update(res.metrics())
    rec['wall_s'] = time.perf_counter() - t0
    rec['samples'] = int(res.t.size)
    return rec


def _num(x, nd=3):
    if x is None:
        return '-'
    if isinstance(x, float) and not math.isfinite(x):
        return 'nan'
    if abs(x) >= 1e4:
        return f'{x:.2e}'
    return f'{x:.{nd}f}'


def _vec(v, nd=3):
    return ', '.join(_num(x, nd) for x in v)


def markdown_table(records):
    """Render the records as a Markdown table."""
    head = ('| run | t_c (s) | max abs e [t_c,30) x, y, th | max abs e [30,60] x, y, th '
            '| recovery (s) | max abs f~ [31,60] f1, f2, f3 | RMS f~ | TV v (m/s/s) '
            '| TV w (rad/s/s) | caps | exits | diverged |')
    lines = [head, '|' + '---|' * 12]
    for r in records:
        lines.append('| ' + ' | '.join([
            r['name'], _num(r['t_c'], 2), _vec(r['max_abs_e_pre'], 4),
            _vec(r['max_abs_e_post'], 4), _num(r['recovery_s'], 2),
            _vec(r['max_abs_f_tilde'], 3), _vec(r['rms_f_tilde'], 3), _num(r['tv_v'], 1),
            _num(r['tv_omega'], 1), str(r['gain_caps']), str(r['barrier_exits']),
            f"at {r['diverged_at_s']:.2f} s" if r['diverged'] else 'no']) + ' |')
    return '\n'.join(lines)


def machine():
    """Describe in one line the machine the table was measured on."""
    return (f'{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}'
            f', {platform.system()} {platform.release()}')


def _pool_map(fn, runs, jobs):
    """
    Run fn over runs on a process pool, showing progress on stderr; keep the order.

    The progress bar (tqdm) is drawn on a terminal only: a CI log or a redirected stderr
    stays quiet. Without tqdm installed there is no bar, nothing else changes.
    """
    records = [None] * len(runs)
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    show = tqdm is not None and sys.stderr.isatty()
    bar = tqdm(total=len(runs), unit='run', file=sys.stderr, leave=False) if show else None
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        futs = {pool.submit(fn, r): i for i, r in enumerate(runs)}
        for fut in as_completed(futs):
            i = futs[fut]
            records[i] = fut.result()
            if bar is not None:
                bar.set_postfix_str(runs[i]['name'], refresh=False)
                bar.update()
    if bar is not None:
        bar.close()
    return records


def identify_main(a, sel, rates):
    """
    btsmc-bench --zoo --identify: identification against the zoo robots' known values.

    Identifies each robot (effect) at each rate and seed from the identify node's
    excitation, then tracks with the preset as shipped (hand-set) and with the file
    btsmc-identify writes (identified), on the feasible references with and without the
    push; prints both tables, writes JSON.
    """
    from . import zoo
    effects = [e for e in sel.get('effects', zoo.IDENTIFY_ROBOTS) if e in zoo.IDENTIFIABLE]
    rates = rates or zoo.RATES
    jobs = [{'effect': e, 'rate_hz': r, 'seed': s, 'name': f'{e}/{int(r)}Hz/seed{s}'}
            for e in effects for r in rates for s in range(a.seeds)]
    t0 = time.perf_counter()
    found = _pool_map(zoo.identify_one, jobs, a.jobs)
    by = {(f['effect'], f['rate_hz'], f['seed']): f.pop('identification') for f in found}
    runs = zoo.plan(effects=effects, rates=rates,
                    references=sel.get('references', zoo.IDENTIFY_REFERENCES),
                    disturbances=sel.get('disturbances', ('none', 'push')),
                    controllers=('real_robot', 'identified'), seeds=tuple(range(a.seeds)))
    for r in runs:
        if r['controller'] == 'identified':
            r['identification'] = by[(r['effect'], r['rate_hz'], r['seed'])]
    records = _pool_map(zoo.run_one, runs, a.jobs)
    for r in records:
        r.pop('identification', None)
    sys.stderr.write(f'done in {time.perf_counter() - t0:.1f} s on {machine()}\n')
    table, met = zoo.markdown_identification(found)
    print(f'Identification on the robot zoo, {len(jobs)} excitations and {len(runs)} tracking '
          f'runs, measured on {machine()}.\n')
    print(table)
    print(f'\nDelay within one sample and lags within 25 % on every first-order robot: '
          f'{"met" if met else "MISSED (rows marked NO)"}\n')
    track, counts = zoo.markdown_identified_tracking(records)
    print('Max error over the last 10 s, worst of the seeds, identified / hand-set:\n')
    print(track)
    for kind, (worse, better, total) in counts.items():
        print(f'\n{kind} cells: the identified file {worse} of {total} more than 10 % worse than '
              f'the hand-set preset, {better} more than 10 % better')
    if a.json:
        doc = {'zoo': {'duration_s': zoo.DURATION, 'window_s': zoo.WINDOW,
                       'excitation_s': zoo.IDENTIFY_DURATION, 'effects': zoo.EFFECT_TEXT,
                       'machine': machine()},
               'identification': [jsonable(f) for f in found],
               'runs': [jsonable(r) for r in records]}
        with open(a.json, 'w') as fh:
            json.dump(doc, fh, indent=1)
    return 0


def zoo_main(a, ap):
    """btsmc-bench --zoo: run the robot zoo, print its tables, write JSON."""
    from . import zoo
    sel = {}
    for name, allowed in (('effects', zoo.ALL_EFFECTS), ('references', zoo.REFERENCES),
                          ('disturbances', zoo.DISTURBANCES)):
        val = getattr(a, name)
        if val:
            sel[name] = _parse_list(val)
            for group, rows in (('stress', zoo.STRESS), ('faults', zoo.FAULTS),
                                ('fast', zoo.FAST), ('plant', zoo.PLANT),
                                ('wheels', zoo.WHEELS)):
                if name == 'effects' and group in sel[name]:
                    sel[name] = tuple(x for x in sel[name] if x != group) + tuple(rows)
            bad = [x for x in sel[name] if x not in allowed]
            if bad:
                ap.error(f'--{name}: {bad} not in {tuple(allowed)}')
    # --controllers and --rates keep the paper table's defaults: those mean "all" here.
    ctl = rates = None
    if a.controllers != ','.join(CONTROLLERS):
        ctl = _parse_list(a.controllers)
        for c in ctl:
            try:
                zoo.column(c)
            except ValueError as exc:
                ap.error(f'--controllers: {exc}')
    if a.rates != ','.join(str(int(r)) for r in RATES):
        rates = _parse_list(a.rates, float)
    if a.identify:
        return identify_main(a, sel, rates)
    window = a.window
    if a.from_json:
        records, measured = _read_zoo_json(a.from_json.split(','), ctl)
        print(f'Robot zoo, {len(records)} runs from {a.from_json}, measured on {measured}.')
    else:
        runs = zoo.plan(rates=rates, controllers=ctl, seeds=tuple(range(a.seeds)),
                        window=window, **sel)
        t0 = time.perf_counter()
        records = _pool_map(zoo.run_one, runs, a.jobs)
        sys.stderr.write(f'done in {time.perf_counter() - t0:.1f} s on {machine()}\n')
        print(f'Robot zoo, {len(runs)} runs, measured on {machine()}.')
    print(zoo.markdown(records))
    print(zoo.markdown_quality(records))
    if window is not None:
        # The targets and the rows beyond the limits are defined on the last 10 s.
        return _write_zoo_json(a, records, window)
    print('\n### Real-robot preset against the strongest baseline, "all" and stress rows\n')
    print('\n'.join(zoo.targets(records, effects=('all', *zoo.STRESS, *zoo.PLANT))))
    progress = zoo.markdown_progress(records)
    if progress:
        print(progress)
        print("\n### Beyond the limits: the preset's contour error against eps\n")
        print('\n'.join(zoo.progress_targets(records)))
    faults = zoo.fault_targets(records)
    if faults:
        print('\n### Under odometry faults: against the fault-free run and the baselines\n')
        print('\n'.join(faults))
    wheels = zoo.markdown_odometry(records)
    if wheels:
        print('\n' + wheels)
    return _write_zoo_json(a, records, window)


def _read_zoo_json(paths, controllers=None):
    """
    Return (records, machines) read from zoo JSON files.

    A later file's run replaces an earlier one of the same name; ``controllers`` (a list,
    or None for all) keeps those columns.
    """
    by_name, machines = {}, []
    for path in paths:
        with open(path) as fh:
            doc = json.load(fh)
        m = doc.get('zoo', {}).get('machine')
        if m and m not in machines:
            machines.append(m)
        for r in doc['runs']:
            by_name[r['name']] = r
    records = [r for r in by_name.values()
               if controllers is None or r['controller'] in controllers]
    return records, '; '.join(machines) or 'unknown'


def zoo_window(text):
    """--window's type: zoo.window_arg, the zoo imported only when the option is given."""
    from . import zoo
    return zoo.window_arg(text)


def _write_zoo_json(a, records, window):
    from . import zoo
    if a.json:
        doc = {'zoo': {'duration_s': zoo.DURATION, 'window_s': zoo.WINDOW,
                       'effects': zoo.EFFECT_TEXT, 'machine': machine()},
               'runs': [jsonable(r) for r in records]}
        if window is not None:
            doc['zoo']['window'] = list(window)
        with open(a.json, 'w') as fh:
            json.dump(doc, fh, indent=1)
    return 0


def _parse_list(text, cast=str):
    return tuple(cast(x) for x in text.split(',') if x)


def main(argv=None):
    """Entry point of btsmc-bench."""
    ap = argparse.ArgumentParser(prog='btsmc-bench', description=__doc__.splitlines()[0])
    ap.add_argument('--controllers', default=','.join(CONTROLLERS),
                    help="laws, comma separated; a zoo column 'real_robot@control.k_p=2;"
                    "control.k_i=0' is a law with those parameters")
    ap.add_argument('--observers', default=','.join(OBSERVERS))
    ap.add_argument('--presets', default=','.join(PRESETS))
    ap.add_argument('--switching', default=','.join(SWITCHING))
    ap.add_argument('--rates', default=','.join(str(int(r)) for r in RATES),
                    help='control rates in Hz, comma separated')
    ap.add_argument('--noise', default=None, metavar='SX,SY,STH',
                    help='odometry noise std (m, m, rad), e.g. 0.001,0.001,0.002')
    ap.add_argument('--duration', type=float, default=None, help='override scenario length (s)')
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--json', default=None, metavar='PATH', help='write the figures as JSON')
    ap.add_argument('--zoo', action='store_true',
                    help='the robot zoo instead (docs/robustness.md): every law on robots '
                    'from the ideal unicycle to a realistic differential drive')
    ap.add_argument('--effects', default=None,
                    help='zoo: rows, comma separated; "stress" adds the harsher all_* rows, '
                    '"faults" the lossy-odometry rows, "fast" the rows faster than the robot, '
                    '"plant" PI servos, friction, gripping tyres, "wheels" odometry from '
                    'wheel encoders')
    ap.add_argument('--references', default=None, help='zoo: references, comma separated')
    ap.add_argument('--seeds', type=int, default=1,
                    help='zoo: odometry-noise seeds per cell (worst and median reported)')
    ap.add_argument('--disturbances', default=None, help='zoo: disturbances, comma separated')
    ap.add_argument('--window', default=None, metavar='START,END', type=zoo_window,
                    help='zoo: take the errors over [START, END) s instead of the last 10 s '
                         '(the push starts at 10 s)')
    ap.add_argument('--from-json', default=None, metavar='A.json,B.json',
                    help='zoo: render the tables of runs written before instead of running; '
                         "a later file's run replaces an earlier one's of the same name; "
                         '--controllers keeps only those columns')
    ap.add_argument('--identify', action='store_true',
                    help="zoo: identify each robot from the identify node's excitation, "
                    'compare with its known delay and lags, and track with the file '
                    'btsmc-identify writes against the hand-set preset')
    a = ap.parse_args(argv)
    if a.zoo:
        return zoo_main(a, ap)
    for name, allowed in (('controllers', CONTROLLERS), ('observers', OBSERVERS),
                          ('presets', None), ('switching', SWITCHING)):
        bad = [x for x in _parse_list(getattr(a, name)) if allowed and x not in allowed]
        if bad:
            ap.error(f'--{name}: {bad} not in {allowed}')
    noise = None
    if a.noise:
        noise = list(_parse_list(a.noise, float))
        if len(noise) != 3:
            ap.error('--noise needs three values: SX,SY,STH')
    runs = plan(_parse_list(a.controllers), _parse_list(a.observers),
                _parse_list(a.presets), _parse_list(a.switching), _parse_list(a.rates, float))
    if not runs:
        ap.error('no run fits the selection')
    t0 = time.perf_counter()
    records = _pool_map(functools.partial(run_one, noise_std=noise, duration=a.duration),
                        runs, a.jobs)
    sys.stderr.write(f'done in {time.perf_counter() - t0:.1f} s on {machine()}\n')
    print(markdown_table(records))
    if a.json:
        doc = {'scenario': {'name': 'paper', 'duration_s': a.duration or 60.0,
                            'disturbance_onset_s': 30.0, 'odom_noise_std': noise,
                            'machine': machine()},
               'runs': [jsonable(r) for r in records]}
        with open(a.json, 'w') as fh:
            json.dump(doc, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
