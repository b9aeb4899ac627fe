"""
What the tracking loop needs of a control law: the one interface every law implements.

The barrier SMC (controller.py) and the Kanayama baselines (baselines.py) are both used
through it, so the loop, the simulation and the zoo never ask which law they run.
"""

from typing import Protocol, runtime_checkable

from .limits import Limits


@runtime_checkable
class TrackingLaw(Protocol):
    """
    A law from the pose and the reference to (v, omega) within its limits.

    Attributes
    ----------
    limits : Limits
        Applied to every command; changed in place at run time (factory.apply_dynamic).
    gains : sequence
        The adaptive gains (each with ``K`` and ``K_max``); empty for a law without.
    v_prev, omega_prev : float
        The command last sent (m/s, rad/s), from which the rate limits count.
    clips, gain_caps, barrier_exits : int
        Events counted since reset(): limited commands, gains that hit K_max, exits from
        the barrier phase (0 for a law without such phases).

    """

    limits: Limits
    gains: tuple
    v_prev: float
    omega_prev: float
    clips: int
    gain_caps: int
    barrier_exits: int

    def compute(self, q, ref, f_hat, tau):
        """Return the ControlOutput for pose q (3,), ReferenceSample ref, f_hat (3,), tau (s)."""

    def reset(self):
        """Forget everything: gains, integrals, filters, the last command, the counts."""

    def restart(self):
        """Start from rest, keeping what was learned (gains, an integral)."""

    def hold(self, v=0.0, omega=0.0):
        """Take (v, omega) as the command sent, by someone else (a stop, a goal hold)."""
