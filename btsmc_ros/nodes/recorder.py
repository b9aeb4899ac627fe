"""
recorder: records topics to a rosbag2 (version 9, MCAP) folder, as serialized bytes.

The package's own topics are subscribed at once with their known types, so nothing is
missed while discovery runs; any other topic in bag.topics is subscribed when it appears
in the graph. Messages are written undecoded with the node-clock receive time (under
use_sim_time, never earlier than the newest header stamp seen, so that the bag keeps the
scenario's order). The chunk in progress is flushed to disk twice a second; SIGINT and
SIGTERM close the bag (summary, index, metadata.yaml). A topic's channel is declared
at its first message with the publishers' offered QoS (as rosbag2 does); messages the
middleware reports lost are counted, logged and written to metadata custom_data
(dropped_messages). bag.max_size / bag.max_duration split the bag into several files.

A lockstep scenario starts when sim_robot sees its subscribers, but this node's match with
another node's publisher is discovered apart from that, and a sample published before it
is not delivered here. With bag.wait_for_publishers this node says true on ~/ready (latched)
once each of those topics has a matched publisher; sim_robot with
lockstep.wait_for_recorder waits for it.
"""

import datetime

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

from .common import BtsmcNode, LATCHED_QOS, run, STEADY
from .msg_types import message_class
from .wire import header_stamp_ns
from .. import topics
from ..bags.writer import BagWriter, qos_dict, typestore

LAG_BOUND_NS = 1_000_000_000  # how far this node's /clock may lag the publishers'


def has_header(msgtype):
    """Return True when the type's first field is a std_msgs/Header."""
    fields = typestore().fielddefs.get(msgtype, ((), ()))[1]
    return bool(fields) and fields[0][0] == 'header' and 'std_msgs/msg/Header' in str(fields[0])


