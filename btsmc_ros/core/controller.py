"""
Barrier sliding mode controller: the paper's law and the real-robot form of it.

Sliding variables and position channels, with f_hat from the learning observer:

    s1 = x - x_d,  s2 = y - y_d
    u_i = xd_dot_i - f_hat_i - k_p s_i - K(t, s_i) sw(s_i)          (i = 1, 2)

``theta_d = 'full'`` is the paper's law as written (k_p = 0 there):

    theta_d = atan2(u2, u1),  v = hypot(u1, u2)

except where |u| falls below SPEED_FLOOR (a path's start and goal, at rest): there the
reference's direction t_r is blended in, theta_d = atan2(u + beta t_r), beta = SPEED_FLOOR -
|u|, and v = u along theta_d, so that a vanishing u does not turn the robot round.

``theta_d = 'smooth'`` forms the desired heading from the smooth part only, so that the
switching terms never turn it, and puts the whole (u1, u2) into a signed speed along
the heading (a robot that overshoots backs up instead of turning round):

    a_i = xd_dot_i - f_hat_i - k_p s_i,   theta_d = atan2(a2, a1)
    v = u1 cos(theta) + u2 sin(theta)

(with ``k_lat`` set, k_p acts on the part of s along the reference's direction and k_lat on
the part across it, which is what turns the heading back onto a path.)

Heading channel, both forms:

    s3 = wrap(theta - theta_d)
    omega = thetad_dot - f3_hat - k_theta s3 - K(t, s3) sw(s3)

thetad_dot comes from a numerical differentiator of theta_d ('filter', 'levant'), or,
for the smooth form, analytically ('analytic'): d/dt atan2(a2, a1) with
a_dot = xd_ddot - k_p (p_dot - xd_dot), p_dot estimated as v h(theta) + f_hat.
Nothing measured is differenced, so odometry noise is not amplified by 1/tau.

Anti-windup: while the previous command was limited, the gains do not adapt
(``freeze_when_limited``); the limits themselves are applied last (limits.py).
"""

from dataclasses import dataclass, field
import math

import numpy as np

from .limits import Limits
from .model import wrap
from .references import ReferenceSample
from .switching import MODES, switching_term

THETA_D_FORMS = ('full', 'smooth')
SPEED_FLOOR = 0.05  # m/s: below this |w| the path tangent steers the desired heading

# Layout of the controller_state topic (std_msgs/Float64MultiArray), one definition for
# the node that writes it and the report that reads it.
STATE_FIELDS = ('stamp', 's1', 's2', 's3', 'theta_d', 'thetad_dot', 'K1', 'K2', 'K3',
                'phase1', 'phase2', 'phase3', 'v', 'omega', 'f1_hat', 'f2_hat', 'f3_hat',
                'xd', 'yd', 'clipped')


def integrated_shift(z, ref, p, k_i, tau, i_max):
    """
    Return the integral shift z (m, shape (2,)) after one step of dz/dt = k_i (p_d - p).

    ref the ReferenceSample (p_d its position), p the position integrated (m, shape (2,)),
    k_i (1/s), tau (s); |z| bounded by i_max (m). Both laws' position integrals.
    """
    z = z + tau * k_i * (np.asarray(ref.pos[:2], dtype=float) - p)
    n = float(np.hypot(*z))
    return z * (i_max / n) if n > i_max else z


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
    clipped: bool = False    # a limit changed the command (anti-windup, counts)
    held_back: bool = False  # ... by more than trimming noise (health: Limits.held_back)


def reachable(fb, s, acc_max):
    """
    Limit a feedback rate fb on an error s to what an acceleration limit can stop in time.

    A robot that may change its rate by at most acc_max (per second) can remove an
    error s without overshoot only at rates up to sqrt(2 acc_max |s|); a larger
    correction overshoots and, with the rate limit in the loop, becomes a limit cycle.
    Half that braking distance is kept for the delay. acc_max = 0: no limit.
    """
    if acc_max <= 0.0:
        return fb
    cap = math.sqrt(acc_max * abs(s))
    return max(-cap, min(cap, fb))


