"""
The controller's model of the robot's command path: what a sent command does, and when.

A real robot applies a command late (a transport delay of ``delay`` seconds between
sending at time t and acting from t + delay) and follows it through its wheel servos
(modelled as a first-order lag of time constant ``lag`` on v and ``lag_omega`` on omega,
in s: the same servos turn a light robot faster than they speed it up). The
tracking loop uses this model twice:

- the learning observer is driven by the velocity that acted over each interval
  (:meth:`CommandModel.advance`), not by the command sent at its start: with a delay,
  the latter makes the observer learn the delay itself as a disturbance;
- the pose is predicted over the commands still in flight (:meth:`CommandModel.predict`)
  and the reference sampled ``delay`` ahead, so that the law acts on the state its
  command will meet (a Smith predictor for the transport delay).

Everything is on the odometry's time (integer ns), not on sample counts: a lost odometry
sample (no command sent for it) leaves the commands in flight where they were in time,
and the interval after it is integrated over its true length.

With delay 0 and lag 0 the model is the identity: the observer sees the previous
command, as in the paper. With a :class:`~.lag_fit.LagFit` the lags, and optionally the
delay, are fitted while the robot drives (:meth:`CommandModel.learn`), starting from the
configured ones; a fitted delay applies to the commands sent from then on.
"""

import collections
import math

import numpy as np

from .lag_fit import LagFit, WARMUP
from .model import wrap


