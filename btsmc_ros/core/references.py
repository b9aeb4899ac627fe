"""
Reference trajectories with analytic first and second derivatives.

Each reference has ``sample(t) -> ReferenceSample`` with the desired position (m),
velocity (m/s) and acceleration (m/s^2) in the ``odom`` frame. The path heading is
atan2(yd_dot, xd_dot); the controller's own theta_d is computed in the controller.
"""

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class ReferenceSample:
    """Desired state at one time: position, velocity, acceleration, each shape (2,)."""

    t: float
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray

    @property
    def heading(self):
        """Path heading atan2(yd_dot, xd_dot) (rad)."""
        return math.atan2(self.vel[1], self.vel[0])

    @property
    def heading_rate(self):
        """Time derivative of the path heading (rad/s); 0 where the speed is 0."""
        vx, vy = self.vel
        ax, ay = self.acc
        sp2 = vx * vx + vy * vy
        return 0.0 if sp2 < 1e-12 else (vx * ay - vy * ax) / sp2

    @property
    def speed(self):
        """Path speed hypot(xd_dot, yd_dot) (m/s)."""
        return math.hypot(self.vel[0], self.vel[1])


class Reference:
    """
    Base class; ``t0`` shifts the trajectory so that it starts at t = t0 (s).

    A subclass named in TYPES (below) is a ``reference.type``; its ``PARAMS`` are the
    constructor arguments read from ``reference.<arg>`` (defined in params.py). A new
    trajectory is that class, its entry and its parameters, nothing else.
    """

    PARAMS = ()
    # What the tracking loop asks every reference; a trajectory has no goal, a path has.
    empty = False          # no path yet: hold the robot at rest
    start_heading = None   # rad: a heading to turn to before starting
    goal = None            # (2,) m: the point to reach and hold
    goal_heading = None    # rad: the heading to end at
    end_heading = None     # rad: the direction the reference arrives at its goal in

    def __init__(self, t0=0.0):
        self.t0 = float(t0)

    def _eval(self, t):
        raise NotImplementedError

    def sample(self, t):
        """Return the ReferenceSample at time t (s)."""
        p, v, a = self._eval(t - self.t0)
        return ReferenceSample(float(t), np.array(p), np.array(v), np.array(a))


class PaperReference(Reference):
    """x_d = t, y_d = sin(0.5 t) + 0.5 t + 1 (the paper's scenario)."""

    def _eval(self, t):
        return ((t, math.sin(0.5 * t) + 0.5 * t + 1.0),
                (1.0, 0.5 * math.cos(0.5 * t) + 0.5),
                (0.0, -0.25 * math.sin(0.5 * t)))


class LineReference(Reference):
    """A straight line from ``start`` (m) along ``heading`` (rad) at ``speed`` (m/s)."""

    PARAMS = ('start', 'heading', 'speed')

    def __init__(self, start=(0.0, 0.0), heading=0.0, speed=0.5, t0=0.0):
        super().__init__(t0)
        self.start = np.asarray(start, dtype=float)
        self.dir = np.array([math.cos(heading), math.sin(heading)])
        self.speed = float(speed)

    def _eval(self, t):
        return self.start + self.speed * t * self.dir, self.speed * self.dir, (0.0, 0.0)


class CircleReference(Reference):
    """A circle of ``radius`` (m) about ``center``, angular rate ``omega`` (rad/s)."""

    PARAMS = ('center', 'radius', 'omega', 'phase')

    def __init__(self, center=(0.0, 0.0), radius=1.0, omega=0.5, phase=0.0, t0=0.0):
        super().__init__(t0)
        if not radius > 0.0:
            raise ValueError(f'circle radius must be > 0 m, got {radius}')
        self.center = np.asarray(center, dtype=float)
        self.radius, self.omega, self.phase = float(radius), float(omega), float(phase)

    def _eval(self, t):
        a = self.omega * t + self.phase
        r, w = self.radius, self.omega
        c, s = math.cos(a), math.sin(a)
        return ((self.center[0] + r * c, self.center[1] + r * s),
                (-r * w * s, r * w * c),
                (-r * w * w * c, -r * w * w * s))


class LemniscateReference(Reference):
    """Lemniscate of Gerono: x = a sin(w t), y = a sin(w t) cos(w t), about ``center``."""

    PARAMS = ('center', 'size', 'omega')

    def __init__(self, center=(0.0, 0.0), size=2.0, omega=0.3, t0=0.0):
        super().__init__(t0)
        if not size > 0.0:
            raise ValueError(f'lemniscate size must be > 0 m, got {size}')
        self.center = np.asarray(center, dtype=float)
        self.size, self.omega = float(size), float(omega)

    def _eval(self, t):
        a, w = self.size, self.omega
        s, c = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        return ((self.center[0] + a * s, self.center[1] + 0.5 * a * s2),
                (a * w * c, a * w * c2),
                (-a * w * w * s, -2.0 * a * w * w * s2))


# reference.type -> class (params.py offers these, and 'path': path_reference.py).
TYPES = {'paper': PaperReference, 'line': LineReference, 'circle': CircleReference,
         'lemniscate': LemniscateReference}
