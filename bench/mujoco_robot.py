"""
A differential drive in the MuJoCo physics engine: a plant the zoo's equations did not write.

Optional (``pip install mujoco``); used by bench/mujoco_check.py only. Same interface as
the core's robots (core/robots.py): ``q``, ``disturbance``, ``step(t, u, dt)``.

The robot: a 20 kg box chassis, two 1.3 kg wheels (radius 0.1 m, track 0.5 m nominal;
spheres for contact: a cylinder's rim contacts rocked the chassis) and frictionless front
and rear casters 2 mm clear of the floor, 22.6 kg in all, on a floor with friction 1. Each
wheel has a velocity servo computed at the physics step (1 ms), torque
``kv (w_cmd - w) + ki * integral`` clipped at ``torque_max``; kv is chosen as the zoo's
(the body speed's time constant ``servo_time_constant`` if the wheels were massless), so the
true lag also carries the wheels' inertia, and yaw, contact creep and load transfer come
from the engine. Calibration: the driver converts (v, omega) with the nominal radius and
track; the wheels' true radii and track are off by ``radius_error`` and ``track_error``.
A push is a world-frame force at the chassis centre (and a yaw moment) from ``push_start``;
from the same time the left tyre is wet (friction ``wet_friction``).
"""

import math

from btsmc_ros.core.robots import CommandDelay
import numpy as np

try:
    import mujoco
except ImportError as e:  # pragma: no cover - optional
    raise SystemExit('bench/mujoco_robot.py needs MuJoCo: .venv/bin/pip install mujoco') from e

XML = """
<mujoco model="diff_drive">
  <option timestep="{dt}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="60 60 0.1" friction="1 0.005 0.0001"/>
    <body name="base" pos="{x} {y} {z}" euler="0 0 {yaw}">
      <freejoint/>
      <geom name="chassis" type="box" size="0.25 0.2 0.05" pos="-0.03 0 -0.02" mass="20"
            contype="0" conaffinity="0"/>
      <geom name="caster_b" type="sphere" size="0.03" pos="-0.22 0 {caster_z}" mass="0.0"
            condim="1" friction="0 0 0" priority="1"/>
      <geom name="caster_f" type="sphere" size="0.03" pos="0.22 0 {caster_z}" mass="0.0"
            condim="1" friction="0 0 0" priority="1"/>
      <body name="wheel_l" pos="0 {yl} {zl}">
        <joint name="left" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="tyre_l" type="sphere" size="{rl}" mass="1.3"
              friction="1 0.005 0.0001"/>
      </body>
      <body name="wheel_r" pos="0 {yr} {zr}">
        <joint name="right" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="tyre_r" type="sphere" size="{rr}" mass="1.3"
              friction="1 0.005 0.0001"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m_l" joint="left" gear="1"/>
    <motor name="m_r" joint="right" gear="1"/>
  </actuator>
</mujoco>
"""


class Zero:
    """No kinematic disturbance (the push is a force in the engine)."""

    def values(self, ts):
        return np.zeros((np.size(ts), 3))

    def value(self, t):
        return np.zeros(3)


class MujocoDiffDrive:
    """
    The MuJoCo differential drive behind a transport delay of ``delay`` control samples.

    Parameters are SI: m, kg, s, N, N m; ``push`` is [Fx, Fy, Mz] in the world frame.
    """

    def __init__(self, q0, wheel_radius=0.1, track=0.5, radius_error=(0.0, 0.0),
                 track_error=0.0, servo_time_constant=0.05, servo_integral=0.0,
                 torque_max=5.0, push=(0.0, 0.0, 0.0), push_start=math.inf,
                 wet_friction=0.3, delay=0, dt=0.001):
        self.r, self.b = float(wheel_radius), float(track)
        rl = self.r * (1.0 + radius_error[0])
        rr = self.r * (1.0 + radius_error[1])
        bt = self.b * (1.0 + track_error)
        z = rl  # axle height on the left wheel; the right one sits a little lower or higher
        xml = XML.format(dt=dt, x=q0[0], y=q0[1], z=z + 0.001, yaw=math.degrees(q0[2]),
                         yl=bt / 2, yr=-bt / 2, zl=0.0, zr=rr - rl, rl=rl, rr=rr,
                         caster_z=0.03 - z + 0.002)  # 2 mm clear: the wheels carry the robot
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.model.opt.gravity[:] = (0.0, 0.0, -9.81)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.dt = dt
        self.disturbance = Zero()
        self.delay = CommandDelay(int(delay))
        m = 22.6
        T = max(float(servo_time_constant), dt)
        self.kv = m * self.r * self.r / (2.0 * T)
        self.ki = self.kv / servo_integral if servo_integral > 0.0 else 0.0
        self.integral = np.zeros(2)
        self.torque_max = float(torque_max)
        self.push = np.asarray(push, dtype=float)
        self.push_start = float(push_start)
        self.wet_friction = float(wet_friction)
        self.wet = False
        self.base = self.model.body('base').id
        self.tyre_l = self.model.geom('tyre_l').id
        self.jl = self.model.joint('left').dofadr[0]
        self.jr = self.model.joint('right').dofadr[0]
        self.pl = self.model.joint('left').qposadr[0]
        self.pr = self.model.joint('right').qposadr[0]
        self.t = 0.0
        # Settle on the floor at rest.
        for _ in range(int(0.5 / dt)):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0

    @property
    def q(self):
        """Return the chassis pose [x, y, yaw] (m, m, rad) in the world frame."""
        w, x, y, z = self.data.qpos[3:7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([self.data.qpos[0], self.data.qpos[1], yaw])

    @property
    def wheel_angles(self):
        """Return the angles (rad) of the right and left wheel's hinges (encoders)."""
        return float(self.data.qpos[self.pr]), float(self.data.qpos[self.pl])

    def step(self, t, u, dt):
        """Send command u = (v, omega) at time t (s), advance dt (s); return the pose."""
        u = self.delay.push(u)
        w_cmd = np.array([(u[0] - 0.5 * self.b * u[1]) / self.r,
                          (u[0] + 0.5 * self.b * u[1]) / self.r])
        n = max(1, int(round(dt / self.dt)))
        d = self.data
        for i in range(n):
            now = t + i * self.dt
            pushing = now >= self.push_start
            if pushing and not self.wet:
                self.model.geom_friction[self.tyre_l, 0] = self.wet_friction
                self.wet = True
            d.xfrc_applied[self.base, :] = 0.0
            if pushing:
                d.xfrc_applied[self.base, 0:2] = self.push[0:2]
                d.xfrc_applied[self.base, 5] = self.push[2]
            w = np.array([d.qvel[self.jl], d.qvel[self.jr]])
            err = w_cmd - w
            tau = self.kv * err + self.ki * self.integral
            if self.torque_max > 0.0:
                sat = np.abs(tau) > self.torque_max
                tau = np.clip(tau, -self.torque_max, self.torque_max)
                self.integral += np.where(sat, 0.0, err * self.dt)  # anti-windup
            else:
                self.integral += err * self.dt
            d.ctrl[:] = tau
            mujoco.mj_step(self.model, d)
        return self.q
