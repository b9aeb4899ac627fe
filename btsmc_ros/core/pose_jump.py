"""
Odometry that jumps: a restarted diff_drive_controller or a re-initialised EKF. No ROS.

By REP-105 the odom frame is continuous, so a pose that moves further between two
samples than the robot can (the motion the command model says acted, plus a margin for
noise and pushes) is not motion: the frame itself was reset or corrected. The tracking
loop then either re-anchors, keeping its trajectory on the same physical path, or stops.

The loop's own frame is the odometry frame as it was at the first sample; ``Anchor`` is
the rigid transform (SE(2)) from the odometry frame now into it, identity until a jump.
"""

import collections
import math

import numpy as np

from .model import wrap

REFINE = 25  # samples over which a jump's transform is averaged
JUMP_WINDOW = 10  # samples back a command may act (a loaded machine's latency)


def compose(a, b):
    """Return the SE(2) pose a * b (b expressed in a's frame, then a applied); shape (3,)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     wrap(a[2] + b[2])])


def inverse(a):
    """Return the SE(2) inverse of the pose a; shape (3,)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap(-a[2])])


def moved(q_prev, mean_velocity, tau, f=(0.0, 0.0, 0.0)):
    """
    Return the pose q_prev (3,) moved for tau (s).

    At the mean body velocity (v, omega) plus the world-frame disturbance f (3,).
    """
    v, w = float(mean_velocity[0]), float(mean_velocity[1])
    th = q_prev[2] + 0.5 * tau * (w + f[2])
    return np.array([q_prev[0] + tau * (v * math.cos(th) + f[0]),
                     q_prev[1] + tau * (v * math.sin(th) + f[1]),
                     wrap(q_prev[2] + tau * (w + f[2]))])


class RecentSpeeds:
    """
    The |v|, |omega| of the last ``JUMP_WINDOW`` samples: the jump check's margin.

    A command acting some samples early or late (a robot on another clock, a loaded
    machine, a replay) moves the robot by a recent command instead, |a - b| <= |a| + |b|
    off the model: without limits that can be metres a second.
    """

    def __init__(self, n=JUMP_WINDOW):
        self._last = collections.deque([np.zeros(2)], maxlen=n)

    def margin(self, now):
        """Return |now| + the largest recent speeds, shape (2,) (m/s, rad/s)."""
        return np.abs(now) + np.max(self._last, axis=0)

    def add(self, speeds):
        """Remember one sample's (v, omega)."""
        self._last.append(np.abs(np.asarray(speeds, dtype=float)))


class Anchor:
    """
    The transform from the odometry frame into the loop's frame, and the jump check.

    Parameters
    ----------
    distance : float
        Largest position change beyond the modelled motion that is still motion (m).
    angle : float
        Same for the heading (rad).

    """

    def __init__(self, distance, angle, refine=REFINE):
        self.distance = float(distance)
        self.angle = float(angle)
        self.refine_samples = int(refine)
        self.reset()

    def reset(self):
        """Back to the identity: the odometry frame is the loop's frame."""
        self.T = np.zeros(3)
        self.jumps = 0
        self.estimates = []

    @property
    def refining(self):
        """Tell whether the last jump's transform is still being averaged."""
        return 0 < len(self.estimates) < self.refine_samples

    def refine(self, q_odom, acted, tau):
        """
        Average one more estimate of the transform in (the next samples after a jump).

        The pose the jump was anchored on is carried forward by the motion the command
        model says acted (``moved``: mean body velocity acted (2,) over tau s, plus the
        drift given to ``take_up``), apart from the re-anchored poses; each sample then gives
        carried * q_odom^-1, an estimate with that sample's own noise, and their mean
        takes the noise out of the transform (its heading turns the whole trajectory).
        Anchored on the observer's prediction instead, every estimate after the first
        would follow the first one's noise (0.4-3.2 mm, 0.3-1.6 mrad on the zoo's pushed
        circle).
        """
        self.carried = moved(self.carried, acted, tau, self.drift)
        est = compose(self.carried, inverse(q_odom))
        first = self.estimates[0]
        est[2] = first[2] + wrap(est[2] - first[2])
        self.estimates.append(est)
        self.T = np.mean(self.estimates, axis=0)
        self.T[2] = wrap(self.T[2])

    @property
    def identity(self):
        """Tell whether no jump has been taken up."""
        return not np.any(self.T)

    def into(self, q_odom):
        """Return the odometry pose q_odom (3,) in the loop's frame."""
        return compose(self.T, q_odom) if np.any(self.T) else np.asarray(q_odom, dtype=float)

    def out_of(self, p):
        """Return a position p (2,) of the loop's frame in the odometry frame."""
        if not np.any(self.T):
            return np.asarray(p, dtype=float)
        return compose(inverse(self.T), [p[0], p[1], 0.0])[:2]

    def jump(self, q, expected, extra_distance=0.0, extra_angle=0.0):
        """
        Return (position jump m, heading jump rad) of q against the expected pose.

        Both in the loop's frame; (0, 0) unless the position is further than ``distance`` +
        ``extra_distance`` off or the heading further than ``angle`` + ``extra_angle``. The
        heading alone counts too: a reset near the odometry's origin moves the position
        less than ``distance`` but can turn the heading by any angle. The extras are what
        the robot can move beyond the model (RecentSpeeds: a command acting early or late
        is within them), so a turn the model did not foresee stays inside.
        """
        d = math.hypot(q[0] - expected[0], q[1] - expected[1])
        a = abs(wrap(q[2] - expected[2]))
        turned = a > self.angle + extra_angle
        if d > self.distance + extra_distance or turned:
            return d, (a if turned else 0.0)
        return 0.0, 0.0

    def take_up(self, q_odom, expected, drift=(0.0, 0.0, 0.0)):
        """
        Re-anchor so that the odometry pose q_odom maps onto the expected pose (loop frame).

        ``drift`` (3,): the world-frame velocity beyond the command (m/s, m/s, rad/s) with
        which ``refine`` carries the expected pose on (the observer's, as it was at the jump).
        """
        self.drift = np.array(drift, dtype=float)
        self.carried = np.array(expected, dtype=float)
        self.T = compose(self.carried, inverse(q_odom))
        self.estimates = [self.T.copy()]
        self.jumps += 1
