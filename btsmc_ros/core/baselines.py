"""
Baselines the paper compares against (SPEC section 5).

- TLO: LearningObserver with K3 = 0 (observer.py).
- ASMC: BarrierSMC with ClassicAdaptiveGain (barrier_gain.py), no barrier.
- No observer: NullObserver (observer.py).
- Kanayama (1990) kinematic tracking law, here.
"""

import math

import numpy as np

from .controller import ControlOutput
from .limits import Limits
from .model import wrap


def kanayama_law(q, ref, k_x, k_y, k_th):
    """
    Kanayama's law; return (v, omega, (e_x, e_y, e_th)).

    Body-frame errors of the reference pose (x_r, y_r, th_r) seen from the robot:
    e_x = cos th dx + sin th dy, e_y = -sin th dx + cos th dy, e_th = wrap(th_r - th),
    with dx = x_r - x, dy = y_r - y. Then
    v = v_r cos e_th + k_x e_x, omega = omega_r + v_r (k_y e_y + k_th sin e_th).
    """
    th = q[2]
    dx, dy = ref.pos[0] - q[0], ref.pos[1] - q[1]
    c, s = math.cos(th), math.sin(th)
    e_x = c * dx + s * dy
    e_y = -s * dx + c * dy
    e_th = wrap(ref.heading - th)
    v_r, w_r = ref.speed, ref.heading_rate
    v = v_r * math.cos(e_th) + k_x * e_x
    omega = w_r + v_r * (k_y * e_y + k_th * math.sin(e_th))
    return v, omega, (e_x, e_y, e_th)


class Kanayama:
    """Kanayama's controller with the BarrierSMC interface (f_hat is not used)."""

    def __init__(self, k_x=5.0, k_y=25.0, k_th=10.0, limits=None):
        self.k_x, self.k_y, self.k_th = float(k_x), float(k_y), float(k_th)
        self.limits = limits or Limits()
        self.reset()

    gain_caps = 0
    barrier_exits = 0

    def reset(self):
        """Clear the last command."""
        self.v_prev = 0.0
        self.omega_prev = 0.0
        self.clips = 0

    def compute(self, q, ref, f_hat, tau):
        """Return the ControlOutput; s holds the world-frame errors against the path heading."""
        v, omega, _ = kanayama_law(q, ref, self.k_x, self.k_y, self.k_th)
        v, omega, clipped = self.limits.apply(v, omega, self.v_prev, self.omega_prev, tau)
        self.clips += clipped
        self.v_prev, self.omega_prev = v, omega
        s = np.array([q[0] - ref.pos[0], q[1] - ref.pos[1], wrap(q[2] - ref.heading)])
        return ControlOutput(v, omega, s, ref.heading, ref.heading_rate, np.zeros(3),
                             (0, 0, 0), clipped)
