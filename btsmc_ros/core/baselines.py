"""
Baselines the paper compares against (docs/method.md, section 5).

- TLO: LearningObserver with K3 = 0 (observer.py).
- ASMC: BarrierSMC with ClassicAdaptiveGain (barrier_gain.py), no barrier.
- No observer: NullObserver (observer.py).
- Kanayama (1990) kinematic tracking law, here; gain-scheduled for a bandwidth and with
  integral action (anti-windup) as the strongest simple baseline (KanayamaIntegral).
"""

import math

import numpy as np

from .controller import ControlOutput, integrated_shift
from .limits import Limits
from .model import wrap
from .references import ReferenceSample


def kanayama_law(q, ref, k_x, k_y, k_th, heading=None, speed=None, heading_rate=None):
    """
    Kanayama's law; return (v, omega, (e_x, e_y, e_th)).

    Body-frame errors of the reference pose (x_r, y_r, th_r) seen from the robot:
    e_x = cos th dx + sin th dy, e_y = -sin th dx + cos th dy, e_th = wrap(th_r - th),
    with dx = x_r - x, dy = y_r - y. Then
    v = v_r cos e_th + k_x e_x, omega = omega_r + v_r (k_y e_y + k_th sin e_th).
    ``heading``, ``speed`` and ``heading_rate`` replace the reference's own th_r, v_r,
    omega_r when given (the feed-forward variant).
    """
    th = q[2]
    dx, dy = ref.pos[0] - q[0], ref.pos[1] - q[1]
    c, s = math.cos(th), math.sin(th)
    e_x = c * dx + s * dy
    e_y = -s * dx + c * dy
    th_r = ref.heading if heading is None else heading
    e_th = wrap(th_r - th)
    v_r = ref.speed if speed is None else speed
    w_r = ref.heading_rate if heading_rate is None else heading_rate
    v = v_r * math.cos(e_th) + k_x * e_x
    omega = w_r + v_r * (k_y * e_y + k_th * math.sin(e_th))
    return v, omega, (e_x, e_y, e_th)


def feedforward_reference(ref, f_hat):
    """
    Return the reference as a robot that cancels f_hat drives it: xd_dot - f_hat.

    Returns (pos, heading, speed, heading_rate) for Kanayama's law: the heading and
    speed of (xd_dot - f1_hat, yd_dot - f2_hat), and the heading rate minus f3_hat.
    """
    vx, vy = ref.vel[0] - f_hat[0], ref.vel[1] - f_hat[1]
    ax, ay = ref.acc
    sp2 = vx * vx + vy * vy
    rate = 0.0 if sp2 < 1e-12 else (vx * ay - vy * ax) / sp2
    return math.atan2(vy, vx), math.sqrt(sp2), rate - f_hat[2]


class Kanayama:
    """
    Kanayama's controller as a TrackingLaw (law.py): no adaptive gains, no phases.

    With ``feedforward`` the reference velocity is corrected by the observer's f_hat
    (feedforward_reference); without, f_hat is not used.
    """

    def __init__(self, k_x=5.0, k_y=25.0, k_th=10.0, limits=None, feedforward=False):
        self.k_x, self.k_y, self.k_th = float(k_x), float(k_y), float(k_th)
        self.limits = limits or Limits()
        self.feedforward = bool(feedforward)
        self.gains = ()
        self.reset()

    def hold(self, v=0.0, omega=0.0):
        """Record a command sent by someone else (a stop)."""
        self.v_prev, self.omega_prev = float(v), float(omega)
        self.limited = False

    gain_caps = 0      # no adaptive gain to cap
    barrier_exits = 0  # no barrier phase

    def reset(self):
        """Clear the last command."""
        self.clips = 0
        self.restart()

    def restart(self):
        """From rest, keeping what was learned (an integral): after a gap in the odometry."""
        self.hold(0.0, 0.0)

    def _gains(self, speed):
        """Return (k_x, k_y, k_th) for the reference speed (m/s): fixed here."""
        return self.k_x, self.k_y, self.k_th

    def _target(self, q, ref, tau):
        """Return the reference the law tracks: the reference itself here."""
        return ref

    def compute(self, q, ref, f_hat, tau):
        """Return the ControlOutput; s holds the world-frame errors against the path heading."""
        if self.feedforward:
            heading, speed, rate = feedforward_reference(ref, f_hat)
        else:
            heading, speed, rate = ref.heading, ref.speed, ref.heading_rate
        v, omega, _ = kanayama_law(q, self._target(q, ref, tau), *self._gains(speed),
                                   heading, speed, rate)
        ask = (v, omega)
        v, omega, clipped = self.limits.apply(v, omega, self.v_prev, self.omega_prev, tau)
        self.clips += clipped
        self.limited = clipped
        self.v_prev, self.omega_prev = v, omega
        s = np.array([q[0] - ref.pos[0], q[1] - ref.pos[1], wrap(q[2] - ref.heading)])
        return ControlOutput(v, omega, s, ref.heading, ref.heading_rate, np.zeros(3),
                             (0, 0, 0), clipped,
                             clipped and self.limits.held_back(*ask, v, omega, tau))


