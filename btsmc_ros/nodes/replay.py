"""
replay: plays a recorded bag back onto its topics, with the recorded timing.

Reads any rosbag2 bag (this package's recorder, rosbags, ``ros2 bag record`` with MCAP or
sqlite3, metadata versions 4 to 9, split files, or one bare .mcap/.db3 file; see
bags/reader.py) and publishes each message's serialized bytes as recorded (no decode, no
re-encode), on its topic, with the QoS its publishers offered. A topic whose message
package is not installed here is named in a warning and left out; service-event topics
are left out unless replay.service_events is true (as ``ros2 bag play`` does).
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
from rosgraph_msgs.msg import Clock as ClockMsg

from .common import BtsmcNode, run
from .convert import ns_to_stamp
from .msg_types import message_class
from ..bags.reader import BagError, open_bag
from ..core.params import ParameterError


def _qos(offered):
    """
    Return a QoS that matches every recorded publisher (as ros2 bag play adapts).

    Reliable topics keep all samples: a bag replays in bursts (a split bag's messages can
    be microseconds apart), and a keep-last queue would drop what a reader has not yet
    acknowledged.
    """
    rel = all(q.get('reliability') != 'best_effort' for q in offered)
    tl = bool(offered) and all(q.get('durability') == 'transient_local' for q in offered)
    depth = max([q.get('depth', 0) for q in offered if isinstance(q.get('depth'), int)] + [10])
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if rel else HistoryPolicy.KEEP_LAST,
                      depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if rel
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl
                      else DurabilityPolicy.VOLATILE)


def load_bag(path, topics=None):
    """Return (Topic by name, [(t_ns, topic, raw bytes)] in time order); BagError if unreadable."""
    bag = open_bag(path)
    chosen = {n: t for n, t in bag.topics.items() if not topics or n in topics}
    return chosen, list(bag.messages(chosen))


class Replay(BtsmcNode):
    PARAMS = ('replay.bag', 'replay.rate', 'replay.loop', 'replay.topics', 'replay.clock',
              'replay.service_events',
              'replay.clock_period', 'replay.start_delay', 'replay.wait_subscribers',
              'replay.wait_timeout', 'replay.exit_at_end')
    # At the end of the bag a reader may be seconds behind: a burst (a bag whose messages
    # share one time) fills its history, and the rest comes by the middleware's repairs,
    # heartbeat by heartbeat. What it has not taken is lost with the writers.
    ACK_SECONDS = 15.0

    def __init__(self, **kwargs):
        super().__init__('replay', **kwargs)
        p = self.p
        if not p['replay.bag']:
            raise ParameterError('parameter replay.bag is required: the bag folder to play')
        if not Path(p['replay.bag']).exists():
            raise ParameterError(f'parameter replay.bag={p["replay.bag"]!r}: no such folder '
                                 'or file')
        wanted = [t for t in p['replay.topics'] if t]
        try:
            topics, self.msgs = load_bag(p['replay.bag'], wanted)
        except BagError as exc:
            raise ParameterError(f'parameter replay.bag: {exc}') from None
        if wanted and set(wanted) - set(topics):
            self.get_logger().warn(f'not in the bag: {sorted(set(wanted) - set(topics))}')
        self.pubs = {}
        skipped = []
        for name, t in topics.items():
            if name == '/clock' and p['replay.clock']:
                continue  # the bag's time comes from our own /clock
            if t.service_event and not p['replay.service_events']:
                skipped.append(f'{name} (service events; replay.service_events:=true plays '
                               'them)')
                continue
            cls = message_class(t.msgtype, missing_ok=True)
            if cls is None:
                skipped.append(f'{name} ({t.msgtype}: its message package is not installed '
                               'here)')
                continue
            self.pubs[name] = self.create_publisher(cls, name, _qos(t.offered_qos))
        if skipped:
            self.get_logger().warn('not replayed: ' + '; '.join(skipped))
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

    def before_exit(self):
        self.stop.set()
        self.thread.join(timeout=2.0)


def main(args=None):
    """Run the replay node."""
    return run(Replay, args)


if __name__ == '__main__':
    raise SystemExit(main())
