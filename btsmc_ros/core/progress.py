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
  path by moving along it, so slowing down would make that worse (docs/method.md 6.5).
  While the wheels have the speed to keep up and catch up (``able``: the limits' headroom
  net of the disturbance the observer has learned) and the reference is on schedule within
  the band, the barrier starts at ``keep_time`` eps instead: a lag the robot can make up
  (a push's onset) is made up on the clock, not turned into a lasting delay;
- r_catch = 1 + catch_up * lag, within [0, r_max]: behind the nominal schedule (lag = t - s
  > 0) and with room, the reference runs faster to catch up (the barrier scales it down as
  the error grows); ahead of it (r is rate-limited, so catching up overshoots a little),
  slower, so s returns to the clock.

r changes at most ``rate`` per second, so the reference's velocity feed-forward (scaled by
r) stays smooth. With all three at 1 the reference runs on the clock, as without it.

A reference that waits helps only a robot that comes. When the barrier has held the rate
at ``r_min`` for ``release`` s and the robot is all the same further than 2 eps from the
curve behind the waiting point, and further than when the wait began (a push the wheels
cannot beat carries it off sideways), the barrier lets go (``released``): the
reference runs on the clock, and catches up, until the robot is within eps of the point
again. On a closed curve the clock brings the point back round to a robot that cannot go
to it; a robot that stays on the curve, however late, is waited for.
"""

import math

# Share of eps off the curve that releases the barrier: at one eps a robot that holds the
# curve at the edge of the band (a 250 ms servo under the push) would be let go.
RELEASE_OFF = 2.0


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
    keep_time : float
        Share of eps of along-track lag below which the reference is not slowed while the
        robot is ``able`` to keep up (0..; at or below ``free``: as when it is not).
    release : float
        Time at ``r_min`` (s) after which a robot 2 eps off the curve, and further than
        when the wait began, releases the barrier (0: never).

    """

    def __init__(self, eps, free=0.3, headroom=0.9, r_max=1.2, catch_up=0.5, rate=2.0,
                 r_min=0.3, keep_time=1.0, release=0.0):
        self.eps, self.free, self.headroom = float(eps), float(free), float(headroom)
        self.r_min, self.keep_time = float(r_min), float(keep_time)
        self.release = float(release)
        self.r_max, self.catch_up, self.rate = float(r_max), float(catch_up), float(rate)
        self.reset()

    def reset(self):
        """Back to the start of the trajectory, on the clock."""
        self.s = 0.0      # the reference's time (s)
        self.r = 1.0      # its rate
        self.lag = 0.0    # nominal time minus s (s)
        self.why = ''     # what slows it: 'limits', 'error', or '' (on time, catching up or
        #                   released)
        self.able = False  # the wheels can keep up and catch up (the later barrier applies)
        self.nominal = None  # the clock's trajectory time at the last advance
        self.released = False  # carried off the curve at r_min: on the clock until back
        self.releases = 0      # how often
        self.floor = None      # (clock time, m off the curve) when the barrier reached r_min
        self.track = 1.0       # the barrier's last value

    @property
    def watching(self):
        """Return True while :meth:`advance` needs ``apart`` (at r_min, or released)."""
        return self.release > 0.0 and (self.released or self.floor is not None
                                       or self.track <= self.r_min)

    def feasible(self, ref, limits):
        """Largest rate at which ReferenceSample ref keeps within the limits' headroom."""
        r = math.inf
        if limits.v_max > 0.0 and ref.speed > 1e-9:
            r = min(r, self.headroom * limits.v_max / ref.speed)
        turn = abs(ref.heading_rate)
        if limits.omega_max > 0.0 and turn > 1e-9:
            r = min(r, self.headroom * limits.omega_max / turn)
        return r

    def net_rate(self, ref, limits, f_hat):
        """
        Return the largest rate the wheels can give ref with the load f_hat taking its share.

        ``f_hat`` (3,) is the world-frame velocity the disturbance adds (m/s, m/s, rad/s).
        The wheels must supply r v_d - f; within headroom v_max that is
        r <= (sqrt(H^2 - f_across^2) + f_along) / |v_d| (0 where the load across the path
        alone takes more than H), and likewise for the turn rate. inf without limits.
        """
        f = (0.0, 0.0, 0.0) if f_hat is None else f_hat
        r = math.inf
        if limits.v_max > 0.0 and ref.speed > 1e-9:
            h = self.headroom * limits.v_max
            c, s = ref.vel[0] / ref.speed, ref.vel[1] / ref.speed
            along, across = f[0] * c + f[1] * s, -f[0] * s + f[1] * c
            r = 0.0 if abs(across) >= h else max(
                0.0, (math.sqrt(h * h - across * across) + along) / ref.speed)
        turn = ref.heading_rate
        if limits.omega_max > 0.0 and abs(turn) > 1e-9:
            help_turn = f[2] if turn > 0.0 else -f[2]  # the load's yaw rate along the turn
            r = min(r, max(0.0, (self.headroom * limits.omega_max + help_turn) / abs(turn)))
        return r

    def tracking(self, error, able=False):
        """
        Return the barrier on an along-track lag (m): 1 within free eps, r_min at eps.

        ``able``: the robot can keep up; the barrier then starts at keep_time eps (as wide).
        """
        e0 = max(self.free, self.keep_time if able else 0.0) * self.eps
        if error <= e0:
            return 1.0
        span = (1.0 - self.free) * self.eps
        return max(self.r_min, 1.0 - (1.0 - self.r_min) * (error - e0) / span)

    def advance(self, nominal, error, ref, limits, f_hat=None, apart=None):
        """
        Advance the reference's time to the clock's ``nominal`` (s since the start); return it.

        ``error`` how far the robot is behind the reference along it (m, >= 0), ``ref`` the
        ReferenceSample at the current s (for its speed and turn rate), ``limits`` the
        law's Limits, ``f_hat`` (3,) the disturbance estimate (world frame; None: none),
        ``apart`` (m from the point, m from the curve behind it; None: not measured) while
        :attr:`watching`.
        """
        # Never back: a late sample can follow a step coasted ahead of its stamp.
        tau = 0.0 if self.nominal is None else max(nominal - self.nominal, 0.0)
        self.nominal = nominal if self.nominal is None else self.nominal + tau
        feas = self.feasible(ref, limits)
        # Able: room to keep up and to catch up (r_max), and not yet behind by more time
        # than the band covers at this speed (after that the curve comes first).
        self.able = self.net_rate(ref, limits, f_hat) >= self.r_max and (
            ref.speed <= 1e-9 or self.lag * ref.speed < self.eps)
        track = 1.0 if self.released else self.tracking(error, self.able)
        self.track = track
        self._watch_floor(track, apart)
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

    def _watch_floor(self, track, apart):
        """Release the barrier: ``release`` s at r_min, 2 eps off the curve and further."""
        if apart is None:
            self.floor = None if track > self.r_min else self.floor
            return
        if self.released:
            if apart[0] < self.eps:
                self.released = False
            return
        if track > self.r_min:
            self.floor = None
            return
        if self.floor is None:
            self.floor = (self.nominal, apart[1])
        elif (self.nominal - self.floor[0] >= self.release
              and apart[1] > RELEASE_OFF * self.eps
              and apart[1] > self.floor[1]):
            self.released, self.floor = True, None
            self.releases += 1


def curve_distance(reference, q, s, back, spacing):
    """
    Return the distance (m) of position q from ``reference``'s curve over times [s - back, s].

    Sampled every ``spacing`` s of the reference's own time (at most 400 samples, the
    spacing widened to fit), from no earlier than time 0.
    """
    start = max(0.0, s - back)
    n = max(2, min(400, int(math.ceil((s - start) / max(spacing, 1e-6))) + 1))
    best = math.inf
    for k in range(n):
        p = reference.sample(start + (s - start) * k / (n - 1)).pos
        best = min(best, math.hypot(q[0] - p[0], q[1] - p[1]))
    return best