class BarrierSMC:
    """
    The barrier SMC (or, with ClassicAdaptiveGain / FixedGain, the ASMC / fixed baselines).

    Parameters
    ----------
    gains : sequence of 3 gain objects
        One per channel (x, y, theta), e.g. AdaptiveBarrierGain.
    switching : str
        'implicit', 'sign' or 'sat' (see switching.py).
    phi : float
        Boundary-layer width for 'sat' (m or rad).
    rate : object or None
        theta_d differentiator with ``update(angle, tau)`` (differentiator.py); None for
        the analytic rate of the smooth form.
    limits : Limits
        Optional velocity and acceleration limits.
    theta_d : str
        'full' (the paper's) or 'smooth' (see the module docstring).
    k_p : float
        Linear position gain (1/s).
    k_lat : float
        Smooth form: the gain on the part of s (and of its rate) across the reference's
        direction, through which the heading corrects a lateral error (1/s); negative:
        k_p. k_p stays on the part along it.
    k_lat_lag : float
        Smooth form: a k_lat above k_p is lowered as the turn's response time grows, to
        min(k_lat, max(k_p, k_lat_lag / turn_lag)) with ``turn_lag`` (s) the command
        model's delay plus its lag of omega, which the tracking loop sets each step
        (fitted while driving, or configured): a stiffer lateral loop rang behind a
        250-300 ms servo. 0 = k_lat whatever the lag (s).
    k_lat_paths : bool
        Smooth form: k_lat only while ``to_rest`` is set (a path, whose corners and end
        leave a cross-track error that must be gone on arrival), k_p on a trajectory.
    k_theta : float
        Linear heading gain (1/s).
    max_slope : float
        Largest slope K / phi of the 'sat' boundary layer (1/s); 0 = no bound. The layer
        widens to K / max_slope when the gain grows, so the loop gain stays one that a
        robot with lag and delay can follow.
    freeze_when_limited : bool
        Hold the gains while the last command was limited (anti-windup).
    reverse : bool
        Smooth form: drive backwards when w points back along the path, instead of
        turning round (hysteresis of SPEED_FLOOR / 2).
    stop_fade : float
        Smooth form, while ``to_rest`` is set (the tracking loop sets it on a path, which
        starts and ends at rest): below this reference speed (m/s) the part of the
        direction across the path, and the heading rate with it, is scaled by
        max(speed, |w|) / stop_fade. As the reference stops, a few mm of error across it
        would otherwise turn the heading by tens of degrees with no travel left to take
        it out; a robot far off (|w| above stop_fade) is still turned toward the path.
        0 = off.

    """

    def __init__(self, gains, switching, phi, rate, limits=None, theta_d='full', k_p=0.0,
                 k_lat=-1.0, k_theta=0.0, max_slope=0.0, freeze_when_limited=False, reverse=True,
                 split=False, along_floor=0.0, k_i=0.0, i_max=0.0, stop_fade=0.0,
                 k_lat_lag=0.0, k_lat_paths=False, k_i_path=-1.0):
        if switching not in MODES:
            raise ValueError(f'switching mode must be one of {MODES}, got {switching!r}')
        if theta_d not in THETA_D_FORMS:
            raise ValueError(f'theta_d must be one of {THETA_D_FORMS}, got {theta_d!r}')
        if rate is None and theta_d != 'smooth':
            raise ValueError("the analytic theta_d rate needs theta_d='smooth'")
        self.gains = list(gains)
        self.switching = switching
        self.phi = float(phi)
        self.rate = rate
        self.limits = limits or Limits()
        self.theta_d_form = theta_d
        self.k_p, self.k_theta = float(k_p), float(k_theta)
        self.k_lat = self.k_p if k_lat < 0.0 else float(k_lat)
        self.k_lat_lag, self.k_lat_paths = float(k_lat_lag), bool(k_lat_paths)
        self.turn_lag = 0.0   # s: the command model's delay + lag of omega (the loop's)
        self.k_lat_now = self.k_lat  # the lateral gain of the last step
        self.max_slope = float(max_slope)
        self.freeze_when_limited = bool(freeze_when_limited)
        self.reverse = bool(reverse)
        self.split = bool(split)
        self.along_floor = float(along_floor)
        self.k_i, self.i_max = float(k_i), float(i_max)
        self.k_i_path = self.k_i if k_i_path < 0.0 else float(k_i_path)
        self.i_noise = np.zeros(2)  # m: the noise the loop takes out of q for the integral
        self.stop_fade = float(stop_fade)
        self.to_rest = False  # the reference is a path (ends at rest): stop_fade acts
        self.fade = 1.0       # the last step's scale of the sideways part
        self.reset()

    def reset(self):
        """Gains back to the reaching phase, differentiator and last command cleared."""
        for g in self.gains:
            g.reset()
        self.clips = 0
        self.z = np.zeros(2)
        self.restart()

    def restart(self):
        """From rest, keeping what was adapted (the gains): after a gap in the odometry."""
        self.hold(0.0, 0.0)  # zero as the last command, the differentiator started again
        self.sigma = 1.0
        self.floored = None  # the path tangent while the along-track floor holds w

    def hold(self, v=0.0, omega=0.0):
        """
        Record a command sent by someone else (a stop, a turn): the rate limits start from it.

        The theta_d differentiator starts again: its last theta_d is from before the law
        stopped running, and a turn in place since would be taken for a jump of theta_d.
        """
        self.v_prev, self.omega_prev = float(v), float(omega)
        self.limited = False
        if self.rate is not None:
            self.rate.reset()
        self.theta_d_prev = None

    @property
    def gain_caps(self):
        """Count the samples at which any channel's gain hit K_max."""
        return sum(g.caps for g in self.gains)

    @property
    def barrier_exits(self):
        """Count the times any channel's |s| reached eps in the barrier phase."""
        return sum(g.exits for g in self.gains)

    def _switch(self, K, s, tau):
        phi = self.phi
        if self.switching == 'sat' and self.max_slope > 0.0:
            phi = max(phi, K / self.max_slope)
        return switching_term(self.switching, K, s, tau, phi)

    @staticmethod
    def _gain(g, s, tau, frozen):
        # A frozen gain still changes phase with |s|; it only stops integrating.
        return g.update(s, 0.0 if frozen else tau)

    def compute(self, q, ref, f_hat, tau):
        """Return the ControlOutput for state q (3,), ReferenceSample ref, f_hat (3,), tau (s)."""
        gx, gy, gth = self.gains
        frozen = self.freeze_when_limited and self.limited
        self.k_lat_now = self._lateral_gain()
        k_i = self.k_i_path if self.to_rest else self.k_i
        if k_i > 0.0:
            ref = self._integral(q, ref, tau, k_i)
        s1 = q[0] - ref.pos[0]
        s2 = q[1] - ref.pos[1]
        k1 = self._gain(gx, s1, tau, frozen)
        k2 = self._gain(gy, s2, tau, frozen)
        w1, w2 = self._switch(k1, s1, tau), self._switch(k2, s2, tau)
        if self.theta_d_form == 'full':
            u1 = ref.vel[0] - f_hat[0] - self.k_p * s1 - w1
            u2 = ref.vel[1] - f_hat[1] - self.k_p * s2 - w2
            v = math.hypot(u1, u2)
            beta = SPEED_FLOOR - v
            if beta > 0.0:
                # Where u vanishes (a path's start and its goal, at rest) its direction is
                # the noise's: a robot 0.1 mm ahead would be turned round at the gains'
                # cap. The reference's direction is blended in, and v is u along theta_d
                # (backwards when ahead).
                t1, t2 = self._tangent(q, ref)
                theta_d = math.atan2(u2 + beta * t2, u1 + beta * t1)
                v = u1 * math.cos(theta_d) + u2 * math.sin(theta_d)
            else:
                theta_d = math.atan2(u2, u1)
            a1 = a2 = 0.0
            tangent = None
        else:
            c, s = math.cos(q[2]), math.sin(q[2])
            f_dir = f_hat
            if self.split:
                # Only the sideways part of f_hat turns the heading; the part along the
                # heading is a speed the wheels add (or lose) and goes into v alone.
                lat = -f_hat[0] * s + f_hat[1] * c
                f_dir = (-lat * s, lat * c)
            # The reference's direction, once per step: the heading's direction and its rate.
            tangent = self._tangent(q, ref)
            a1, a2 = self._smooth_direction(q, ref, f_dir, s1, s2, tangent)
            theta_d = math.atan2(a2, a1)
            # Along the heading: the correction no larger than the robot can brake from.
            e_along = s1 * c + s2 * s
            fb_along = (self.k_p * s1 + w1) * c + (self.k_p * s2 + w2) * s
            v = (ref.vel[0] - f_hat[0]) * c + (ref.vel[1] - f_hat[1]) * s - reachable(
                fb_along, e_along, self.limits.a_max)
        if self.rate is None:
            thetad_dot = self._analytic_rate(q, ref, f_hat, a1, a2, tangent)
        else:
            thetad_dot = self.rate.update(theta_d, tau)
        self.theta_d_prev = theta_d
        s3 = wrap(q[2] - theta_d)
        k3 = self._gain(gth, s3, tau, frozen)
        fb = self.k_theta * s3 + self._switch(k3, s3, tau)
        if self.theta_d_form == 'smooth':
            fb = reachable(fb, s3, self.limits.alpha_max)
        omega = thetad_dot - f_hat[2] - fb
        ask = (v, omega)
        v, omega, clipped = self.limits.apply(v, omega, self.v_prev, self.omega_prev, tau)
        self.clips += clipped
        self.limited = clipped
        self.v_prev, self.omega_prev = v, omega
        return ControlOutput(v, omega, np.array([s1, s2, s3]), theta_d, thetad_dot,
                             np.array([k1, k2, k3]), (gx.phase, gy.phase, gth.phase), clipped,
                             clipped and self.limits.held_back(*ask, v, omega, tau))

    def _integral(self, q, ref, tau, k_i):
        """
        Integral sliding surface s = e + k_i int e on x, y: the reference shifted by z.

        dz/dt = -k_i e (world frame), |z| <= i_max, held while the last command was
        limited (anti-windup). What a position integral does that the observer does not:
        it removes the error the observer's lag leaves under a load that turns with the
        robot. ``k_i`` is k_i_path on a path (``to_rest``); e less ``i_noise`` (m, set by
        the loop with control.i_state: filtered), so that odometry noise is not integrated.
        """
        if not self.limited:
            self.z = integrated_shift(self.z, ref, q[:2] - self.i_noise, k_i, tau, self.i_max)
        return ReferenceSample(ref.t, ref.pos + self.z, ref.vel, ref.acc)

    def _smooth_direction(self, q, ref, f_hat, s1, s2, tangent):
        """
        Return the direction (a1, a2) the heading should take: sigma w + beta t_r.

        w = xd_dot - f_hat - k_p s is the velocity the wheels must add; the robot faces
        along it, or against it (sigma = -1, driving backwards) when w points back along
        the path (a push from behind faster than the reference). Where |w| falls below
        SPEED_FLOOR the path tangent t_r (``tangent``, from _tangent) is blended in, so
        that a vanishing w does not leave the heading to the noise.
        """
        t1, t2 = tangent
        g1, g2 = self._feedback(s1, s2, t1, t2)
        w1 = ref.vel[0] - f_hat[0] - g1
        w2 = ref.vel[1] - f_hat[1] - g2
        sp = math.hypot(ref.vel[0], ref.vel[1])
        along = w1 * t1 + w2 * t2
        # Ahead of the reference: the along-track error slows the robot through v but may
        # take no more than (1 - along_floor) of the feed-forward's along-track part from
        # w, whose direction would otherwise swing as w vanishes.
        ff = (ref.vel[0] - f_hat[0]) * t1 + (ref.vel[1] - f_hat[1]) * t2
        floor = self.along_floor * ff
        held = self.along_floor > 0.0 and sp > 1e-6 and ff > 0.0 and along < floor
        self.floored = (t1, t2) if held else None
        if held:
            w1 += (floor - along) * t1
            w2 += (floor - along) * t2
            along = floor
        behind = w1 * math.cos(q[2]) + w2 * math.sin(q[2])
        # Change the sense of travel when w clearly points back along the path (hysteresis)
        # and only if the new sense also faces w with less turning: far off the path, w
        # is not along the path, and a flip there would make the robot turn round.
        if self.reverse and along * self.sigma < -0.5 * SPEED_FLOOR and behind * self.sigma < 0:
            self.sigma = -self.sigma
        size = math.hypot(w1, w2)
        beta = max(0.0, SPEED_FLOOR - size)
        a1, a2 = self.sigma * w1 + beta * t1, self.sigma * w2 + beta * t2
        self.fade = 1.0
        if self.to_rest and self.stop_fade > 0.0:
            self.fade = min(1.0, max(sp, size) / self.stop_fade)
            if self.fade < 1.0:
                along = a1 * t1 + a2 * t2
                across = (a2 * t1 - a1 * t2) * self.fade
                a1, a2 = along * t1 - across * t2, along * t2 + across * t1
        return a1, a2

    def _lateral_gain(self):
        """Return this step's gain across the reference (k_lat_lag, k_lat_paths)."""
        if self.k_lat_paths and not self.to_rest:
            return self.k_p
        if self.k_lat > self.k_p and self.k_lat_lag > 0.0:
            return min(self.k_lat, max(self.k_p, self.k_lat_lag / max(self.turn_lag, 1e-3)))
        return self.k_lat

    def _feedback(self, e1, e2, t1, t2):
        """Return k_p e along the direction (t1, t2) plus k_lat e across it."""
        k_lat = self.k_lat_now
        if k_lat == self.k_p:
            return self.k_p * e1, self.k_p * e2
        along = e1 * t1 + e2 * t2
        across = e2 * t1 - e1 * t2
        return (self.k_p * along * t1 - k_lat * across * t2,
                self.k_p * along * t2 + k_lat * across * t1)

    def _tangent(self, q, ref):
        """Return the reference's direction of travel; at rest, the last theta_d's."""
        sp = math.hypot(ref.vel[0], ref.vel[1])
        if sp > 1e-6:
            return ref.vel[0] / sp, ref.vel[1] / sp
        th = q[2] if self.theta_d_prev is None else self.theta_d_prev
        return math.cos(th), math.sin(th)

    def _analytic_rate(self, q, ref, f_hat, a1, a2, tangent):
        n2 = a1 * a1 + a2 * a2
        if n2 <= SPEED_FLOOR * SPEED_FLOOR:
            return 0.0
        # p_dot from the last command and the estimate: no measured quantity differenced.
        c, s = math.cos(q[2]), math.sin(q[2])
        pd1 = self.v_prev * c + f_hat[0]
        pd2 = self.v_prev * s + f_hat[1]
        g1, g2 = self._feedback(pd1 - ref.vel[0], pd2 - ref.vel[1], *tangent)
        da1 = self.sigma * (ref.acc[0] - g1)
        da2 = self.sigma * (ref.acc[1] - g2)
        if self.floored is not None:
            # The along-track part is held at along_floor times the feed-forward's: its rate
            # is that share of the reference's along-track acceleration (f_hat held).
            t1, t2 = self.floored
            d_along = da1 * t1 + da2 * t2
            want = self.sigma * self.along_floor * (ref.acc[0] * t1 + ref.acc[1] * t2)
            da1 += (want - d_along) * t1
            da2 += (want - d_along) * t2
        # Faded (stop_fade): the rate of the unfaded angle, scaled as the angle is.
        return self.fade * (a1 * da2 - a2 * da1) / n2
