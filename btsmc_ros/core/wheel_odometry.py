"""
Odometry integrated from the wheels, as diff_drive_controller publishes it. No ROS.

The pose is dead-reckoned from the wheels' turning with the *nominal* radius and track
(a calibration error drifts), read through encoders of ``ticks`` counts per revolution
(quantisation; 0 = exact angles). What moves the body without turning the wheels (a
sideways slide, the paper's kinematic disturbance) does not show; a speed a servo loses
under load does.
"""

import math

import numpy as np

from .model import wrap


class WheelOdometry:
    """
    Dead reckoning from the wheel angles.

    Parameters
    ----------
    q0 : sequence of 3 float
        Pose it starts at [x (m), y (m), theta (rad)].
    wheel_radius, track : float
        Nominal radius and track (m), as the driver knows them.
    ticks : int
        Encoder counts per wheel revolution; 0 = exact angles.

    The heading comes from the wheels too, unless :meth:`update` is given a gyro's (the
    yaw an IMU integrates, fused as robot_localization does): then a track error no longer
    turns the pose, and only the radii's scale error is left.

    """

    def __init__(self, q0, wheel_radius, track, ticks=0):
        if not (wheel_radius > 0.0 and track > 0.0) or ticks < 0:
            raise ValueError('wheel_radius and track must be > 0 and ticks >= 0')
        self.r, self.b, self.ticks = float(wheel_radius), float(track), int(ticks)
        self.q = np.array(q0, dtype=float)
        self.last = None  # the wheel angles last read (rad, after the encoders)
        self.yaw = None   # the gyro's heading last read (rad)

    def _read(self, phi):
        if not self.ticks:
            return float(phi)
        step = 2.0 * math.pi / self.ticks
        return math.floor(phi / step) * step

    def update(self, phi_right, phi_left, yaw=None):
        """
        Read the wheel angles (rad, as turned since the start); return the pose (3,).

        ``yaw`` (rad): a gyro's heading, used for the heading change instead of the wheels'.
        """
        now = (self._read(phi_right), self._read(phi_left))
        if self.last is not None:
            d_r, d_l = now[0] - self.last[0], now[1] - self.last[1]
            ds = 0.5 * self.r * (d_r + d_l)
            dth = self.r * (d_r - d_l) / self.b
            if yaw is not None and self.yaw is not None:
                dth = wrap(yaw - self.yaw)
            # Along the midpoint heading: diff_drive_controller's exact arc differs from
            # it by ds dth^2 / 24, at most about 1e-7 m a 20 ms step at these limits.
            mid = self.q[2] + 0.5 * dth
            self.q = np.array([self.q[0] + ds * math.cos(mid), self.q[1] + ds * math.sin(mid),
                               wrap(self.q[2] + dth)])
        self.last, self.yaw = now, yaw
        return self.q.copy()


ODOMETRY = ('pose', 'wheels')


def make_odometer(kind, robot, wheel_radius, track, ticks=0, gyro=False):
    """
    Return a callable giving the odometry pose of ``robot`` now, before any noise (3,).

    ``kind`` 'pose': the true pose (a localisation, or an ideal odometry); 'wheels':
    dead-reckoned from ``robot.wheel_angles`` (WheelOdometry), which a robot without
    wheels (the unicycle) does not have: ValueError. ``gyro``: with 'wheels', the heading
    change from the robot's true yaw (a gyro without drift) instead of the wheels'.
    """
    if kind not in ODOMETRY:
        raise ValueError(f'odometry must be one of {ODOMETRY}, got {kind!r}')
    if kind == 'pose':
        return lambda: robot.q.copy()
    if not hasattr(robot, 'wheel_angles'):
        raise ValueError('sim.odometry wheels needs a robot with wheels '
                         '(robot.model: diff_drive)')
    odo = WheelOdometry(robot.q, wheel_radius, track, ticks)
    if gyro:
        return lambda: odo.update(*robot.wheel_angles, yaw=robot.q[2])
    return lambda: odo.update(*robot.wheel_angles)
