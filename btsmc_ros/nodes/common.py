"""
What every node shares: parameter declaration and validation, and the process runner.

Parameters are declared from the schema in core/params.py (one place), with descriptors
(description, range) so `ros2 param describe` shows them; defaults come from
config/recommended.yaml. Every set, at start-up or at run time, goes through the schema's
validator: an invalid value is refused with its name, value and range.
"""

import os
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockChange, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..core.health import ERROR, WARN
from ..core.params import load_preset, ParameterError, SPECS

# Transport watchdogs (waiting for a message) run on the steady clock, never on the node
# clock: simulated time stands still while a lockstep step waits.
STEADY = Clock(clock_type=ClockType.STEADY_TIME)

# QoS, chosen on purpose: control data is reliable (lockstep must never lose a sample;
# localhost delivery is cheap). Readers keep 10: a controller must act on fresh data, not
# on a backlog. A writer's history must cover its slowest reader, the recorder, which on
# a loaded machine (4 node sets on 2 cores) fell 10, then 100 samples behind and lost
# them: writers keep 1000 (10 s at 100 Hz, under 1 MB a topic).
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
PUBLISH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# The path is published once: transient local lets a viewer that joins later get it.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _descriptor(spec, read_only=False):
    d = ParameterDescriptor(name=spec.name, description=spec.description, read_only=read_only)
    extra = []
    if spec.choices:
        extra.append(f'one of {spec.choices}')
    if spec.kind == 'float' and spec.lo is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    elif spec.kind == 'int' and spec.lo is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)]
    elif spec.length:
        extra.append(f'{spec.length} values, each in {spec.range_text()}')
    if spec.kind == 'float':
        # YAML writes 100 for 100.0: accept integers for float parameters and let the
        # schema validator convert and check them.
        d.dynamic_typing = True
    d.additional_constraints = '; '.join(extra)
    return d


