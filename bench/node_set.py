"""
The whole node set: lockstep speed, several robots, and soak (memory, loop period, deadlines).

Starts `scripts/nodes.sh` (one per robot, each in its own namespace, all in one ROS domain),
samples every node's RSS and CPU from /proc once a second, and reads the recorded bags.

Run: .venv/bin/python bench/node_set.py [--robots N] [--duration S] [--mode lockstep|realtime]
                                         [--one-process | --compare]

--one-process runs each robot's nodes in one process (scripts/nodes.sh --one-process);
--compare runs separate processes, then one process, and prints both side by side with the
largest difference between their recorded odometry.
"""

import argparse
import os
from pathlib import Path
import platform
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
from dds import proc_table, read_bag, ros_env  # noqa: E402, I100


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--robots', type=int, default=1)
    ap.add_argument('--duration', type=float, default=60.0, help='simulated seconds')
    ap.add_argument('--mode', default='lockstep', choices=('lockstep', 'realtime'))
    ap.add_argument('--keep', default=None, help='keep the bags in this folder')
    ap.add_argument('--one-process', action='store_true', help='node_set per robot')
    ap.add_argument('--compare', action='store_true',
                    help='separate processes, then one process, side by side')
    a = ap.parse_args()
    work = Path(a.keep or tempfile.mkdtemp(prefix='btsmc-nodeset-'))
    if not a.compare:
        return run_set(a, work, a.one_process)[0]
    rows = []
    for one in (False, True):
        label = 'one process' if one else 'separate processes'
        print(f'\n## {label}\n')
        rc, wall, running = run_set(a, work / label.replace(' ', '_'), one)
        rows.append((label, wall, rc, running['robot1']))
    odom = [read_bag(work / lbl.replace(' ', '_') / 'robot1' / 'bag')['/robot1/odom']
            for lbl, _, _, _ in rows]
    pos = [np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for _, _, m in o])
           for o in odom]
    n = min(len(p) for p in pos)
    diff = float(np.abs(pos[0][:n] - pos[1][:n]).max()) if n else float('nan')
    print(f'\n## Side by side ({a.robots} robot(s), {a.duration:g} s simulated, {a.mode})\n')
    print('| mode | wall (s, start-up included) | simulated s per wall s | while running '
          '| exit |')
    print('|---|---|---|---|---|')
    for label, wall, rc, run_rate in rows:
        print(f'| {label} | {wall:.1f} | {a.duration / wall:.2f} | {run_rate:.2f} | {rc} |')
    print(f'\nrecorded odometry, one process against separate: max |difference| {diff:.2e} m '
          f'over {n} samples')
    return max(r[2] for r in rows)


def run_set(a, work, one_process):
    """Run the node sets once; print the tables; return (exit status, wall seconds)."""
    env = ros_env()
    runs = {}
    t0 = time.monotonic()
    for i in range(a.robots):
        ns = f'robot{i + 1}'
        runs[ns] = subprocess.Popen(
            ['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--namespace', ns, '--mode', a.mode,
             '--duration', str(a.duration), '--record', str(work / ns / 'bag'), '--logs',
             str(work / ns / 'logs')] + (['--one-process'] if one_process else []),
            env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True)
    samples = []  # (t, {pid: (name, cpu, rss)}) per robot
    while any(p.poll() is None for p in runs.values()):
        snap = {ns: proc_table(p.pid) for ns, p in runs.items()}
        samples.append((time.monotonic() - t0, snap))
        time.sleep(1.0)
    wall = time.monotonic() - t0
    codes = {ns: p.returncode for ns, p in runs.items()}
    print(f'Machine: {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}. {a.robots} robot(s), {a.duration:g} s simulated, '
          f'{a.mode}; wall {wall:.1f} s (start-up included); exit codes {codes}\n')
    print('| robot | node | CPU (s) | CPU / simulated s | RSS after 10 % (MB) | RSS at end (MB) '
          '| growth (MB) |')
    print('|---|---|---|---|---|---|---|')
    for ns in runs:
        series = {}
        for t, snap in samples:
            for pid, (name, cpu, rss) in snap[ns].items():
                series.setdefault(name, []).append((t, cpu, rss))
        for name in sorted(series):
            s = series[name]
            early = s[max(0, len(s) // 10)]
            last = s[-1]
            print(f'| {ns} | {name} | {last[1]:.1f} | {last[1] / a.duration:.3f} | {early[2]:.1f} '
                  f'| {last[2]:.1f} | {last[2] - early[2]:+.1f} |')
    running = {}
    print('\n| robot | odom samples | odom period p50 / p99 / max (ms) | command time-outs '
          '| controller input waits | recorder drops |')
    print('|---|---|---|---|---|---|')
    for ns in runs:
        msgs = read_bag(work / ns / 'bag')
        t = np.array(sorted({m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                             for _, _, m in msgs[f'/{ns}/odom']}))
        d = np.diff(t) * 1e-6
        logs = work / ns / 'logs'
        log = (logs / ('node_set.log' if one_process else 'sim_robot.log')).read_text()
        end = [ln for ln in log.splitlines() if 'command time-outs' in ln]
        timeouts = end[-1].rsplit('(', 1)[-1].split(' ')[0] if end else '?'
        diag = {}
        for _, _, arr in msgs.get('/diagnostics', []):
            for st in arr.status:
                if st.name.startswith(f'/{ns}/controller'):
                    diag = {kv.key: kv.value for kv in st.values}
        meta = yaml.safe_load((work / ns / 'bag' / 'metadata.yaml').read_text())
        custom = meta['rosbag2_bagfile_information'].get('custom_data') or {}
        drops = custom.get('dropped_messages', '?')
        print(f'| {ns} | {t.size} | {np.percentile(d, 50):.2f} / {np.percentile(d, 99):.2f} / '
              f'{d.max():.2f} | {timeouts} | {diag.get("input_waits", "?")} | {drops} |')
        running[ns] = running_rate(log)
    print(f'\nsimulated seconds per wall second: {a.robots * a.duration / wall:.2f} in all '
          f'({a.duration / wall:.2f} per robot, start-up included); while running, from '
          f'sim_robot\'s progress lines: {", ".join(f"{r:.2f}" for r in running.values())}')
    return (0 if all(c == 0 for c in codes.values()) else 1), wall, running


def running_rate(log):
    """Return simulated s per wall s between sim_robot's first and last progress lines."""
    pts = []
    for ln in log.splitlines():
        m = re.search(r'\[(\d+\.\d+)\] \[[\w.]*sim_robot\]: (?:simulated|end of scenario at) '
                      r'(\d+) s', ln)
        if m:
            pts.append((float(m.group(1)), float(m.group(2))))
    if len(pts) < 2 or pts[-1][0] <= pts[0][0]:
        return float('nan')
    return (pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])


if __name__ == '__main__':
    sys.exit(main())
