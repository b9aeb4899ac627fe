"""
The whole node set: lockstep speed, several robots, and soak (memory, loop period, deadlines).

Starts `scripts/nodes.sh` (one per robot, each in its own namespace, all in one ROS domain),
samples every node's RSS and CPU from /proc once a second, and reads the recorded bags.

Run: .venv/bin/python bench/node_set.py [--robots N] [--duration S] [--mode lockstep|realtime]
"""

import argparse
import os
from pathlib import Path
import platform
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
    a = ap.parse_args()
    work = Path(a.keep or tempfile.mkdtemp(prefix='btsmc-nodeset-'))
    env = ros_env()
    runs = {}
    t0 = time.monotonic()
    for i in range(a.robots):
        ns = f'robot{i + 1}'
        runs[ns] = subprocess.Popen(
            ['bash', str(ROOT / 'scripts' / 'nodes.sh'), '--namespace', ns, '--mode', a.mode,
             '--duration', str(a.duration), '--record', str(work / ns / 'bag'), '--logs',
             str(work / ns / 'logs')], env=env, stdout=subprocess.DEVNULL,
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
    print('\n| robot | odom samples | odom period p50 / p99 / max (ms) | command time-outs '
          '| controller input waits | recorder drops |')
    print('|---|---|---|---|---|---|')
    for ns in runs:
        msgs = read_bag(work / ns / 'bag')
        t = np.array(sorted({m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                             for _, _, m in msgs[f'/{ns}/odom']}))
        d = np.diff(t) * 1e-6
        log = (work / ns / 'logs' / 'sim_robot.log').read_text()
        timeouts = log.rsplit('(', 1)[-1].split(' ')[0] if 'command time-outs' in log else '?'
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
    print(f'\nsimulated seconds per wall second: {a.robots * a.duration / wall:.2f} in all '
          f'({a.duration / wall:.2f} per robot)')
    return 0 if all(c == 0 for c in codes.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
