"""
A lossy odometry link, to reproduce what Wi-Fi and a busy robot do to odometry. No ROS.

Each sample the robot produces is sent through the link, which may drop it, delay it
(so that it overtakes or is overtaken: reordering), deliver it twice, lose everything
during a blackout, or restart the published pose at zero (a restarted
diff_drive_controller). Used by the offline simulation (simulate, the zoo's fault rows)
and by sim_robot (``faults.*``), so both break odometry alike.
"""

from dataclasses import dataclass
import heapq

import numpy as np

from .pose_jump import compose, inverse


def _within(t, window):
    return window[0] <= t < window[1]


@dataclass(frozen=True)
class Faults:
    """
    What the link does (factory.make_odometry_link builds it from faults.*).

    drop (probability), jitter (largest extra delay, s) and duplicate (probability), each
    within its [start, end) window (s); blackout_at / blackout_for (s: nothing delivered
    in between) and reset_at (s: from there the pose is published relative to where the
    robot was then). A negative time is none.
    """

    drop: float = 0.0
    drop_window: tuple = (0.0, 0.0)
    jitter: float = 0.0
    jitter_window: tuple = (0.0, 0.0)
    duplicate: float = 0.0
    duplicate_window: tuple = (0.0, 0.0)
    blackout_at: float = -1.0
    blackout_for: float = 0.0
    reset_at: float = -1.0


class OdometryLink:
    """
    Deliver odometry samples as a lossy link would.

    Parameters
    ----------
    faults : Faults
        What to do to the samples, and when.
    rng : numpy.random.Generator
        For the random faults (drop, jitter, duplicate).

    """

    def __init__(self, faults, rng):
        self.f = faults
        self.rng = rng
        self.queue = []  # (delivery ns, sequence, stamp ns, pose)
        self.seq = 0
        self.origin = None  # the pose the published one restarts from (after reset_at)
        self.counts = dict.fromkeys(('sent', 'dropped', 'late', 'duplicated'), 0)

    @property
    def active(self):
        """Tell whether any fault is set (an ideal link passes samples straight through)."""
        f = self.f
        return (f.drop > 0.0 or f.jitter > 0.0 or f.duplicate > 0.0 or f.blackout_at >= 0.0
                or f.reset_at >= 0.0)

    def _published(self, t, q):
        reset = self.f.reset_at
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
        f = self.f
        t = t_ns * 1e-9 if t is None else t
        q = self._published(t, q)
        b0, b1 = f.blackout_at, f.blackout_at + f.blackout_for
        if b0 >= 0.0 and b0 <= t < b1:
            self.counts['dropped'] += 1
            return
        if _within(t, f.drop_window) and self.rng.random() < f.drop:
            self.counts['dropped'] += 1
            return
        delay = 0
        if f.jitter > 0.0 and _within(t, f.jitter_window):
            delay = int(self.rng.uniform(0.0, f.jitter) * 1e9)
            self.counts['late'] += delay > 0
        copies = 1
        if _within(t, f.duplicate_window) and self.rng.random() < f.duplicate:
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
