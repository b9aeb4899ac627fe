"""
Numerical differentiators for theta_d (rad -> rad/s).

theta_d contains the switching terms, so it is differentiated numerically (never sgn
analytically): an unwrapped backward difference through a first-order low-pass filter
('filter'), or Levant's first-order robust exact differentiator ('levant').
"""

import math

from .model import wrap

METHODS = ('filter', 'levant', 'none')


class FilteredDifference:
    """Backward difference through a low-pass filter of time constant ``time_constant`` (s)."""

    def __init__(self, time_constant=0.02):
        if not time_constant >= 0.0:
            raise ValueError(f'time_constant must be >= 0 s, got {time_constant}')
        self.time_constant = float(time_constant)
        self.reset()

    def reset(self):
        """Forget the previous sample."""
        self.prev = None
        self.rate = 0.0

    def update(self, angle, tau):
        """Return the filtered rate of ``angle`` (rad/s) at this sample."""
        if self.prev is None or tau <= 0.0:
            self.prev = angle
            return self.rate
        raw = wrap(angle - self.prev) / tau
        self.prev = angle
        self.rate += tau / (self.time_constant + tau) * (raw - self.rate)
        return self.rate


class LevantDifferentiator:
    """
    First-order robust exact differentiator (Levant 1998), explicit Euler per sample.

    ``lipschitz`` bounds |d^2 theta_d / dt^2| (rad/s^2). Input is unwrapped internally.
    """

    def __init__(self, lipschitz=50.0, lambda0=1.1, lambda1=1.5):
        if not lipschitz > 0.0:
            raise ValueError(f'lipschitz must be > 0 rad/s^2, got {lipschitz}')
        self.lipschitz, self.lambda0, self.lambda1 = float(lipschitz), lambda0, lambda1
        self.reset()

    def reset(self):
        """Forget the state."""
        self.z0 = None
        self.z1 = 0.0
        self.unwrapped = 0.0
        self.prev = None

    def update(self, angle, tau):
        """Return the estimated rate (rad/s)."""
        if self.prev is None:
            self.prev = angle
            self.unwrapped = angle
            self.z0 = angle
            return 0.0
        self.unwrapped += wrap(angle - self.prev)
        self.prev = angle
        err = self.z0 - self.unwrapped
        sg = 1.0 if err > 0.0 else -1.0 if err < 0.0 else 0.0
        lip = self.lipschitz
        z0_dot = -self.lambda1 * math.sqrt(lip * abs(err)) * sg + self.z1
        self.z1 += -tau * self.lambda0 * lip * sg
        self.z0 += tau * z0_dot
        return self.z1


class ZeroRate:
    """No feed-forward: thetad_dot = 0."""

    def reset(self):
        """Nothing to forget."""

    def update(self, angle, tau):
        """Return 0."""
        return 0.0


def make_differentiator(method, time_constant=0.02, lipschitz=50.0):
    """Build the theta_d differentiator named by ``method`` (one of METHODS)."""
    if method == 'filter':
        return FilteredDifference(time_constant)
    if method == 'levant':
        return LevantDifferentiator(lipschitz)
    if method == 'none':
        return ZeroRate()
    raise ValueError(f'theta_d rate method must be one of {METHODS}, got {method!r}')
