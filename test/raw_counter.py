"""
Collect the messages arriving on topics, as bytes; write {topic: [hex of each]} as JSON.

Run by test_rosbag2_bags.py: ``python raw_counter.py OUT.json TOPIC=TYPE ...``. On SIGINT
it first takes what is still queued (until nothing has come for 0.5 s), then writes what
it received: a loaded machine may leave it behind the replay that has already ended.
"""

import json
import signal
import sys
import time

from btsmc_ros.nodes.msg_types import message_class
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions


def main():
    """Subscribe to every TOPIC=TYPE argument; write what arrived on exit."""
    out, pairs = sys.argv[1], [a.split('=', 1) for a in sys.argv[2:]]
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    node = rclpy.create_node('raw_counter')
    got = {t: [] for t, _ in pairs}
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    # A type not installed here cannot be subscribed to (nor replayed): left out.
    subs = [node.create_subscription(
        message_class(typ, missing_ok=True), topic,
        lambda raw, topic=topic: got[topic].append(raw.hex()),
        qos, raw=True) for topic, typ in pairs if message_class(typ, missing_ok=True)]
    print(f'subscribed to {len(subs)} topics', flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    count = lambda: sum(len(v) for v in got.values())  # noqa: E731
    last, idle = count(), time.monotonic()
    while time.monotonic() - idle < 0.5:
        rclpy.spin_once(node, timeout_sec=0.05)
        if count() != last:
            last, idle = count(), time.monotonic()
    with open(out, 'w') as fh:
        json.dump(got, fh)


if __name__ == '__main__':
    main()