class CommandModel:
    """
    Delay line plus first-order lag, on the odometry's time.

    Parameters
    ----------
    delay : float
        Transport delay from sending a command to its acting (s), >= 0.
    lag : float
        Time constant of v through the robot's servos (s); 0 = none.
    lag_omega : float or None
        Time constant of omega (s); None = the same as ``lag``.
    fit : bool
        Fit both lags online from the odometry (lag_fit.py), starting from these.
    fit_delay : bool
        Fit the delay online too (lag_fit.py), starting from ``delay``.
    warmup : float
        Seconds of data the fits take in before they move anything (lag_fit.LagFit).

    """

    def __init__(self, delay=0.0, lag=0.0, lag_omega=None, fit=False, fit_delay=False,
                 warmup=WARMUP):
        lag_omega = lag if lag_omega is None else lag_omega
        if not delay >= 0.0:
            raise ValueError(f'delay must be >= 0 s, got {delay}')
        if not (lag >= 0.0 and lag_omega >= 0.0):
            raise ValueError(f'lags must be >= 0 s, got {lag}, {lag_omega}')
        self.delay = float(delay)
        self.delay_ns = int(round(self.delay * 1e9))
        self.lag = np.array([float(lag), float(lag_omega)])
        self.fit = LagFit(self.lag, self.delay, fit, fit_delay, warmup=warmup) \
            if fit or fit_delay else None
        self.reset()

    def reset(self):
        """Put the robot at rest: nothing in flight, no velocity, no time yet."""
        self.in_flight = collections.deque()  # (t_ns it acts from, (v, omega))
        self.acting = np.zeros(2)    # command acting now
        self.velocity = np.zeros(2)  # modelled (v, omega) now
        self.t_ns = None             # the time the model stands at
        self.interval = (0, 0)       # (t0, t1) ns: the interval advance() last integrated
        if self.fit is not None:
            self.fit.restart()

    def _evolve(self, u_act, cmd, tau):
        """Return (velocity at the end, mean velocity) over tau with cmd held."""
        if tau <= 0.0 or not self.lag.any():
            return cmd.copy(), cmd.copy()
        lagged = self.lag > 0.0
        lag = np.where(lagged, self.lag, 1.0)
        a = np.where(lagged, np.exp(-tau / lag), 0.0)
        end = cmd + (u_act - cmd) * a
        mean = cmd + (u_act - cmd) * np.where(lagged, (lag / tau) * (1.0 - a), 0.0)
        return end, mean

    def _segments(self, t0_ns, t1_ns, queue):
        """Yield (duration s, command) pieces over [t0, t1], taking due commands from queue."""
        t, acting = t0_ns, self.acting
        while queue and queue[0][0] <= t1_ns:
            t_act, u = queue.popleft()
            if t_act > t:
                yield (t_act - t) * 1e-9, acting
                t = t_act
            acting = u
        if t1_ns > t:
            yield (t1_ns - t) * 1e-9, acting
        self._last_acting = acting

    def advance(self, t_ns):
        """
        Move the model to the odometry stamp t_ns (int ns); the interval since the last.

        Returns the mean (v, omega) that acted over that interval, shape (2,), for the
        observer (zeros at the first stamp).
        """
        if self.t_ns is None or t_ns <= self.t_ns:
            self.t_ns = t_ns if self.t_ns is None else self.t_ns
            self.interval = (self.t_ns, self.t_ns)
            return self.velocity.copy()
        total = (t_ns - self.t_ns) * 1e-9
        acc = np.zeros(2)
        self.interval = (self.t_ns, t_ns)
        for dt, cmd in self._segments(self.t_ns, t_ns, self.in_flight):
            self.velocity, mean = self._evolve(self.velocity, cmd, dt)
            acc += dt * mean
        self.acting = self._last_acting
        self.t_ns = t_ns
        return acc / total

    def learn(self, measured):
        """
        Fit the command path to the motion over the interval advance() last integrated.

        ``measured`` (2,): the distance along the heading (m) and the heading change (rad)
        over it; None when it is not to be compared (a pose jump). No-op without a fit.
        """
        if self.fit is not None:
            self.lag = self.fit.update(*self.interval, measured).copy()
            if self.fit.delay != self.delay:
                self.delay = self.fit.delay
                self.delay_ns = int(round(self.delay * 1e9))

    def settled_response(self):
        """
        Return the delay plus the speed lag modelled (s), or None while the fit is unsure.

        Unsure: before its warm-up, and while the delay or the speed lag is still moving
        toward what the odometry shows (without a fit: the configured values).
        """
        fit = self.fit
        if fit is not None and (fit.weight < fit.warmup or fit.moving[0] or fit.delay_moving):
            return None
        return float(self.delay + self.lag[0])

    def send(self, u):
        """Record the command sent now (after the limits: what really went out)."""
        u = np.array([float(u[0]), float(u[1])])
        t = 0 if self.t_ns is None else self.t_ns
        if self.in_flight and self.in_flight[-1][0] > t + self.delay_ns:
            # After a coasted send stamped later (send_at): this one went out after it.
            t = self.in_flight[-1][0] - self.delay_ns
        if self.fit is not None:
            self.fit.sent(t, u)
        if self.delay_ns == 0:
            self.in_flight.clear()
            self.acting = u
        else:
            self.in_flight.append((t + self.delay_ns, u))

    def send_at(self, u, t_ns):
        """Record the command sent at t_ns, after the model's time (a coasted step)."""
        if self.t_ns is None or t_ns <= self.t_ns:
            self.send(u)
            return
        u = np.array([float(u[0]), float(u[1])])
        if self.fit is not None:
            self.fit.sent(t_ns, u)
        self.in_flight.append((t_ns + self.delay_ns, u))

    def hold(self, u):
        """Overwrite everything in flight with u (a stop: zeros went out and will act)."""
        self.in_flight.clear()
        self.acting = np.array([float(u[0]), float(u[1])])
        if self.fit is not None:
            self.fit.hold(self.acting)

    def predict(self, q, f_hat, extra_ns=0, ahead=True):
        """
        Predict the pose at the time the next command starts acting, ``delay`` ahead.

        Integrates the unicycle with the commands in flight through the lag and f_hat
        (world frame, shape (3,), or a function of the heading that returns it), from the
        model's time over ``extra_ns`` (int ns, a coasted step's gap) and, with ``ahead``,
        the delay. Returns q_pred, shape (3,).
        """
        q = np.array(q, dtype=float)
        horizon = extra_ns + (self.delay_ns if ahead else 0)
        if horizon <= 0 or self.t_ns is None:
            return q
        u_act = self.velocity.copy()
        queue = collections.deque(self.in_flight)
        drift_at = f_hat if callable(f_hat) else None
        if drift_at is not None:
            f_hat = drift_at(q[2])
        for dt, cmd in self._segments(self.t_ns, self.t_ns + horizon, queue):
            u_end, mean = self._evolve(u_act, cmd, dt)
            # Midpoint heading over the step keeps the arc right to second order.
            th_mid = q[2] + 0.5 * dt * (mean[1] + f_hat[2])
            if drift_at is not None:
                f_hat = drift_at(th_mid)
            q[0] += dt * (mean[0] * math.cos(th_mid) + f_hat[0])
            q[1] += dt * (mean[0] * math.sin(th_mid) + f_hat[1])
            q[2] = wrap(q[2] + dt * (mean[1] + f_hat[2]))
            u_act = u_end
        return q
