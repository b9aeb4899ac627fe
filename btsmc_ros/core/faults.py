"""
A lossy odometry link, to reproduce what Wi-Fi and a busy robot do to odometry. No ROS.

Each sample the robot produces is sent through the link, which may drop it, delay it
(so that it overtakes or is overtaken: reordering), deliver it twice, lose everything
during a blackout, or restart the published pose at zero (a restarted
diff_drive_controller). Used by the offline simulation (simulate, the zoo's fault rows)
and by sim_robot (``faults.*``), so both break odometry alike.
"""

import heapq

import numpy as np

from .pose_jump import compose, inverse

NAMES = ('faults.drop', 'faults.drop_window', 'faults.jitter', 'faults.jitter_window',
         'faults.duplicate', 'faults.duplicate_window', 'faults.blackout_at',
         'faults.blackout_for', 'faults.reset_at')


def _within(t, window):
    return window[0] <= t < window[1]


class OdometryLink:
    """
    Deliver odometry samples as a lossy link would.

    Parameters
    ----------
    p : dict
        faults.drop (probability), faults.jitter (largest extra delay, s),
        faults.duplicate (probability), each with its [start, end) window in s;
        faults.blackout_at / faults.blackout_for (s; nothing delivered in between) and
        faults.reset_at (s; from there the pose is published relative to where the robot
        was then). A negative time is none.
    rng : numpy.random.Generator
        For the random faults (drop, jitter, duplicate).

    """

    def __init__(self, p, rng):
        self.p = {n: p[n] for n in NAMES}
        self.rng = rng
        self.queue = []  # (delivery ns, sequence, stamp ns, pose)
        self.seq = 0
        self.origin = None  # the pose the published one restarts from (after reset_at)
        self.counts = dict.fromkeys(('sent', 'dropped', 'late', 'duplicated'), 0)

    @property
    def active(self):
        """Tell whether any fault is set (an ideal link passes samples straight through)."""
        p = self.p
        return (p['faults.drop'] > 0.0 or p['faults.jitter'] > 0.0
                or p['faults.duplicate'] > 0.0 or p['faults.blackout_at'] >= 0.0
                or p['faults.reset_at'] >= 0.0)

    def _published(self, t, q):
        reset = self.p['faults.reset_at']
        if reset >= 0.0 and t >= reset:
            if self.origin is None:
                self.origin = np.array(q, dtype=float)
            return compose(inverse(self.origin), q)
        return np.array(q, dtype=float)

    def send(self, t_ns, q, t=None):
        """
        Send the sample (stamp t_ns int ns, pose q (3,)) produced now, at t_ns.

        ``t``: the scenario's time (s) the fault windows refer to (None: the stamp's).
        """
        p = self.p
        t = t_ns * 1e-9 if t is None else t
        q = self._published(t, q)
        b0, b1 = p['faults.blackout_at'], p['faults.blackout_at'] + p['faults.blackout_for']
        if b0 >= 0.0 and b0 <= t < b1:
            self.counts['dropped'] += 1
            return
        if _within(t, p['faults.drop_window']) and self.rng.random() < p['faults.drop']:
            self.counts['dropped'] += 1
            return
        delay = 0
        if p['faults.jitter'] > 0.0 and _within(t, p['faults.jitter_window']):
            delay = int(self.rng.uniform(0.0, p['faults.jitter']) * 1e9)
            self.counts['late'] += delay > 0
        copies = 1
        if _within(t, p['faults.duplicate_window']) and self.rng.random() < p[
                'faults.duplicate']:
            copies = 2
            self.counts['duplicated'] += 1
        for _ in range(copies):
            heapq.heappush(self.queue, (t_ns + delay, self.seq, t_ns, q))
            self.seq += 1
        self.counts['sent'] += 1

    def deliver(self, now_ns):
        """Return the samples due by now_ns, in arrival order: [(stamp ns, pose), ...]."""
        out = []
        while self.queue and self.queue[0][0] <= now_ns:
            _, _, t_ns, q = heapq.heappop(self.queue)
            out.append((t_ns, q))
        return out
