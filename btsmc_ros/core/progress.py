"""
Progress control: the reference's own time, slowed when the robot cannot keep up. No ROS.

A trajectory tracker is told where to be *when*. When the trajectory asks for more than
the robot's limits allow (a speed above v_max, a turn rate above omega_max), or a
disturbance takes more than the limits leave, every law falls behind the moving point and
cuts across the curve to catch it. The freedom left is the reference's timing: the loop
follows the trajectory at its own time s, advanced at a rate r in [0, r_max] per second of
clock (docs/method.md, section 6.5):

    ds/dt = r,   r = min(r_feasible, r_track r_catch)

- r_feasible: the largest rate at which the reference's speed and turn rate stay within
  ``headroom`` of the limits (|v_d| r <= headroom v_max, |omega_d| r <= headroom omega_max);
- r_track, a barrier on progress: 1 while the robot is less than ``free`` eps behind the
  point along the path, falling to ``r_min`` as it falls eps behind: the reference waits
  for the robot, but never stands still (a robot that cannot reach a standing point would
  wait for ever). Only the along-track lag counts: a unicycle pushed sideways holds its
  path by moving along it, so slowing down would make that worse (docs/method.md 6.5);
- r_catch = 1 + catch_up * lag, within [0, r_max]: behind the nominal schedule (lag = t - s
  > 0) and with room, the reference runs faster to catch up (the barrier scales it down as
  the error grows); ahead of it (r is rate-limited, so catching up overshoots a little),
  slower, so s returns to the clock.

r changes at most ``rate`` per second, so the reference's velocity feed-forward (scaled by
r) stays smooth. With all three at 1 the reference runs on the clock, as without it.
"""

import math


class Progress:
    """
    The reference's time and its rate.

    Parameters
    ----------
    eps : float
        Error band (m): the barrier stops progress at |e| = eps.
    free : float
        Share of eps of along-track lag below which progress is not slowed (0..1).
    headroom : float
        Share of the limits the reference may ask for (0..1].
    r_max : float
        Largest rate, to catch up (>= 1).
    catch_up : float
        Rate added per second of lag (1/s).
    rate : float
        Largest change of r per second (1/s).
    r_min : float
        Rate the barrier slows to when the robot is eps behind.

    """

    def __init__(self, eps, free=0.3, headroom=0.9, r_max=1.2, catch_up=0.5, rate=2.0,
                 r_min=0.3):
        self.eps, self.free, self.headroom = float(eps), float(free), float(headroom)
        self.r_min = float(r_min)
        self.r_max, self.catch_up, self.rate = float(r_max), float(catch_up), float(rate)
        self.reset()

    def reset(self):
        """Back to the start of the trajectory, on the clock."""
        self.s = 0.0      # the reference's time (s)
        self.r = 1.0      # its rate
        self.lag = 0.0    # nominal time minus s (s)
        self.why = ''     # what slows it: 'limits', 'error', or '' (on time or catching up)
        self.nominal = None  # the clock's trajectory time at the last advance

    def feasible(self, ref, limits):
        """Largest rate at which ReferenceSample ref keeps within the limits' headroom."""
        r = math.inf
        if limits.v_max > 0.0 and ref.speed > 1e-9:
            r = min(r, self.headroom * limits.v_max / ref.speed)
        turn = abs(ref.heading_rate)
        if limits.omega_max > 0.0 and turn > 1e-9:
            r = min(r, self.headroom * limits.omega_max / turn)
        return r

    def tracking(self, error):
        """Return the barrier on an along-track lag (m): 1 within free eps, r_min at eps."""
        e0 = self.free * self.eps
        if error <= e0:
            return 1.0
        return max(self.r_min, 1.0 - (1.0 - self.r_min) * (error - e0) / (self.eps - e0))

    def advance(self, nominal, error, ref, limits):
        """
        Advance the reference's time to the clock's ``nominal`` (s since the start); return it.

        ``error`` how far the robot is behind the reference along it (m, >= 0), ``ref`` the
        ReferenceSample at the current s (for its speed and turn rate), ``limits`` the
        law's Limits.
        """
        # Never back: a late sample can follow a step coasted ahead of its stamp.
        tau = 0.0 if self.nominal is None else max(nominal - self.nominal, 0.0)
        self.nominal = nominal if self.nominal is None else self.nominal + tau
        feas = self.feasible(ref, limits)
        track = self.tracking(error)
        # Behind: faster; ahead (after catching up, r comes down at a bounded rate): slower.
        catch = min(self.r_max, max(0.0, 1.0 + self.catch_up * self.lag))
        target = min(feas, track * catch)
        self.why = 'limits' if feas < min(track * catch, 1.0) else (
            'error' if track * catch < 1.0 else '')
        step = self.rate * tau
        self.r = min(max(target, self.r - step), self.r + step, self.r_max)
        self.r = max(self.r, 0.0)
        self.s += self.r * tau
        self.lag = nominal - self.s
        return self.s
