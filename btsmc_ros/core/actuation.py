"""
The controller's model of the robot's command path: what a sent command does, and when.

A real robot applies a command late (transport delay: ``delay`` samples between sending
at sample k and acting from sample k + delay) and follows it through its wheel servos
(modelled as a first-order lag of time constant ``lag``, in s, on v and omega). The
tracking loop uses this model twice:

- the learning observer is driven by the velocity that acted over each interval
  (:meth:`CommandModel.advance`), not by the command sent at its start: with a delay,
  the latter makes the observer learn the delay itself as a disturbance;
- the pose is predicted over the commands still in flight (:meth:`CommandModel.predict`)
  and the reference sampled as many samples ahead, so that the law acts on the state
  its command will meet (a Smith predictor for the transport delay).

With delay 0 and lag 0 the model is the identity: the observer sees the previous
command, as in the paper.
"""

import collections
import math

import numpy as np

from .model import wrap


class CommandModel:
    """
    Delay line plus first-order lag.

    Parameters
    ----------
    delay : int
        Transport delay (control samples).
    lag : float
        Velocity time constant of the robot's servos (s); 0 = none.

    """

    def __init__(self, delay=0, lag=0.0):
        if int(delay) != delay or delay < 0:
            raise ValueError(f'delay must be a whole number of samples >= 0, got {delay}')
        if not lag >= 0.0:
            raise ValueError(f'lag must be >= 0 s, got {lag}')
        self.delay = int(delay)
        self.lag = float(lag)
        self.reset()

    def reset(self):
        """Put the robot at rest: nothing in flight, no velocity."""
        self.in_flight = collections.deque([np.zeros(2)] * self.delay)
        self.acting = np.zeros(2)   # command acting over the current interval
        self.velocity = np.zeros(2)  # modelled (v, omega) at the current sample

    def _evolve(self, u_act, cmd, tau):
        """Return (velocity at the end, mean velocity) over tau with cmd held."""
        if self.lag <= 0.0 or tau <= 0.0:
            return cmd.copy(), cmd.copy()
        a = math.exp(-tau / self.lag)
        end = cmd + (u_act - cmd) * a
        mean = cmd + (u_act - cmd) * (self.lag / tau) * (1.0 - a)
        return end, mean

    def advance(self, tau):
        """
        Close the interval of length tau (s) that just ended.

        Returns the mean (v, omega) that acted over it, shape (2,), for the observer.
        """
        self.velocity, mean = self._evolve(self.velocity, self.acting, tau)
        return mean

    def send(self, u):
        """Record the command sent at this sample (after the limits: what really went out)."""
        self.in_flight.append(np.array([float(u[0]), float(u[1])]))
        self.acting = self.in_flight.popleft()

    def hold(self, u):
        """Overwrite everything in flight with u (a stop: zeros went out and will act)."""
        u = np.array([float(u[0]), float(u[1])])
        self.in_flight = collections.deque([u.copy() for _ in range(self.delay)])
        self.acting = u.copy()

    def predict(self, q, f_hat, tau):
        """
        Predict the pose when the next command starts acting, delay samples of tau ahead.

        Integrates the unicycle with the commands in flight through the lag and f_hat
        (world frame, shape (3,)). Returns q_pred, shape (3,).
        """
        q = np.array(q, dtype=float)
        u_act = self.velocity.copy()
        for cmd in self.in_flight:
            u_end, mean = self._evolve(u_act, cmd, tau)
            # Midpoint heading over the step keeps the arc right to second order.
            th_mid = q[2] + 0.5 * tau * (mean[1] + f_hat[2])
            q[0] += tau * (mean[0] * math.cos(th_mid) + f_hat[0])
            q[1] += tau * (mean[0] * math.sin(th_mid) + f_hat[1])
            q[2] = wrap(q[2] + tau * (mean[1] + f_hat[2]))
            u_act = u_end
        return q