class Recorder(BtsmcNode):
    PARAMS = ('bag.path', 'bag.topics', 'bag.compression', 'bag.max_size', 'bag.max_duration',
              'bag.wait_for_publishers', 'cmd_vel_stamped', 'diagnostics_period')
    DIAGNOSTIC_NAME = 'recorder'

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        path = self.p['bag.path'] or datetime.datetime.now().strftime(
            'rosbag2_%Y_%m_%d-%H_%M_%S')
        self.bag = BagWriter(path, compression=self.p['bag.compression'],
                             split_size=self.p['bag.max_size'],
                             split_duration=self.p['bag.max_duration'])
        self.subs = {}
        self.types = {}
        self.lost = {}
        self.stamped = set()
        self.type_warned = set()
        self.newest = 0
        self.last_t = 0
        self.sim_time = self.get_parameter('use_sim_time').value
        self.wanted = [self.resolve_topic_name(t) for t in self.p['bag.topics']]
        awaited = [self.resolve_topic_name(t) for t in self.p['bag.wait_for_publishers'] if t]
        self.awaited = [t for t in awaited if t in self.wanted]
        if len(self.awaited) < len(awaited):
            self.get_logger().warn('bag.wait_for_publishers: not waiting for '
                                   f'{", ".join(sorted(set(awaited) - set(self.wanted)))}, '
                                   'which bag.topics does not record')
        for name in self.wanted:
            msgtype = topics.type_of(name, self.p['cmd_vel_stamped'])
            if msgtype is not None:
                self._subscribe(name, msgtype)
        self.create_timer(0.5, self._tick, clock=STEADY)
        self.ready_pub = self.create_publisher(Bool, '~/ready', LATCHED_QOS)
        self.ready_timer = self.create_timer(0.02, self._check_ready, clock=STEADY)
        self.get_logger().info(f'recording {len(self.wanted)} topics to {path}')
        self.start_diagnostics(self.p['diagnostics_period'])

    def diagnostic_status(self):
        vals = {t.name: t.count for t in self.bag.topics.values()}
        vals['dropped'] = sum(self.lost.values())
        level = DiagnosticStatus.WARN if vals['dropped'] else DiagnosticStatus.OK
        waiting = self.unmatched()
        if waiting:
            return level, f'recording to {self.bag.path}, waiting for {", ".join(waiting)}', vals
        return level, f'recording to {self.bag.path}', vals

    def unmatched(self):
        """Return the awaited topics without a matched publisher yet."""
        return [n for n in self.awaited
                if n not in self.subs or self.subs[n].get_publisher_count() < 1]

    def _check_ready(self):
        if self.unmatched():
            return
        self.ready_timer.cancel()
        self.ready_pub.publish(Bool(data=True))
        if self.awaited:
            self.get_logger().info(f'matched with a publisher on each of {len(self.awaited)} '
                                   'awaited topics: ready')

    def _subscribe(self, name, msgtype):
        if name.rsplit('/', 1)[-1] in topics.LATCHED:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        else:
            # Keep all: the middleware's threads take every sample at once while this
            # process's executor may lag a loaded machine by seconds; a bounded queue
            # would overwrite the oldest without any lost-message event.
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        self.types[name] = msgtype
        if has_header(msgtype):
            self.stamped.add(name)
        events = SubscriptionEventCallbacks(
            message_lost=lambda info, n=name: self._on_lost(n, info))
        self.subs[name] = self.create_subscription(
            message_class(msgtype), name, lambda data, n=name: self._on_msg(n, data), qos,
            raw=True, event_callbacks=events)

    def _offered_qos(self, name):
        """Return the publishers' QoS, as rosbag2 records it (None if none is known yet)."""
        out = []
        for info in self.get_publishers_info_by_topic(name):
            q = info.qos_profile
            out.append(qos_dict(
                reliability='best_effort' if q.reliability == ReliabilityPolicy.BEST_EFFORT
                else 'reliable',
                durability='transient_local' if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                else 'volatile',
                history='keep_all' if q.history == HistoryPolicy.KEEP_ALL else 'keep_last',
                depth=int(q.depth)))
        return out or None

    def _on_msg(self, name, data):
        if name not in self.bag.topics:
            # The channel is declared at the first message, when its publishers are known.
            self.bag.add_topic(name, self.types[name], self._offered_qos(name))
        t = self.get_clock().now().nanoseconds
        if self.sim_time:
            # /clock is best-effort and not ordered with the data, so under simulated time
            # this node's clock can lag the publishers' by several steps. A header stamp
            # is a lower bound of the current time: keep the log times in scenario order.
            if name in self.stamped:
                s = header_stamp_ns(data)
                # Only stamps a little ahead of this clock are its lag; a stamp far off
                # is another time base (sim_robot's diagnostics carry system time).
                if t <= s <= t + LAG_BOUND_NS:
                    self.newest = max(self.newest, s)
            t = max(t, self.newest, self.last_t)
            self.last_t = t
        self.bag.write(name, t, data)

    def on_time_jump(self, delta_ns):
        if delta_ns < 0:
            self.newest = self.last_t = 0  # log times follow the clock back

    def on_clock_activated(self):
        # Until the first /clock the node clock reads system time: forget what it said.
        self.newest = self.last_t = 0

    def _on_lost(self, name, info):
        self.lost[name] = self.lost.get(name, 0) + int(info.total_count_change)
        self.get_logger().warn(f'{name}: {info.total_count_change} messages lost by the '
                               f'middleware ({self.lost[name]} in all)',
                               throttle_duration_sec=1.0)

    def _tick(self):
        self.bag.flush()
        for name in self.subs:
            # Subscribed early with the type the package uses. A process cannot take the
            # same topic with a second type (the middleware refuses), so say what to set.
            if name in self.bag.topics or name in self.type_warned:
                continue
            types = sorted({i.topic_type for i in self.get_publishers_info_by_topic(name)})
            if types and self.types[name] not in types:
                self.type_warned.add(name)
                self.get_logger().error(
                    f'{name} is published as {types[0]}, recording as {self.types[name]}: '
                    'nothing will be recorded (set cmd_vel_stamped to match)')
        missing = [n for n in self.wanted if n not in self.subs]
        if missing:
            for name, types in self.get_topic_names_and_types():
                if name in missing and types:
                    try:
                        self._subscribe(name, types[0])
                    except (KeyError, ModuleNotFoundError, AttributeError) as exc:
                        self.get_logger().error(f'cannot record {name}: {exc}')
                        self.wanted.remove(name)

    # On SIGINT/SIGTERM messages already delivered may still be queued (a loaded machine
    # lagged by half a second): take them before closing, for up to this long.
    DRAIN_SECONDS = 5.0

    def activity(self):
        return sum(t.count for t in self.bag.topics.values())

    def before_exit(self):
        lost = sum(self.lost.values())
        self.bag.custom_data = {'dropped_messages': str(lost)}
        self.bag.close()
        counts = ', '.join(f'{t.name}: {t.count}' for t in self.bag.topics.values())
        self.get_logger().info(f'bag closed: {self.bag.path} ({counts}); dropped: {lost}')


def main(args=None):
    """Run the recorder node."""
    return run(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
