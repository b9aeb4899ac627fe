"""
Adaptive barrier-function gain, one state machine per channel (Obeid et al. 2018).

Reaching phase: K = K_a(t), dK_a/dt = Kbar |s|, K_a(0) = K_a0, until |s| <= eps/2.
Barrier phase:  K = F / (eps - |s|)            ('definite', positive definite barrier)
           or   K = F |s| / (eps - |s|)        ('semidefinite').

In continuous time |s| never reaches eps in the barrier phase; sampled, it can. Then the
channel goes back to the reaching phase with K_a continuing from its last value. The gain
is capped at K_max. Both events are counted.
"""

import math

REACHING = 0
BARRIER = 1
PHASE_NAMES = ('reaching', 'barrier')


class _AdaptiveGain:
    """State shared by the adaptive gains: phase, reaching gain K_a, counters."""

    def reset(self):
        """Back to the reaching phase with K_a = K_a0; counters to zero."""
        self.phase = REACHING
        self.K_a = self.K_a0
        self.K = self.K_a0
        self.caps = 0
        self.exits = 0


class AdaptiveBarrierGain(_AdaptiveGain):
    """
    The gain of one channel.

    Parameters
    ----------
    adaptation_rate : float
        Kbar, the reaching-phase adaptation rate (gain units per unit |s| per second).
    K_a0 : float
        Initial reaching gain.
    F : float
        Barrier numerator (> 0).
    eps : float
        Error bound (> 0), in the channel's unit (m or rad).
    barrier : str
        'definite' or 'semidefinite'.
    K_max : float
        Gain cap; math.inf for none.

    """

    def __init__(self, adaptation_rate, K_a0, F, eps, barrier='definite', K_max=math.inf):
        if barrier not in ('definite', 'semidefinite'):
            raise ValueError(
                f"barrier must be 'definite' or 'semidefinite', got {barrier!r}")
        if not (eps > 0.0 and F > 0.0 and K_max > 0.0 and adaptation_rate >= 0.0):
            raise ValueError('need eps > 0, F > 0, K_max > 0, adaptation_rate >= 0')
        self.adaptation_rate = float(adaptation_rate)
        self.K_a0 = float(K_a0)
        self.F = float(F)
        self.eps = float(eps)
        self.semidefinite = barrier == 'semidefinite'
        self.K_max = float(K_max)
        self.reset()

    def update(self, s, tau):
        """Return the gain K for the sliding variable s at this sample (interval tau, s)."""
        a = abs(s)
        if self.phase == BARRIER and a >= self.eps:
            self.phase = REACHING
            self.exits += 1
        elif self.phase == REACHING and a <= 0.5 * self.eps:
            self.phase = BARRIER
        if self.phase == BARRIER:
            k = self.F / (self.eps - a)
            if self.semidefinite:
                k *= a
        else:
            k = self.K_a
            # Explicit Euler on dK_a/dt = Kbar |s|, capped so K_a cannot wind up.
            self.K_a = min(self.K_a + tau * self.adaptation_rate * a, self.K_max)
        if k >= self.K_max:
            k = self.K_max
            self.caps += 1
        self.K = k
        return k


class ClassicAdaptiveGain(_AdaptiveGain):
    """Classic adaptive SMC gain (the ASMC baseline): dK/dt = Kbar |s| for all time."""

    def __init__(self, adaptation_rate, K_a0, K_max=math.inf, **_unused):
        self.adaptation_rate = float(adaptation_rate)
        self.K_a0 = float(K_a0)
        self.K_max = float(K_max)
        self.reset()

    def update(self, s, tau):
        """Return the gain for this sample, then adapt."""
        k = self.K_a
        self.K_a = self.K_a + tau * self.adaptation_rate * abs(s)
        if self.K_a > self.K_max:
            self.K_a = self.K_max
        if k >= self.K_max:
            self.caps += 1
        self.K = k
        return k


class FixedGain(_AdaptiveGain):
    """A constant gain K_a0 (the fixed-gain baseline: no adaptation, no barrier)."""

    def __init__(self, K_a0, **_unused):
        self.K_a0 = float(K_a0)
        self.K_max = math.inf
        self.reset()

    def update(self, s, tau):
        """Return K_a0."""
        return self.K_a0
