"""
Barrier sliding mode controller (SPEC section 4).

Sliding variables and control law, with f_hat from the learning observer:

    s1 = x - x_d,  s2 = y - y_d
    u1 = xd_dot - f1_hat - K(t, s1) sw(s1)
    u2 = yd_dot - f2_hat - K(t, s2) sw(s2)
    theta_d = atan2(u2, u1),  v = hypot(u1, u2)
    s3 = wrap(theta - theta_d)
    omega = thetad_dot - f3_hat - K(t, s3) sw(s3)

The paper writes v = u1 / cos(theta_d); that equals hypot(u1, u2) but is singular at
u1 = 0, so hypot is used. thetad_dot comes from a numerical differentiator.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from .limits import Limits
from .model import wrap
from .switching import MODES, switching_term


# Layout of the controller_state topic (std_msgs/Float64MultiArray), one definition for
# the node that writes it and the report that reads it.
STATE_FIELDS = ('stamp', 's1', 's2', 's3', 'theta_d', 'thetad_dot', 'K1', 'K2', 'K3',
                'phase1', 'phase2', 'phase3', 'v', 'omega', 'f1_hat', 'f2_hat', 'f3_hat',
                'xd', 'yd', 'clipped')


@dataclass
class ControlOutput:
    """One control step's result: the command and what produced it."""

    v: float
    omega: float
    s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    theta_d: float = 0.0
    thetad_dot: float = 0.0
    K: np.ndarray = field(default_factory=lambda: np.zeros(3))
    phase: tuple = (0, 0, 0)
    clipped: bool = False


class BarrierSMC:
    """
    The barrier SMC (or, with ClassicAdaptiveGain, the ASMC baseline).

    Parameters
    ----------
    gains : sequence of 3 gain objects
        One per channel (x, y, theta), e.g. AdaptiveBarrierGain.
    switching : str
        'implicit', 'sign' or 'sat' (see switching.py).
    phi : float
        Boundary-layer width for 'sat' (m or rad).
    rate : object
        theta_d differentiator with ``update(angle, tau)`` (differentiator.py).
    limits : Limits
        Optional velocity and acceleration limits.

    """

    def __init__(self, gains, switching, phi, rate, limits=None):
        if switching not in MODES:
            raise ValueError(f'switching mode must be one of {MODES}, got {switching!r}')
        self.gains = list(gains)
        self.switching = switching
        self.phi = float(phi)
        self.rate = rate
        self.limits = limits or Limits()
        self.reset()

    def reset(self):
        """Gains back to the reaching phase, differentiator and last command cleared."""
        for g in self.gains:
            g.reset()
        self.rate.reset()
        self.v_prev = 0.0
        self.omega_prev = 0.0
        self.clips = 0

    @property
    def gain_caps(self):
        """Count the samples at which any channel's gain hit K_max."""
        return sum(g.caps for g in self.gains)

    @property
    def barrier_exits(self):
        """Count the times any channel's |s| reached eps in the barrier phase."""
        return sum(g.exits for g in self.gains)

    def compute(self, q, ref, f_hat, tau):
        """Return the ControlOutput for state q (3,), ReferenceSample ref, f_hat (3,), tau (s)."""
        sw, phi = self.switching, self.phi
        gx, gy, gth = self.gains
        s1 = q[0] - ref.pos[0]
        s2 = q[1] - ref.pos[1]
        k1 = gx.update(s1, tau)
        k2 = gy.update(s2, tau)
        u1 = ref.vel[0] - f_hat[0] - switching_term(sw, k1, s1, tau, phi)
        u2 = ref.vel[1] - f_hat[1] - switching_term(sw, k2, s2, tau, phi)
        theta_d = math.atan2(u2, u1)
        v = math.hypot(u1, u2)
        thetad_dot = self.rate.update(theta_d, tau)
        s3 = wrap(q[2] - theta_d)
        k3 = gth.update(s3, tau)
        omega = thetad_dot - f_hat[2] - switching_term(sw, k3, s3, tau, phi)
        v, omega, clipped = self.limits.apply(v, omega, self.v_prev, self.omega_prev, tau)
        self.clips += clipped
        self.v_prev, self.omega_prev = v, omega
        return ControlOutput(v, omega, np.array([s1, s2, s3]), theta_d, thetad_dot,
                             np.array([k1, k2, k3]), (gx.phase, gy.phase, gth.phase), clipped)