def scheduled_gains(bandwidth, zeta, speed, speed_floor):
    """
    Kanayama gains for a closed-loop bandwidth; return (k_x, k_y, k_th).

    Linearised about the reference, Kanayama's lateral loop is
    e_y'' + v_r^2 k_th e_y' + v_r^2 k_y e_y = 0; placing it at w_n (rad/s) with damping
    zeta gives k_y = (w_n / v_r)^2, k_th = 2 zeta w_n / v_r, and the along-track loop
    k_x = 2 zeta w_n. v_r is floored at ``speed_floor`` (m/s) so that the gains stay finite
    at rest.
    """
    v = max(abs(speed), speed_floor)
    return 2.0 * zeta * bandwidth, (bandwidth / v) ** 2, 2.0 * zeta * bandwidth / v


class KanayamaIntegral(Kanayama):
    """
    Kanayama's law gain-scheduled for a bandwidth, with integral action on the position.

    The law tracks the reference shifted by z (world frame, m), where
    dz/dt = k_i (p_d - p), |z| <= i_max, and z is held while the last command was limited
    (anti-windup): the 60-line law a competent engineer writes against a constant load.

    Parameters
    ----------
    bandwidth : float
        Closed-loop natural frequency w_n (rad/s); 0 keeps the fixed k_x, k_y, k_th.
    zeta : float
        Damping ratio of the scheduled loop.
    k_i : float
        Integral gain (1/s); 0 = none.
    i_max : float
        Bound on |z| (m).
    speed_floor : float
        Smallest reference speed the gains are scheduled for (m/s).

    """

    def __init__(self, k_x=5.0, k_y=25.0, k_th=10.0, limits=None, feedforward=False,
                 bandwidth=3.0, zeta=0.7, k_i=1.5, i_max=0.3, speed_floor=0.1):
        self.bandwidth, self.zeta = float(bandwidth), float(zeta)
        self.k_i, self.i_max, self.speed_floor = float(k_i), float(i_max), float(speed_floor)
        self.i_noise = np.zeros(2)  # m: the noise the loop takes out of q for the integral
        super().__init__(k_x, k_y, k_th, limits, feedforward)

    def reset(self):
        """Clear the last command and the integral."""
        super().reset()
        self.z = np.zeros(2)

    def _gains(self, speed):
        if self.bandwidth <= 0.0:
            return super()._gains(speed)
        return scheduled_gains(self.bandwidth, self.zeta, speed, self.speed_floor)

    def _target(self, q, ref, tau):
        """Integrate the position error (held while limited); return the shifted reference."""
        if not self.limited and self.k_i > 0.0:
            self.z = integrated_shift(self.z, ref, q[:2] - self.i_noise, self.k_i, tau,
                                      self.i_max)
        return ReferenceSample(ref.t, ref.pos + self.z, ref.vel, ref.acc)
