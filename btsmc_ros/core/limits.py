"""Velocity and acceleration limits for a real robot's command (0 disables a limit)."""

from dataclasses import dataclass


@dataclass
class Limits:
    """|v| <= v_max (m/s), |omega| <= omega_max (rad/s), rate limits in m/s^2 and rad/s^2."""

    v_max: float = 0.0
    omega_max: float = 0.0
    a_max: float = 0.0
    alpha_max: float = 0.0

    def apply(self, v, omega, v_prev, omega_prev, tau):
        """Return (v, omega, clipped) with every enabled limit applied."""
        clipped = False
        if self.a_max > 0.0 and tau > 0.0:
            v, c = _clamp(v, v_prev - self.a_max * tau, v_prev + self.a_max * tau)
            clipped |= c
        if self.alpha_max > 0.0 and tau > 0.0:
            omega, c = _clamp(omega, omega_prev - self.alpha_max * tau,
                              omega_prev + self.alpha_max * tau)
            clipped |= c
        if self.v_max > 0.0:
            v, c = _clamp(v, -self.v_max, self.v_max)
            clipped |= c
        if self.omega_max > 0.0:
            omega, c = _clamp(omega, -self.omega_max, self.omega_max)
            clipped |= c
        return v, omega, clipped

    def held_back(self, v_ask, omega_ask, v, omega, tau, samples=2.0):
        """
        Return True when the limits keep the command from what the law asked, for real.

        That is: (v, omega) sent is further from (v_ask, omega_ask) than ``samples``
        samples of the rate limit cover (any cut, where a channel has no rate limit). A
        rate limit trimming the noise of one sample to the next is not that; a speed
        limit, or a step the robot needs several samples for, is.
        """
        for ask, sent, rate in ((v_ask, v, self.a_max), (omega_ask, omega, self.alpha_max)):
            allow = rate * tau * samples if rate > 0.0 and tau > 0.0 else 0.0
            if abs(ask - sent) > allow + 1e-12:
                return True
        return False


def _clamp(x, lo, hi):
    if x < lo:
        return lo, True
    if x > hi:
        return hi, True
    return x, False