class BtsmcNode(Node):
    """A node whose parameters are the schema entries named in PARAMS."""

    PARAMS = ()
    # Read once at start-up (a publisher's type, a timer's period): declared read-only, so
    # `ros2 param set` is refused with the reason rather than accepted and ignored.
    START_ONLY = ()
    done = False        # True ends run_nodes()
    exit_code = 0       # the process's exit status
    DRAIN_SECONDS = 0.0  # take what is queued for up to this long before shutting down
    # Wait this long at most for reliable readers to acknowledge. Fast DDS hears of an
    # acknowledgement at its writer's next heartbeat (about 2 s after the last sample on an
    # idle link, measured), so 1 s timed out, with a warning, on a reader that had it all.
    ACK_SECONDS = 3.0

    def __init__(self, name, **kwargs):
        super().__init__(name, **kwargs)
        defaults = load_preset('recommended')
        self.p = {}
        for pname in self.PARAMS:
            spec = SPECS[pname]
            try:
                value = self.declare_parameter(
                    pname, defaults[pname],
                    _descriptor(spec, pname in self.START_ONLY)).value
            except (InvalidParameterValueException, ParameterException) as exc:
                raise ParameterError(f'parameter {pname}: {exc} (range {spec.range_text()})')
            self.p[pname] = spec.validate(value)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._jump_handle = None

    def watch_time_jumps(self):
        """
        Call on_time_jump / on_clock_activated when the node clock jumps back or switches.

        Simulated time can jump (a replay that loops, a /clock reset). run_nodes() calls
        this once the node is built, so the hooks never see a half-constructed node.
        """
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=True),
            post_callback=self._on_jump)

    def _on_jump(self, jump):
        # rclpy's shim hands a TimeJump (its type hint says a dict; accept both).
        if isinstance(jump, dict):
            change, delta = jump['clock_change'], int(jump['delta'])
        else:
            change, delta = jump.clock_change, jump.delta.nanoseconds
        if change == ClockChange.ROS_TIME_ACTIVATED:
            self.on_clock_activated()
        elif change == ClockChange.ROS_TIME_NO_CHANGE and delta < 0:
            self.get_logger().warn(f'clock jumped back {-delta * 1e-9:.3f} s: resetting')
            self.on_time_jump(delta)

    def on_clock_activated(self):
        """React to the node clock switching from system time to /clock."""

    DIAGNOSTIC_NAME = 'node'

    def start_diagnostics(self, period):
        """Publish diagnostic_status() on /diagnostics every period (s, node clock)."""
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(period, self._publish_diagnostics)

    def diagnostic_status(self):
        """Return (level, message, {key: value}); override per node."""
        return DiagnosticStatus.OK, 'running', {}

    def _publish_diagnostics(self):
        level, message, values = self.diagnostic_status()
        name = self.get_fully_qualified_name()
        st = DiagnosticStatus(level=level, name=f'{name}: {self.DIAGNOSTIC_NAME}',
                              message=message, hardware_id=name,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)

    def on_time_jump(self, delta_ns):
        """React to a jump of the node clock by delta_ns (negative: backwards)."""

    def _on_set_parameters(self, params):
        new = {}
        for prm in params:
            if prm.name not in self.p:
                continue
            try:
                new[prm.name] = SPECS[prm.name].validate(prm.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if new:
            old = dict(self.p)
            self.p.update(new)
            try:
                self.on_parameters_changed(sorted(new))
            except (ParameterError, ValueError) as exc:
                # In place: the node's helpers hold this same dict.
                self.p.clear()
                self.p.update(old)
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_parameters_changed(self, names):
        """
        Apply accepted parameter changes (names: the changed ones); override per node.

        A node that does not override it applies nothing at run time: the change is
        refused (ValueError), not accepted and ignored.
        """
        raise ValueError(f'{self.get_name()} reads {", ".join(names)} at start-up only: '
                         'restart it with the new value')

    def before_exit(self):
        """Last words before the process ends (e.g. a zero command, closing a bag)."""

    def activity(self):
        """Return a counter of work taken in; run() drains the queue while it moves."""
        return 0


def log_at(logger, level, text):
    """Log text at a health level (core.health OK, WARN, ERROR: info, warn, error)."""
    # One call site per severity: rclpy refuses a call site whose severity changes.
    if level >= ERROR:
        logger.error(text)
    elif level == WARN:
        logger.warn(text)
    else:
        logger.info(text)


def make_executor():
    """
    Return the executor: rclpy's EventsExecutor unless BTSMC_EXECUTOR=single.

    The events executor dispatches each callback without rebuilding a wait set over every
    entity (a node has ~10 parameter services besides its topics), several times cheaper
    per message; it is marked experimental in rclpy, so the classic one stays a switch away.
    """
    if os.environ.get('BTSMC_EXECUTOR', 'events') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def share_clock(nodes):
    """
    Give nodes of one process that read the same /clock one subscription to it.

    rclpy gives each node its own time source, so each takes every /clock message: in
    lockstep that is one more message per node per step, for the same value. The first
    node's source drives the other nodes' clocks too; each clock stays its node's own (its
    jump callbacks, its ``now()``); use_sim_time set at run time on the first node then
    switches them all. Uses rclpy's TimeSource API (``detach_node``, ``attach_clock``) on
    the node's time source, which rclpy keeps as ``_time_source``. Returns the number of
    subscriptions dropped.
    """
    sources = {}
    dropped = 0
    for node in nodes:
        if not node.get_parameter('use_sim_time').value:
            continue
        if not hasattr(node, '_time_source'):  # an rclpy without it: each keeps its own
            return dropped
        first = sources.setdefault(node.resolve_topic_name('/clock'), node)
        if first is not node:
            node._time_source.detach_node()
            first._time_source.attach_clock(node.get_clock())
            dropped += 1
    return dropped


def run(node_factory, args=None):
    """Run one node in its own process; see run_nodes()."""
    return run_nodes([node_factory], args)


def run_nodes(factories, args=None):
    """
    Run nodes in this process on one executor until SIGINT/SIGTERM or a node is done.

    The contract with each node (a BtsmcNode): ``done`` set true ends the run within 10 ms
    (sim_robot at the end of its scenario); ``exit_code`` is the process's exit status
    (the largest of the nodes'); a node with ``DRAIN_SECONDS`` > 0 (the recorder) first
    takes what is still queued, while its ``activity()`` counter moves; then every node's
    ``before_exit()`` runs, in reverse order of creation, and its publishers wait
    ``ACK_SECONDS`` at most for their readers' acknowledgements. rclpy's own signal
    handlers would shut the context down before a node could send a last zero command or
    close its bag, so the nodes handle the signals themselves. Nodes that read the same
    /clock share one subscription to it (``share_clock``).
    """
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = {'flag': False}

    def _stop(signum, frame):
        stop['flag'] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    nodes = []
    rc = 0
    try:
        for factory in factories:
            nodes.append(factory())
            nodes[-1].watch_time_jumps()
        share_clock(nodes)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # Each spin_once dispatches one callback; checking every node's flag after each
        # was a few per cent of a lockstep step: check a hundred times a second.
        next_check = 0.0
        while not stop['flag']:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now >= next_check:
                next_check = now + 0.01
                if not rclpy.ok() or any(n.done for n in nodes):
                    break
        drain = max(n.DRAIN_SECONDS for n in nodes)
        drain_until = time.monotonic() + drain
        last, idle_since = [n.activity() for n in nodes], time.monotonic()
        while drain > 0 and rclpy.ok() and time.monotonic() < drain_until and \
                time.monotonic() - idle_since < 0.3:
            executor.spin_once(timeout_sec=0.05)
            now = [n.activity() for n in nodes]
            if now != last:
                last, idle_since = now, time.monotonic()
        rc = max(n.exit_code for n in nodes)
    except ParameterError as exc:
        sys.stderr.write(f'[ERROR] invalid parameter: {exc}\n')
        rc = 2
    finally:
        for node in reversed(nodes):
            try:
                node.before_exit()
                # Samples a slow reader (a recorder on a loaded machine) has not got yet
                # die with their writer: the middleware's repairs need it alive. Wait for
                # the acknowledgements, ACK_SECONDS at most in all.
                until = time.monotonic() + node.ACK_SECONDS
                for pub in node.publishers:
                    left = until - time.monotonic()
                    if not pub.wait_for_all_acked(Duration(seconds=max(left, 0.0))):
                        node.get_logger().warn(
                            f'{pub.topic_name}: not every reader acknowledged within '
                            f'{node.ACK_SECONDS:g} s: what they have not taken is lost')
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
    return rc


__all__ = ['BtsmcNode', 'CONTROL_QOS', 'LATCHED_QOS', 'log_at', 'PUBLISH_QOS', 'run',
           'run_nodes',
           'STEADY']
