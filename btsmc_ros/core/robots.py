"""
Simulated robots: the paper's kinematic unicycle and a wheel-level differential drive.

Both take the command u = [v (m/s), omega (rad/s)] once per control sample and hold it
(zero-order hold), after a transport delay of ``delay`` samples (a command sent at
sample k acts from sample k + delay), and both add the kinematic world-frame disturbance
f(t) of the paper to the pose rates.

The differential drive is what a physics simulator's wheeled robot does:

- the driver turns (v, omega) into wheel speeds with the *nominal* radius r and track b;
  the wheels' *true* radii are r (1 + err_l), r (1 + err_r) and the true track
  b (1 + err_b) (calibration error);
- each wheel has a proportional velocity servo, torque = kv (w_cmd - w) clipped at
  ``torque_max``, with kv chosen so that the body speed follows the command with time
  constant ``servo_time_constant`` (a first-order lag; 0 = the ideal servo);
- the body has mass ``mass`` and yaw inertia ``inertia``; a push (a world-frame force
  [Fx, Fy] in N and a yaw moment in N m, from ``push_start`` to ``push_end``) loads the
  servos along track and about the yaw axis, and slides the robot sideways against a
  viscous tyre force ``lateral_damping`` v_lat (0 = tyres that never slide).

Along track and in yaw the push shows as a speed loss of F / (servo stiffness), which a
proportional servo never removes: a disturbance the controller has to reject.
"""

import collections
import math

import numpy as np

from .model import Plant, wrap


class CommandDelay:
    """A transport delay of ``samples`` control samples (FIFO); 0 passes commands through."""

    def __init__(self, samples=0):
        if int(samples) != samples or samples < 0:
            raise ValueError(f'delay must be a whole number of samples >= 0, got {samples}')
        self.samples = int(samples)
        self.reset()

    def reset(self):
        """Empty the line: the robot starts at rest (zero commands in flight)."""
        self.queue = collections.deque([(0.0, 0.0)] * self.samples)

    def push(self, u):
        """Send command u; return the command that acts over the coming sample."""
        if not self.samples:
            return (float(u[0]), float(u[1]))
        self.queue.append((float(u[0]), float(u[1])))
        return self.queue.popleft()


class UnicycleRobot:
    """
    The ideal kinematic unicycle of the paper (``Plant``) behind a transport delay.

    Parameters
    ----------
    q0 : sequence of 3 float
        Initial pose [x (m), y (m), theta (rad)].
    disturbance : object
        Kinematic world-frame disturbance with ``values(ts) -> (N, 3)``.
    max_step : float
        Largest integration sub-step (s).
    delay : int
        Transport delay of the command (control samples).

    """

    def __init__(self, q0, disturbance, max_step=1e-3, delay=0):
        self.plant = Plant(q0, disturbance, max_step)
        self.disturbance = disturbance
        self.delay = CommandDelay(delay)
        self.u_acting = (0.0, 0.0)

    @property
    def q(self):
        """Return the true pose [x, y, theta], shape (3,)."""
        return self.plant.q

    def body_velocity(self, t):
        """Return the true body-frame velocity (v_forward, v_lateral, omega) at time t."""
        f = self.disturbance.value(t)
        c, s = math.cos(self.q[2]), math.sin(self.q[2])
        return (self.u_acting[0] + c * f[0] + s * f[1], -s * f[0] + c * f[1],
                self.u_acting[1] + f[2])

    def step(self, t, u, dt):
        """Send command u at time t (s), advance dt (s); return the new true pose."""
        self.u_acting = self.delay.push(u)
        return self.plant.advance(t, self.u_acting, dt)


