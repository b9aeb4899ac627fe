"""
The observer's steady drift as a function of the heading, for carrying it over a coast.

While the odometry is lost the loop carries the pose over the commands sent since the
last sample with the drift the observer last had (tracking.TrackingLoop.coast). A push
that is fixed in the world is not fixed in that drift: a robot on gripping tyres feels it
as its servos' speed error along the heading, (F . h) / k_along, and one on sliding tyres
as a slip across it, (F . n) / k_across. Round a curve both turn with the robot and
change size, so neither the world frame nor the robot's frame holds the drift still
(docs/method.md 6.4). Each body-frame component is fitted over the last seconds as

    d_c(theta) = a_c cos(theta) + b_c sin(theta) + c_c

(a world-fixed force through the channel's response, plus a loss fixed in the robot,
such as a wet tyre), least squares over the samples stepped, and moved to pass through
the last one. The fit is used only once the heading has turned by ``span`` within the
window; on a straight line the drift is carried as it was.
"""

import collections
import math

import numpy as np

from .observer import to_body, to_world

WINDOW = 8.0  # s of samples kept: a circle at 0.2 rad/s turns 1.6 rad in it
SPAN = 1.0    # rad the heading must have turned within the window
MIN_SAMPLES = 20


class HeadingDrift:
    """
    Samples of (heading, drift) over the last :data:`WINDOW` s, and the fit through them.

    :meth:`add` once per odometry sample stepped; :meth:`model` at the start of a gap.
    """

    def __init__(self, window=WINDOW, span=SPAN):
        self.window, self.span = float(window), float(span)
        self.samples = collections.deque()

    def reset(self):
        """Forget the samples (a clean start)."""
        self.samples.clear()

    def add(self, t, theta, drift):
        """
        Keep one sample.

        Parameters
        ----------
        t : float
            Its time (s).
        theta : float
            The heading there (rad).
        drift : sequence of 3 float
            The observer's steady drift there, world frame (m/s, m/s, rad/s).

        """
        # Kept as given: the robot's frame is only needed at a gap (model), not each sample.
        self.samples.append((float(t), float(theta), np.array(drift, dtype=float)))
        while self.samples and self.samples[0][0] < t - self.window:
            self.samples.popleft()

    def model(self):
        """
        Return the drift as a function of the heading, or None when the heading has not turned.

        The function takes a heading (rad) and returns the world-frame drift there, shape
        (3,); at the last sample's heading it gives that sample's drift back. The yaw
        component is held.
        """
        if len(self.samples) < MIN_SAMPLES:
            return None
        theta = np.unwrap([s[1] for s in self.samples])
        if theta.max() - theta.min() < self.span:
            return None
        body = np.array([to_body(s[2], s[1]) for s in self.samples])
        basis = np.column_stack([np.cos(theta), np.sin(theta), np.ones_like(theta)])
        coef = np.linalg.lstsq(basis, body[:, :2], rcond=None)[0]  # (3, 2)
        last = body[-1]
        # Through the last sample: the fit gives the change with the heading, not the level.
        offset = last[:2] - np.array([math.cos(theta[-1]), math.sin(theta[-1]), 1.0]) @ coef

        def drift_at(heading):
            along, left = np.array([math.cos(heading), math.sin(heading), 1.0]) @ coef + offset
            return to_world(np.array([along, left, last[2]]), heading)
        return drift_at
