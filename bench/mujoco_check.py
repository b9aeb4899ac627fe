"""
Cross-check on a physics engine: the real-robot preset beside the Kanayama baselines.

The plant is a MuJoCo differential drive (bench/mujoco_robot.py), one the zoo's own
equations did not write, on robots the preset was not tuned for.

Each row is the zoo's 'all' robot (1 sample of delay, 2 mm noise, 5 N m wheels, 3 %
calibration error, the controller limits) in the engine, with one thing changed; each cell
is the worst (median) over the seeds of the max position error of the true pose against
the reference over the last 10 s, mm, as in btsmc-bench --zoo. The push is 40 N sideways
from 10 s with the left tyre wet from then on.

Run: .venv/bin/pip install mujoco; .venv/bin/python bench/mujoco_check.py [--seeds 3]
     [--rows spec,servo130] [--json FILE]  (prints a Markdown table)
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import os
import platform
import sys
import time

sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parent))
from btsmc_ros import zoo  # noqa: E402, I100

# name: (zoo effect, parameter overrides for the run, what it is)
ROWS = {
    'spec': ('all', {'robot.servo_time_constant': 0.063}, '63 ms P servos'),
    'servo40': ('all', {'robot.servo_time_constant': 0.04}, '40 ms P servos'),
    'servo130': ('all', {'robot.servo_time_constant': 0.132}, '132 ms P servos'),
    'servo250': ('all', {'robot.servo_time_constant': 0.25}, '250 ms P servos'),
    'servo300': ('all', {'robot.servo_time_constant': 0.3}, '300 ms P servos'),
    'pi': ('all', {'robot.servo_time_constant': 0.063, 'robot.servo_integral': 0.1},
           '63 ms PI servos (integral time 0.1 s)'),
    'pi_servo150': ('all', {'robot.servo_time_constant': 0.15, 'robot.servo_integral': 0.3},
                    '150 ms PI servos (integral time 0.3 s)'),
    'pi_servo250': ('all', {'robot.servo_time_constant': 0.25, 'robot.servo_integral': 0.5},
                    '250 ms PI servos (integral time 0.5 s)'),
    'pi_servo250i': ('all', {'robot.servo_time_constant': 0.25, 'robot.servo_integral': 0.25},
                     '250 ms PI servos (integral time 0.25 s: underdamped)'),
    'delay3': ('all', {'robot.servo_time_constant': 0.063, 'robot.delay': 3},
               '3 samples of command delay'),
    'delay8': ('all', {'robot.servo_time_constant': 0.063, 'robot.delay': 8},
               '8 samples (160 ms) of command delay'),
    'noise5mm': ('all', {'robot.servo_time_constant': 0.063,
                         'sim.odom_noise_std': [0.005, 0.005, 0.005]}, '5 mm, 5 mrad noise'),
    'push_x': ('all', {'robot.servo_time_constant': 0.063}, 'the push along +x'),
    'lossy': ('all_lossy', {'robot.servo_time_constant': 0.063},
              "odometry faults of the zoo's all_lossy row"),
    'reset': ('all_reset', {'robot.servo_time_constant': 0.063},
              'odometry restarting at zero at 35 s'),
    'fast': ('all_fast', {'robot.servo_time_constant': 0.063},
             'v_max 0.25 m/s under references 1.75x as fast (circle 0.35 m/s)'),
    'wheels': ('all_wheels', {'robot.servo_time_constant': 0.063},
               'odometry from 4096-count wheel encoders (no pose noise), calibrated'),
    'wheels130': ('all_wheels', {'robot.servo_time_constant': 0.132},
                  "'wheels' with 132 ms P servos"),
}
# Wheel-encoder odometry is judged in its own section (docs/robustness.md "Odometry from
# the wheels"): asked for by name, not in the default rows.
DEFAULT_ROWS = tuple(r for r in ROWS if not r.startswith('wheels'))
PUSH = {'push.force': [0.0, 40.0, 0.0]}
CONTROLLERS = ('real_robot', 'kanayama_i', 'kanayama')
REFERENCES = ('circle', 'lemniscate', 'path')


def make_robot(p):
    from mujoco_robot import MujocoDiffDrive
    push = p['push.force'] if p['disturbance.type'] == 'none' and any(p['push.force']) \
        else [0.0, 0.0, 0.0]
    return MujocoDiffDrive(
        p['sim.initial_pose'], wheel_radius=p['robot.wheel_radius'], track=p['robot.track'],
        radius_error=p['robot.radius_error'], track_error=p['robot.track_error'],
        servo_time_constant=p['robot.servo_time_constant'],
        servo_integral=p['robot.servo_integral'], torque_max=p['robot.torque_max'],
        push=push, push_start=p['push.start'] if any(push) else float('inf'),
        delay=p['robot.delay'])


def one(job):
    row, run = job
    over = dict(ROWS[row][1])
    if run['disturbance'] == 'push':
        over.update(PUSH)
        if row == 'push_x':
            over['push.force'] = [40.0, 0.0, 0.0]
    rec = zoo.run_one(run, robot=make_robot, overrides=over)
    rec['effect'] = row  # the table's row, not the zoo effect it starts from
    return rec


# Rows whose robot differs (faults and the push's direction do not change the robot).
IDENTIFY_ROWS = ('spec', 'servo40', 'servo130', 'servo250', 'servo300', 'pi', 'pi_servo150',
                 'pi_servo250', 'pi_servo250i', 'delay3', 'delay8', 'noise5mm')


def identify_row(job):
    """Identify a row's engine robot from the identify node's excitation (no push)."""
    from btsmc_ros.core.excitation import Excitation
    from btsmc_ros.core.identification import identify
    from btsmc_ros.core.simulation import simulate_excitation
    row, seed = job
    p = zoo.excitation_params(ROWS[row][0], 50.0, seed)
    p.update(ROWS[row][1])
    ex = Excitation(zoo.IDENTIFY_DURATION, p['limits.v_max'], p['limits.omega_max'])
    return identify(simulate_excitation(p, ex, robot=make_robot(p)))


def identify_main(rows, seeds, jobs, references):
    """
    Identify each row's robot in the engine, then track with the preset and with its file.

    The check a user makes on a robot of their own: the identified file layered on the
    preset must track at least as well as the preset as shipped (hand-set).
    """
    rows = [r for r in rows if r in IDENTIFY_ROWS]
    t0 = time.perf_counter()
    keys = [(r, s) for r in rows for s in range(seeds)]
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        found = dict(zip(keys, pool.map(identify_row, keys)))
        runs = plan(rows, seeds, ('real_robot', 'identified'), references)
        for row, run in runs:
            if run['controller'] == 'identified':
                run['identification'] = found[(row, run['seed'])]
        records = list(pool.map(one, runs, chunksize=2))
    for r in records:
        r.pop('identification', None)
    wall = time.perf_counter() - t0
    print(f'MuJoCo differential drive, identified: {len(keys)} excitations, {len(runs)} '
          f'runs, {wall:.0f} s on {platform.machine()} ({os.cpu_count()} cores), Python '
          f'{platform.python_version()}\n')
    print('| robot | delay ms | v lag ms | omega lag ms | R^2 v / omega | warnings |')
    print('|---|---|---|---|---|---|')
    for row in rows:
        ids = [found[(row, s)] for s in range(seeds)]

        def span(vals):
            lo, hi = min(vals), max(vals)
            return f'{lo:.0f}' if hi - lo < 0.5 else f'{lo:.0f}-{hi:.0f}'
        warn = sum(len(i.warnings) for i in ids)
        print(f'| {row} | {span([1e3 * i.delay for i in ids])} | '
              f'{span([1e3 * i.v.lag for i in ids])} | {span([1e3 * i.omega.lag for i in ids])} | '
              f'{min(i.v.r2 for i in ids):.3f} / {min(i.omega.r2 for i in ids):.3f} | {warn} |')
    print()
    print(table(records, rows, ('identified', 'real_robot'), references))
    by = zoo.aggregate(records)
    worse = [(row, ref, dist) for row in rows for ref in references for dist in ('push', 'none')
             if by[(row, 50.0, ref, dist, 'identified')]['worst_m'] >
             1.1 * by[(row, 50.0, ref, dist, 'real_robot')]['worst_m']]
    print(f'\nidentified more than 10 % worse than hand-set on {len(worse)} of '
          f'{len(rows) * len(references) * 2} cells' + (f': {worse}' if worse else ''))
    return records


def plan(rows, seeds, controllers=CONTROLLERS, references=REFERENCES, window=None):
    jobs = []
    for row in rows:
        for ref in references:
            for dist in ('push', 'none'):
                for ctl in controllers:
                    for seed in range(seeds):
                        jobs.append((row, {'effect': ROWS[row][0], 'rate_hz': 50.0,
                                           'reference': ref, 'disturbance': dist,
                                           'controller': ctl, 'seed': seed}))
                        if window:
                            jobs[-1][1]['window_s'] = list(window)
    return jobs


def table(records, rows, controllers=CONTROLLERS, references=REFERENCES):
    """Render one line per row, reference and disturbance; first column against the rest."""
    by = zoo.aggregate(records)
    out = ['| robot | reference | disturbance | ' + ' | '.join(controllers) +
           ' | first / strongest other |', '|' + '---|' * (len(controllers) + 4)]
    for row in rows:
        for ref in references:
            for dist in ('push', 'none'):
                cells = [by.get((row, 50.0, ref, dist, c)) for c in controllers]
                base = [a['worst_m'] for a in cells[1:] if a and not a['diverged']]
                ratio = '-'
                if cells[0] and not cells[0]['diverged'] and base:
                    ratio = f"{cells[0]['worst_m'] / min(base):.2f}"
                out.append(f'| {row} | {ref} | {dist} | ' +
                           ' | '.join(zoo._cell(a) for a in cells) + f' | {ratio} |')
    return '\n'.join(out)


def targets(records, rows, controllers=CONTROLLERS, references=REFERENCES):
    """
    Count the rows within 0.5x (push) / 1.0x (calm) of the strongest other column.

    Rows beyond the limits (zoo.beyond_limits) are left to the contour-error check.
    """
    if len(controllers) < 2:
        return '(one column: nothing to compare it with)'
    by = zoo.aggregate(records)
    beyond = set(zoo.beyond_limits(records))
    lines = []
    for kind, refs in (('circle and lemniscate', ('circle', 'lemniscate')), ('path', ('path',))):
        for dist, bound in (('push', 0.5), ('none', 1.0)):
            met, total = [], 0
            for row in rows:
                for ref in refs:
                    if ref not in references or (row, 50.0, ref, dist) in beyond:
                        continue
                    cells = [by.get((row, 50.0, ref, dist, c)) for c in controllers]
                    if not cells[0] or any(a is None or a['diverged'] for a in cells):
                        continue
                    total += 1
                    ratio = cells[0]['worst_m'] / min(a['worst_m'] for a in cells[1:])
                    if ratio <= bound:
                        met.append(f'{row}/{ref}')
            if total:
                lines.append(f'- {kind}, {"pushed" if dist == "push" else "calm"}: within '
                             f'{bound:g}x on {len(met)} of {total} rows')
    n = sum(1 for c in beyond if c[0] in rows and c[2] in references)
    if n:
        lines.append(f'- beyond the limits, judged by the contour error (below): {n} rows')
    return '\n'.join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=int, default=3)
    ap.add_argument('--rows', default=','.join(DEFAULT_ROWS))
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    ap.add_argument('--controllers', default=','.join(CONTROLLERS),
                    help='zoo columns, the first compared with the others; a column '
                    "'kanayama_i@kanayama.k_i=4;kanayama.bandwidth=3' sets parameters")
    ap.add_argument('--references', default=','.join(REFERENCES))
    ap.add_argument('--json', help='write the run records to this file')
    ap.add_argument('--from-json', help='render the tables of records written before '
                    '(A.json,B.json: their records together)')
    ap.add_argument('--identify', action='store_true',
                    help="identify each row's robot, then track with the preset and its file")
    ap.add_argument('--window', default=None, metavar='START,END', type=zoo.window_arg,
                    help='take the errors over [START, END) s instead of the last 10 s '
                         '(the push starts at 10 s)')
    a = ap.parse_args(argv)
    window = a.window
    rows = [r for r in a.rows.split(',') if r]
    bad = [r for r in rows if r not in ROWS]
    if bad:
        ap.error(f'unknown rows {bad}; known: {", ".join(ROWS)}')
    ctls = [c.replace(';', ',') for c in a.controllers.split(',') if c]
    refs = [r for r in a.references.split(',') if r]
    if a.identify:
        records = identify_main(rows, a.seeds, a.jobs, refs)
        if a.json:
            with open(a.json, 'w') as f:
                json.dump(records, f, indent=1)
        return
    if a.from_json:
        records = []
        for path in a.from_json.split(','):
            with open(path) as f:
                records += json.load(f)
        print(f'MuJoCo differential drive, {len(records)} runs from {a.from_json}')
    else:
        jobs = plan(rows, a.seeds, ctls, refs, window)
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
            records = list(pool.map(one, jobs, chunksize=2))
        wall = time.perf_counter() - t0
        if a.json:  # before anything is rendered: the runs are kept whatever follows
            with open(a.json, 'w') as f:
                json.dump(records, f, indent=1)
        print(f'MuJoCo differential drive, {len(jobs)} runs, {a.seeds} seeds, {wall:.0f} s on '
              f'{platform.machine()} ({os.cpu_count()} cores), Python '
              f'{platform.python_version()}')
    print()
    for row in rows:
        print(f'- {row}: {ROWS[row][2]}')
    print('\nworst (median) over the seeds of the max position error over '
          f'{zoo.window_text(records)}, mm\n')
    print(table(records, rows, ctls, refs))
    print()
    # The targets and the rows beyond the limits are the last 10 s's.
    if not any(r.get('window_s') for r in records):
        print(f'{ctls[0]} against the strongest of the other columns, worst of the seeds:')
        print(targets(records, rows, ctls, refs))
        beyond = zoo.markdown_progress(records)
        if beyond:  # rows no law on the clock tracks: judged by the distance from the curve
            print(beyond)
            print()
            print('\n'.join(zoo.progress_targets(records)))
        wheels = zoo.markdown_odometry(records)
        if wheels:
            print()
            print(wheels)


if __name__ == '__main__':
    main()
