"""
The controller's inputs: each odometry sample with the estimate and reference of its stamp.

Subscribes `odom`, `disturbance_estimate` and `reference` (read from their bytes,
wire.py), pairs each odometry sample with the estimate and reference of its stamp
(core/matching.py: a sample waits at most input_wait wall seconds, then goes with the
latest), and follows observer.source / reference.source ('auto': whether anybody
publishes the topic, checked once a second).
"""

import time

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.qos_overriding_options import QoSOverridingOptions

from .common import CONTROL_QOS, STEADY
from .convert import odom_state, rates_of
from .wire import subscribe
from ..core.matching import SampleMatcher


class ControlInputs:
    """
    Feed a node's control step with matched samples.

    ``on_arrival(msg, q)`` sees every odometry message (a wire.Odom, its pose q) as it
    arrives and returns whether it is to be matched; ``on_sample(t_ns, q, f_ext, ref)``
    gets each complete sample (f_ext the estimate [f1, f2, f3] or None, ref the reference
    wire.Odom or None). ``rx_ns`` / ``input_ns``: wall time (perf_counter ns) the last
    odometry / other input arrived, for the node's latency figure.
    """

    def __init__(self, node, p, on_arrival, on_sample):
        self.node, self.p = node, p
        self.on_arrival, self.on_sample = on_arrival, on_sample
        self.match = SampleMatcher(p['input_wait'])
        self.waits = 0
        self.rx_ns = self.input_ns = 0
        self.logged = False
        self.closed = False
        # qos_overrides./odom.subscription.* lets a robot with other QoS (best-effort
        # odometry, say) be matched from a params file.
        subscribe(node, Odometry, 'odom', self._on_odom, CONTROL_QOS,
                  qos_overriding_options=QoSOverridingOptions.with_default_policies())
        subscribe(node, TwistStamped, 'disturbance_estimate', self._on_estimate, CONTROL_QOS)
        subscribe(node, Odometry, 'reference', self._on_reference, CONTROL_QOS)
        # A watchdog that runs only while a sample waits for its estimate or reference.
        self.wait_timer = node.create_timer(max(p['input_wait'], 1e-3), self._check_waiting,
                                            clock=STEADY)
        self.wait_timer.cancel()
        node.create_timer(1.0, self.resolve_sources, clock=STEADY)
        self.resolve_sources()

    def close(self):
        """
        Take nothing more: the node destroys these entities (lifecycle cleanup).

        A callback the executor took before that still runs: it returns at once.
        """
        self.closed = True

    def resolve_sources(self):
        """Apply observer.source / reference.source; 'auto' follows the graph."""
        if self.closed:
            return
        o, r = self.p['observer.source'], self.p['reference.source']
        count = self.node.count_publishers
        est = o == 'topic' or (o == 'auto' and count('disturbance_estimate') > 0)
        ref = r == 'topic' or (r == 'auto' and count('reference') > 0)
        m = self.match
        if (est, ref) != (m.need_estimate, m.need_reference) or not self.logged:
            self.logged = True
            src = 'topic' if est else ('none' if o == 'none' else 'internal observer')
            self.node.get_logger().info(f'f_hat from {src}, reference from '
                                        f'{"topic" if ref else "parameters"}')
        m.need_estimate, m.need_reference = est, ref

    def sources(self):
        """Return the /diagnostics values that say where f_hat and the reference come from."""
        return {'reference_source': 'topic' if self.match.need_reference else 'parameters',
                'f_hat_source': 'topic' if self.match.need_estimate
                else self.p['observer.source']}

    def _on_odom(self, msg):
        if self.closed:
            return
        if self.match.is_held(msg.stamp_ns):
            return  # the sample we are waiting on, sent again: keep waiting
        q = odom_state(msg)
        if self.on_arrival(msg, q):
            self.rx_ns = time.perf_counter_ns()
            self._run(self.match.odometry(msg.stamp_ns, q, self.rx_ns))

    def _on_estimate(self, msg):
        if self.closed:
            return
        self.input_ns = time.perf_counter_ns()
        f = rates_of(msg)
        if np.all(np.isfinite(f)):
            self._run(self.match.estimate(msg.stamp_ns, f))

    def _on_reference(self, msg):
        if self.closed:
            return
        self.input_ns = time.perf_counter_ns()
        self._run(self.match.reference(msg.stamp_ns, msg))

    def _check_waiting(self):
        if self.closed:
            return
        ready = self.match.poll(time.perf_counter_ns())
        self.waits += len(ready)
        self._run(ready)

    def _run(self, ready):
        for sample in ready:
            self.on_sample(*sample)
        if self.match.waiting:
            self.wait_timer.reset()
        else:
            self.wait_timer.cancel()
