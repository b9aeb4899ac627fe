"""
Recorder throughput: messages per second written, and drops, with every package topic at once.

A bench node publishes all nine of the package's topics at a rate (the messages a node set
sends, with their real types and sizes) for a few seconds; the recorder runs as its own
process. Figures: messages published, written to the bag, lost as the middleware reports
(metadata custom_data), and the recorder's CPU.

Run: .venv/bin/python bench/recorder_speed.py [--seconds 5] [--rates 100,1000]
"""

import argparse
import os
from pathlib import Path
import platform
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
from dds import (cpu_seconds, Procs, read_bag, ros_env, RosClient, VENV,  # noqa: E402, I100
                 wait_for)
import yaml  # noqa: E402, I100


def messages():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry, Path as PathMsg
    from std_msgs.msg import Float64MultiArray
    path = PathMsg(poses=[PoseStamped() for _ in range(601)])
    diag = DiagnosticArray(status=[DiagnosticStatus(values=[KeyValue(key=f'k{i}', value='1')
                                                            for i in range(30)])])
    return {'odom': Odometry(), 'cmd_vel': Twist(), 'reference': Odometry(),
            'disturbance_estimate': TwistStamped(), 'disturbance': TwistStamped(),
            'state_estimate': Odometry(), 'controller_state': Float64MultiArray(
                data=[0.0] * 20), 'reference_path': path, '/diagnostics': diag}


def run_rate(rate, seconds):
    work = Path(tempfile.mkdtemp(prefix='btsmc-rec-'))
    procs = Procs(ros_env(), work / 'logs')
    rec = procs.start('recorder', VENV / 'bin' / 'recorder', '--ros-args', '-p',
                      f'bag.path:={work / "bag"}')
    client = RosClient(procs.env, 'recorder_bench')
    msgs = messages()
    pubs = {t: client.node.create_publisher(type(m), t, 100) for t, m in msgs.items()}
    wait_for(lambda: (client.spin(0.05), all(p.get_subscription_count() for p in
                                             pubs.values()))[1], 30.0)
    client.spin(0.5)
    cpu0 = cpu_seconds(rec.pid)
    sent = 0
    t0 = time.monotonic()
    n = int(rate * seconds)
    for k in range(n):
        due = t0 + k / rate
        while time.monotonic() < due:
            time.sleep(0.0002)
        for t, p in pubs.items():
            if t in ('reference_path', '/diagnostics') and k % int(rate) != 0:
                continue  # these are published once / once a second in a node set
            p.publish(msgs[t])
            sent += 1
    wall = time.monotonic() - t0
    client.spin(1.0)
    cpu = cpu_seconds(rec.pid) - cpu0
    procs.stop(rec)
    client.close()
    procs.stop_all()
    written = sum(len(v) for v in read_bag(work / 'bag').values())
    meta = yaml.safe_load((work / 'bag' / 'metadata.yaml').read_text())
    lost = (meta['rosbag2_bagfile_information'].get('custom_data') or {}).get(
        'dropped_messages', '?')
    return rate, sent, sent / wall, written, lost, 100.0 * cpu / wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=5.0)
    ap.add_argument('--rates', default='100,1000')
    a = ap.parse_args()
    rows = [run_rate(float(r), a.seconds) for r in a.rates.split(',')]
    print(f'Machine: {platform.machine()}, {os.cpu_count()} cores, Python '
          f'{platform.python_version()}; {a.seconds:g} s per rate\n')
    print("written: every message in the bag, the recorder's own /diagnostics included.\n")
    print('| rate (Hz) | published | achieved (msg/s) | written | lost (middleware) '
          '| recorder CPU (% of a core) |')
    print('|---|---|---|---|---|---|')
    for rate, sent, ach, written, lost, cpu in rows:
        print(f'| {rate:g} | {sent} | {ach:,.0f} | {written} | {lost} | {cpu:.0f} |')


if __name__ == '__main__':
    main()
