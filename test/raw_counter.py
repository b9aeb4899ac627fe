"""
Collect the messages arriving on topics, as bytes; write {topic: [hex of each]} as JSON.

Run by test_rosbag2_bags.py: ``python raw_counter.py OUT.json TOPIC=TYPE ...``; it stops on
SIGINT and writes what it received.
"""

import json
import sys

from btsmc_ros.nodes.recorder import message_class
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def main():
    """Subscribe to every TOPIC=TYPE argument; write what arrived on exit."""
    out, pairs = sys.argv[1], [a.split('=', 1) for a in sys.argv[2:]]
    rclpy.init()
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
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    with open(out, 'w') as fh:
        json.dump(got, fh)


if __name__ == '__main__':
    main()
