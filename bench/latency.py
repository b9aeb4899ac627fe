"""
odom -> cmd_vel latency of the controller node through DDS, and its CPU.

A bench node publishes odometry at a fixed rate (wall-clock stamps); the controller
(internal observer and reference, TwistStamped commands stamped with the odometry stamp
they answer) runs as its own process; latency is receive time minus send time, matched by
stamp. CPU: the controller process's user+system time over the run, as % of one core.

Run: .venv/bin/python bench/latency.py [--seconds 5] [--rates 100,1000,2000,5000]
"""

import argparse
import math
import os
from pathlib import Path
import platform
import sys
import threading
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
from dds import cpu_seconds, Procs, ros_env, RosClient, VENV, wait_for  # noqa: E402, I100


def run_rate(rate, seconds, logdir):
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    procs = Procs(ros_env(), logdir)
    ctl = procs.start('controller', VENV / 'bin' / 'controller', '--ros-args', '--params-file',
                      ROOT / 'config' / 'recommended.yaml', '-p', 'cmd_vel_stamped:=true',
                      '-p', f'expected_rate:={rate}', '-p', 'observer.source:=internal',
                      '-p', 'reference.source:=internal')
    client = RosClient(procs.env, 'latency_bench')
    sent, got = {}, {}

    def on_cmd(m):
        got[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = time.monotonic_ns()

    client.node.create_subscription(TwistStamped, 'cmd_vel', on_cmd, 1000)
    diag = {}

    def on_diag(arr):
        for st in arr.status:
            if 'barrier SMC' in st.name:
                diag.update({kv.key: kv.value for kv in st.values})

    from diagnostic_msgs.msg import DiagnosticArray
    client.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    pub = client.node.create_publisher(Odometry, 'odom', 1000)
    wait_for(lambda: (client.spin(0.05), pub.get_subscription_count() > 0)[1], 30.0)
    client.spin(1.0)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            client.ex.spin_once(timeout_sec=0.01)

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    period = 1.0 / rate
    n = int(seconds * rate)
    cpu0 = cpu_seconds(ctl.pid)
    t_start = time.monotonic()
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.orientation.w = 1.0
    for k in range(n):
        due = t_start + k * period
        while True:
            d = due - time.monotonic()
            if d <= 0:
                break
            time.sleep(min(d, 0.0005))
        stamp = time.time_ns()
        msg.header.stamp = Time(sec=stamp // 10**9, nanosec=stamp % 10**9)
        msg.pose.pose.position.x = -2.0 + 1e-3 * k
        msg.pose.pose.position.y = 2.0
        sent[stamp] = time.monotonic_ns()
        pub.publish(msg)
    time.sleep(1.2)  # one more diagnostics period
    wall = time.monotonic() - t_start
    cpu = cpu_seconds(ctl.pid) - cpu0
    stop.set()
    th.join(2.0)
    client.close()
    procs.stop_all()
    lat = np.array([got[s] - t for s, t in sent.items() if s in got]) * 1e-6
    return {'rate': rate, 'sent': n, 'answered': len(lat),
            'p50': float(np.percentile(lat, 50)) if lat.size else math.nan,
            'p99': float(np.percentile(lat, 99)) if lat.size else math.nan,
            'max': float(lat.max()) if lat.size else math.nan,
            'cpu': 100.0 * cpu / wall,
            'node': tuple(float(diag.get(k, 'nan')) * 1e-3 for k in
                          ('step_us_p50', 'step_us_p99', 'step_us_max'))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=5.0)
    ap.add_argument('--rates', default='100,1000,2000,5000')
    a = ap.parse_args()
    rows = [run_rate(float(r), a.seconds, Path('/tmp') / f'btsmc-latency-{r}')
            for r in a.rates.split(',')]
    print(f'Machine: {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}; {a.seconds:g} s per rate; EventsExecutor='
          f'{os.environ.get("BTSMC_EXECUTOR", "events") != "single"}\n')
    print('Round trip: bench publishes odom -> controller -> bench receives cmd_vel. In node: '
          'odometry arrival to cmd_vel sent, measured by the controller (last 2000 steps).\n')
    print('| odom rate (Hz) | answered | round trip p50 / p99 / max (ms) '
          '| in node p50 / p99 / max (ms) | controller CPU (% of a core) | sustained |')
    print('|---|---|---|---|---|---|')
    for r in rows:
        ok = r['answered'] == r['sent']
        n50, n99, nmax = r['node']
        print(f'| {r["rate"]:g} | {r["answered"]}/{r["sent"]} | {r["p50"]:.2f} / {r["p99"]:.2f} / '
              f'{r["max"]:.2f} | {n50:.3f} / {n99:.3f} / {nmax:.3f} | {r["cpu"]:.0f} '
              f'| {"yes" if ok else "no"} |')
    print('\nsustained: every odometry sample answered (no missed samples).')


if __name__ == '__main__':
    main()
