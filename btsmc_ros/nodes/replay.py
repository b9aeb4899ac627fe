"""
replay: plays a recorded bag back onto its topics, with the recorded timing.

Reads any rosbag2 folder rosbags reads (this package's recorder, rosbags, rosbag2 with
MCAP or the sqlite3 .db3 storage), and publishes each message's serialized bytes as
recorded (no decode, no re-encode), on its topic, with the QoS its publishers offered.
replay.rate scales the timing, replay.loop starts again at the end, replay.topics
filters; remap with the usual `--ros-args -r /odom:=/other`. /clock carries the bag's
time (replay.clock), so downstream nodes run with use_sim_time:=true.

The messages are loaded at start (a bag of this package's size is a few MB) and played
from a thread of their own on the wall clock; the node's executor keeps serving
parameters meanwhile.
"""

from pathlib import Path
import threading
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosgraph_msgs.msg import Clock as ClockMsg

from .common import BtsmcNode, run
from .convert import ns_to_stamp
from .recorder import message_class
from ..core.params import ParameterError


def _qos(offered):
    """Return a QoS that matches every recorded publisher (as ros2 bag play adapts)."""
    rel = all(q.reliability == QosReliability.RELIABLE for q in offered) if offered else True
    tl = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered) if offered else False
    depth = max([q.depth for q in offered] + [10])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if rel
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl
                      else DurabilityPolicy.VOLATILE)


def load_bag(path, topics=None):
    """Return (connections by topic, [(t_ns, topic, raw bytes)] in time order)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        conns = [c for c in rd.connections if not topics or c.topic in topics]
        msgs = [(t, c.topic, bytes(raw)) for c, t, raw in rd.messages(connections=conns)]
        by_topic = {c.topic: c for c in conns}
    return by_topic, msgs


class Replay(BtsmcNode):
    PARAMS = ('replay.bag', 'replay.rate', 'replay.loop', 'replay.topics', 'replay.clock',
              'replay.clock_period', 'replay.start_delay', 'replay.wait_subscribers',
              'replay.wait_timeout', 'replay.exit_at_end')

    def __init__(self):
        super().__init__('replay')
        p = self.p
        if not p['replay.bag']:
            raise ParameterError('parameter replay.bag is required: the bag folder to play')
        if not Path(p['replay.bag']).is_dir():
            raise ParameterError(f'parameter replay.bag={p["replay.bag"]!r}: no such folder')
        wanted = [t for t in p['replay.topics'] if t]
        conns, self.msgs = load_bag(p['replay.bag'], wanted)
        if wanted and set(wanted) - set(conns):
            self.get_logger().warn(f'not in the bag: {sorted(set(wanted) - set(conns))}')
        self.pubs = {}
        for topic, c in conns.items():
            if topic == '/clock' and p['replay.clock']:
                continue  # the bag's time comes from our own /clock
            self.pubs[topic] = self.create_publisher(message_class(c.msgtype), topic,
                                                     _qos(c.ext.offered_qos_profiles))
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) if p['replay.clock'] \
            else None
        self.sent = 0
        self.loops = 0
        self.done = False
        self.stop = threading.Event()
        self.get_logger().info(f'replaying {len(self.msgs)} messages on {len(self.pubs)} topics '
                               f'from {p["replay.bag"]} at x{p["replay.rate"]:g}')
        self.thread = threading.Thread(target=self._play, daemon=True)
        self.thread.start()

    def on_parameters_changed(self, names):
        raise ValueError('replay parameters are read at start-up only')

    def _play(self):
        p = self.p
        if self.stop.wait(p['replay.start_delay']):
            return
        # Matched counts at the publishers themselves: exact, unlike the graph's view.
        need = p['replay.wait_subscribers']
        end = time.monotonic() + p['replay.wait_timeout']
        while need and any(pub.get_subscription_count() < need for pub in self.pubs.values()):
            if time.monotonic() > end:
                self.get_logger().warn(f'playing before every topic has {need} subscribers')
                break
            if self.stop.wait(0.05):
                return
        while not self.stop.is_set():
            self._play_once()
            self.loops += 1
            if not p['replay.loop']:
                break
        self.get_logger().info(f'replay finished: {self.sent} messages, {self.loops} pass(es)')
        if p['replay.exit_at_end'] and not p['replay.loop']:
            self.done = True

    def _play_once(self):
        if not self.msgs:
            return
        rate = self.p['replay.rate']
        clock_step = int(self.p['replay.clock_period'] * 1e9)
        t0_bag = self.msgs[0][0]
        t0_wall = time.monotonic()
        last_clock = None
        for t, topic, raw in self.msgs:
            if self.clock_pub is not None:
                # /clock ticks every clock_period of bag time, and at each message's time.
                if last_clock is not None:
                    nxt = last_clock + clock_step
                    while nxt < t:
                        if self._sleep_until(t0_wall + (nxt - t0_bag) * 1e-9 / rate):
                            return
                        self.clock_pub.publish(ClockMsg(clock=ns_to_stamp(nxt)))
                        last_clock, nxt = nxt, nxt + clock_step
                if last_clock is None or t > last_clock:
                    if self._sleep_until(t0_wall + (t - t0_bag) * 1e-9 / rate):
                        return
                    self.clock_pub.publish(ClockMsg(clock=ns_to_stamp(t)))
                    last_clock = t
            if self._sleep_until(t0_wall + (t - t0_bag) * 1e-9 / rate):
                return
            pub = self.pubs.get(topic)
            if pub is not None:
                pub.publish(raw)
                self.sent += 1

    def _sleep_until(self, wall):
        """Sleep until monotonic time ``wall``; return True when asked to stop."""
        dt = wall - time.monotonic()
        return self.stop.wait(dt) if dt > 0 else self.stop.is_set()

    def on_shutdown(self):
        self.stop.set()
        self.thread.join(timeout=2.0)


def main(args=None):
    """Run the replay node."""
    return run(Replay, args)


if __name__ == '__main__':
    raise SystemExit(main())
