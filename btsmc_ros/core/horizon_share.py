"""
How much of the command delay the law takes the position ahead by, learned online.

With a command delay D the law acts on the robot as it will be when the command acts
(``compensation.predict``). Two predictions of the position D ahead are at hand at each
sample:

- the command model's (the pose form): the pose integrated over the commands in flight,
  through the servo lags, with the disturbance estimate;
- the one the feedforward form implies: the tracking error stays as measured, so the
  position now plus the reference's travel over D.

The first is right where the model is (a wheel servo the delay and lag fits describe,
under little load); the second where a load changes faster than the observer learns it
(a push that turns in the robot's frame behind true dead time: the estimate, carried
over D, is off by what it lags). The fits cannot tell the two robots apart: a 250 ms PI
servo and 160 ms of dead time both fit as 0.12-0.18 s of delay (docs/method.md 6.8).

So each prediction is checked when the odometry of its time has come (the two samples
around it interpolated), and the share w of the mix w pose + (1 - w) feedforward with the
least mean square error over the last ``memory`` seconds is taken:

    w = E[e_F . (e_F - e_P)] / E[|e_F - e_P|^2], clipped to [0, 1],

e_P, e_F the two predictions' errors (m). The odometry noise of the checking sample is
common to both: it drops out of e_F - e_P, and, coming after both predictions were made,
out of the numerator's mean.
"""

from collections import deque
import math

import numpy as np

MEMORY = 5.0  # s: time constant of the forgetting
WARMUP = 1.0  # s of checked predictions (after forgetting) before the share is used
# s: the longest interval interpolated across (on a 1 m circle at 0.5 m/s the chord is
# then 0.3 mm off the arc; over 0.4 s it would be 5 mm, more than the errors compared)
MAX_GAP = 0.1


class HorizonShare:
    """
    The share of the delay's prediction the law's position takes (0 to 1).

    Parameters
    ----------
    memory : float
        Time constant of the forgetting (s).
    warmup : float
        Seconds of checked predictions before :meth:`share` gives its own value.

    """

    def __init__(self, memory=MEMORY, warmup=WARMUP):
        self.memory, self.warmup = float(memory), float(warmup)
        self.reset()

    def reset(self):
        """Forget everything."""
        self._cross = 0.0   # sum of e_F . (e_F - e_P), m^2 s
        self._spread = 0.0  # sum of |e_F - e_P|^2, m^2 s
        self.weight = 0.0   # s of checks in the sums (after forgetting)
        self.forget()

    def forget(self):
        """Drop the predictions not yet checked (a time jump, a restart, a pose jump)."""
        self._pending = deque()  # (time due s, pose form (2,), feedforward form (2,))
        self._last = None        # (t s, position (2,)) of the last sample checked against

    def check(self, t, position):
        """
        Check the predictions due by time t (s) against the measured ``position`` (2,), m.

        Each is compared with the position interpolated to its own time between the last
        sample and this one; one due before the last sample, or inside a gap longer than
        MAX_GAP, is dropped. The interval's time is shared among the checks in it.
        """
        position = np.array(position[:2], dtype=float)
        last, self._last = self._last, (t, position)
        if last is None or t <= last[0]:
            return
        dt = t - last[0]
        keep = math.exp(-dt / self.memory)
        self._cross *= keep
        self._spread *= keep
        self.weight *= keep
        due = []
        while self._pending and self._pending[0][0] <= t:
            due.append(self._pending.popleft())
        due = [d for d in due if d[0] >= last[0]]
        if not due or dt > MAX_GAP:
            return
        share = dt / len(due)
        for at_t, pose, feedforward in due:
            at = last[1] + (at_t - last[0]) / dt * (position - last[1])
            e_p, e_f = at - pose, at - feedforward
            d = e_f - e_p
            self._cross += float(e_f @ d) * share
            self._spread += float(d @ d) * share
            self.weight += share

    def add(self, t, horizon, pose, feedforward):
        """Keep the two predictions (2,), m, made at t (s) for ``horizon`` s ahead."""
        if horizon > 0.0:
            self._pending.append((t + horizon, np.array(pose[:2], dtype=float),
                                  np.array(feedforward[:2], dtype=float)))

    def share(self, default):
        """Return w in [0, 1]; ``default`` before ``warmup`` s of checks or when they agree."""
        if self.weight < self.warmup or self._spread <= 0.0:
            return float(default)
        return min(1.0, max(0.0, self._cross / self._spread))
