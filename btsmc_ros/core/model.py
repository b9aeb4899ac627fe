"""
Unicycle kinematics with an additive world-frame disturbance.

    q_dot = S(q) u + f(t),   S(q) = [[cos th, 0], [sin th, 0], [0, 1]]

``Plant`` integrates this with a fixed-step RK4 sub-step while holding the command
constant over each controller sample (zero-order hold), as a real robot's driver does.
"""

import math

import numpy as np


def wrap_angle(a):
    """Wrap an angle (rad, scalar or array) to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    # np.mod maps +pi to -pi; the interval used throughout is (-pi, pi].
    w = np.where(w == -math.pi, math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def wrap(a):
    """Wrap one angle (rad, float) to (-pi, pi]; the fast scalar form of wrap_angle."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def yaw_from_quaternion(x, y, z, w):
    """Yaw (rad), the rotation about z, of a unit quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def input_matrix(q):
    """Return S(q), shape (3, 2), for the state q = [x, y, theta]."""
    th = q[2]
    return np.array([[math.cos(th), 0.0], [math.sin(th), 0.0], [0.0, 1.0]])


def kinematics(q, u, f):
    """Return q_dot = S(q) u + f, shape (3,)."""
    th = q[2]
    return np.array([u[0] * math.cos(th) + f[0], u[0] * math.sin(th) + f[1], u[1] + f[2]])


class Plant:
    """
    The disturbed unicycle, integrated with RK4 sub-steps under a held command.

    Parameters
    ----------
    q0 : sequence of 3 float
        Initial state [x (m), y (m), theta (rad)].
    disturbance : callable
        ``disturbance.values(ts)`` -> array (N, 3) of world-frame rates at times ts (s).
    max_step : float
        Largest integration sub-step (s); each held interval is split evenly.

    """

    def __init__(self, q0, disturbance, max_step=1e-3):
        if not max_step > 0.0:
            raise ValueError(f'max_step must be > 0 s, got {max_step}')
        self.q = np.array(q0, dtype=float)
        self.disturbance = disturbance
        self.max_step = float(max_step)

    def advance(self, t, u, dt):
        """Integrate from t over dt (s) with u = [v, omega] held; return the new state."""
        n = max(1, int(math.ceil(dt / self.max_step - 1e-9)))
        h = dt / n
        # RK4 needs f at t, t + h/2, t + h of each sub-step: evaluate all at once.
        ts = t + 0.5 * h * np.arange(2 * n + 1)
        fs = self.disturbance.values(ts)
        x, y, th = self.q
        v, w = float(u[0]), float(u[1])
        for i in range(n):
            f0, fm, f1 = fs[2 * i], fs[2 * i + 1], fs[2 * i + 2]
            k1t = w + f0[2]
            k1x, k1y = v * math.cos(th) + f0[0], v * math.sin(th) + f0[1]
            th2 = th + 0.5 * h * k1t
            k2t = w + fm[2]
            k2x, k2y = v * math.cos(th2) + fm[0], v * math.sin(th2) + fm[1]
            th3 = th + 0.5 * h * k2t
            k3t = k2t
            k3x, k3y = v * math.cos(th3) + fm[0], v * math.sin(th3) + fm[1]
            th4 = th + h * k3t
            k4t = w + f1[2]
            k4x, k4y = v * math.cos(th4) + f1[0], v * math.sin(th4) + f1[1]
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y += h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            th += h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
        self.q = np.array([x, y, wrap(th)])
        return self.q.copy()
