"""
Loop rate and step latency for /diagnostics. No ROS.

The latency is what a node adds: from the arrival of the input that completed a sample
to its command sent (wall clock, microseconds). The rate is steps per second of the
node's clock between two reports, so it reads right under simulated time too.
"""

import collections

import numpy as np


class StepStats:
    """Counts steps and keeps the last ``keep`` step latencies (us)."""

    def __init__(self, keep=2000):
        self.latency_us = collections.deque(maxlen=keep)
        self.steps = 0
        self.since = None

    def step(self, latency_us):
        """Record one step that took latency_us microseconds."""
        self.latency_us.append(latency_us)
        self.steps += 1

    def values(self, now_ns):
        """Return loop_rate_hz (since the last call, node clock now_ns) and latency percentiles."""
        rate = 0.0
        if self.since is not None and now_ns > self.since:
            rate = self.steps / ((now_ns - self.since) * 1e-9)
        self.since, self.steps = now_ns, 0
        vals = {'loop_rate_hz': f'{rate:.1f}'}
        if self.latency_us:
            lat = np.array(self.latency_us)
            vals.update(step_us_p50=f'{np.percentile(lat, 50):.0f}',
                        step_us_p99=f'{np.percentile(lat, 99):.0f}',
                        step_us_max=f'{lat.max():.0f}')
        return vals