class DiffDriveRobot:
    """
    A wheel-level differential drive (see the module docstring for the model).

    Parameters
    ----------
    q0 : sequence of 3 float
        Initial pose [x (m), y (m), theta (rad)].
    disturbance : object
        Kinematic world-frame disturbance (m/s, m/s, rad/s), added to the pose rates.
    wheel_radius, track : float
        Nominal wheel radius and track (m), as the driver knows them.
    radius_error : sequence of 2 float
        True radius error of the left and right wheel (fraction, 0.03 = +3 %).
    track_error : float
        True track error (fraction).
    mass : float
        kg.
    inertia : float
        Yaw inertia (kg m^2).
    servo_time_constant : float
        Body-speed time constant of the wheel velocity servos (s); 0 = ideal.
    torque_max : float
        Wheel torque limit (N m); 0 = none.
    lateral_damping : float
        Sideways tyre force per sliding speed (N s/m); 0 = no sliding.
    push : sequence of 3 float
        World-frame push [Fx (N), Fy (N), Mz (N m)].
    push_start, push_end : float
        When the push acts (s).
    max_step : float
        Largest integration sub-step (s).
    delay : int
        Transport delay of the command (control samples).
    servo_integral : float
        Integral time of a PI wheel servo (s): torque = kv (e + int e / Ti), the integral
        held at the torque limit; 0 = proportional only.
    coulomb : float
        Rolling resistance per wheel (N m), against the wheel's turning (smoothed over
        1 cm/s); 0 = none.
    lateral_static : float
        Sideways force the tyres hold without sliding (N, a static friction mu m g); 0 =
        they slide under any sideways force.

    """

    def __init__(self, q0, disturbance, wheel_radius=0.1, track=0.5,
                 radius_error=(0.0, 0.0), track_error=0.0, mass=22.6, inertia=0.8,
                 servo_time_constant=0.0, torque_max=0.0, lateral_damping=0.0,
                 push=(0.0, 0.0, 0.0), push_start=0.0, push_end=math.inf, max_step=1e-3,
                 delay=0, servo_integral=0.0, coulomb=0.0, lateral_static=0.0):
        if not (wheel_radius > 0.0 and track > 0.0 and mass > 0.0 and inertia > 0.0
                and max_step > 0.0):
            raise ValueError('wheel_radius, track, mass, inertia and max_step must be > 0')
        if servo_time_constant < 0.0 or torque_max < 0.0 or lateral_damping < 0.0:
            raise ValueError('servo_time_constant, torque_max, lateral_damping must be >= 0')
        self.disturbance = disturbance
        self.r, self.b = float(wheel_radius), float(track)
        self.r_l = self.r * (1.0 + float(radius_error[0]))
        self.r_r = self.r * (1.0 + float(radius_error[1]))
        self.b_true = self.b * (1.0 + float(track_error))
        self.mass, self.inertia = float(mass), float(inertia)
        self.T = float(servo_time_constant)
        self.torque_max = float(torque_max)
        self.c_lat = float(lateral_damping)
        self.push = np.asarray(push, dtype=float).reshape(3)
        self.push_start, self.push_end = float(push_start), float(push_end)
        self.max_step = float(max_step)
        self.Ti = float(servo_integral)
        self.coulomb = float(coulomb)
        self.lateral_static = float(lateral_static)
        self.integral = [0.0, 0.0]  # PI servo integrals, right and left (rad)
        self.delay = CommandDelay(delay)
        self.q = np.array(q0, dtype=float)
        self.v = self.omega = self.v_lat = 0.0
        self.u_acting = (0.0, 0.0)
        self.phi = [0.0, 0.0]  # wheel angles turned, right and left (rad)

    @property
    def wheel_angles(self):
        """Return the angles (rad) the right and left wheel have turned since the start."""
        return tuple(self.phi)

    def _push_at(self, t):
        return self.push if self.push_start <= t < self.push_end else None

    def body_velocity(self, t):
        """Return the true body-frame velocity (v_forward, v_lateral, omega) at time t."""
        f = self.disturbance.value(t)
        c, s = math.cos(self.q[2]), math.sin(self.q[2])
        return (self.v + c * f[0] + s * f[1], self.v_lat - s * f[0] + c * f[1],
                self.omega + f[2])

    def step(self, t, u, dt):
        """Send command u at time t (s), advance dt (s); return the new true pose."""
        self.u_acting = u = self.delay.push(u)
        n = max(1, int(math.ceil(dt / self.max_step - 1e-9)))
        h = dt / n
        fs = self.disturbance.values(t + h * np.arange(n))
        r, b, r_l, r_r, bt = self.r, self.b, self.r_l, self.r_r, self.b_true
        w_r_cmd = (u[0] + 0.5 * b * u[1]) / r
        w_l_cmd = (u[0] - 0.5 * b * u[1]) / r
        m, inertia = self.mass, self.inertia
        # Servo gain (N m s/rad) for the body-speed time constant T: (m/2) dv/dt = kv/r^2 dv.
        T = max(self.T, h) if self.torque_max > 0.0 else self.T
        kv = m * r * r / (2.0 * T) if T > 0.0 else 0.0
        x, y, th = self.q
        v, w, v_lat = self.v, self.omega, self.v_lat
        lat_decay = math.exp(-self.c_lat * h / m) if self.c_lat > 0.0 else 0.0
        for i in range(n):
            push = self._push_at(t + i * h)
            c, s = math.cos(th), math.sin(th)
            f_long = f_lat = moment = 0.0
            if push is not None:
                f_long = push[0] * c + push[1] * s
                f_lat = -push[0] * s + push[1] * c
                moment = push[2]
            if kv > 0.0:
                w_r = (v + 0.5 * bt * w) / r_r
                w_l = (v - 0.5 * bt * w) / r_l
                e_r, e_l = w_r_cmd - w_r, w_l_cmd - w_l
                tq_r, tq_l = kv * e_r, kv * e_l
                if self.Ti > 0.0:
                    tq_r += kv * self.integral[0] / self.Ti
                    tq_l += kv * self.integral[1] / self.Ti
                if self.torque_max > 0.0:
                    lim = self.torque_max
                    sat_r, sat_l = abs(tq_r) > lim, abs(tq_l) > lim
                    tq_r = min(max(tq_r, -lim), lim)
                    tq_l = min(max(tq_l, -lim), lim)
                else:
                    sat_r = sat_l = False
                if self.Ti > 0.0:  # integrate unless saturated (anti-windup)
                    self.integral[0] += 0.0 if sat_r else h * e_r
                    self.integral[1] += 0.0 if sat_l else h * e_l
                if self.coulomb > 0.0:
                    tq_r -= self.coulomb * math.tanh(w_r * r_r / 0.01)
                    tq_l -= self.coulomb * math.tanh(w_l * r_l / 0.01)
                f_r, f_l = tq_r / r_r, tq_l / r_l
                v += h * (f_r + f_l + f_long) / m
                w += h * ((f_r - f_l) * 0.5 * bt + moment) / inertia
            else:
                # Ideal servos: the wheels turn at the commanded speed, whatever the load.
                v = 0.5 * (r_r * w_r_cmd + r_l * w_l_cmd)
                w = (r_r * w_r_cmd - r_l * w_l_cmd) / bt
            if self.c_lat > 0.0:
                # Sideways: push and centripetal load against the tyre force; below the
                # static friction the tyres hold (no slide), above it the excess slides
                # against the viscous force.
                load = f_lat - m * v * w
                if self.lateral_static > 0.0:
                    load = math.copysign(max(abs(load) - self.lateral_static, 0.0), load)
                v_inf = load / self.c_lat
                v_lat = v_inf + (v_lat - v_inf) * lat_decay
            self.phi[0] += h * (v + 0.5 * bt * w) / r_r
            self.phi[1] += h * (v - 0.5 * bt * w) / r_l
            f = fs[i]
            x += h * (v * c - v_lat * s + f[0])
            y += h * (v * s + v_lat * c + f[1])
            th += h * (w + f[2])
        self.v, self.omega, self.v_lat = v, w, v_lat
        self.q = np.array([x, y, wrap(th)])
        return self.q.copy()
