"""
Parameter schema, validation and presets: the one place every parameter is defined.

Names are the ROS 2 parameter names (dotted), so the same YAML file configures the nodes
(``--ros-args --params-file config/recommended.yaml``) and the offline simulation.
Tuning numbers have no default here: they come from ``config/recommended.yaml``, the
single source of truth. Runtime settings (topics, time-outs) carry their default below.
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys

import yaml

from . import disturbances, references, wheel_odometry
from .. import topics


class ParameterError(ValueError):
    """A parameter value outside its type, range or choices; the message names all three."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, kind, description, inclusive range or choices, default."""

    name: str
    kind: str  # 'float', 'int', 'bool', 'str', 'str[]', 'float[N]'
    description: str
    lo: float = None
    hi: float = None
    choices: tuple = None
    default: object = None

    @property
    def length(self):
        """Array length for 'float[N]' kinds, else None."""
        return int(self.kind[6:-1]) if self.kind.startswith('float[') else None

    def range_text(self):
        """Human-readable range, e.g. '[0, 1]' or one of ('a', 'b')."""
        if self.choices:
            return f'one of {self.choices}'
        if self.lo is not None or self.hi is not None:
            return f'[{self.lo}, {self.hi}]'
        return 'any'

    def validate(self, value):
        """Return the value normalised to its kind, or raise ParameterError."""
        where = f'parameter {self.name}={value!r}'
        try:
            if self.kind == 'str':
                if not isinstance(value, str):
                    raise TypeError
                v = value
            elif self.kind == 'str[]':
                if isinstance(value, str) or not all(isinstance(x, str) for x in value):
                    raise TypeError
                v = list(value)
            elif self.kind == 'bool':
                if not isinstance(value, bool):
                    raise TypeError
                v = value
            elif self.kind == 'int':
                if isinstance(value, bool) or int(value) != value:
                    raise TypeError
                v = int(value)
            elif self.length is not None:
                v = [float(x) for x in value]
                if len(v) != self.length:
                    raise ParameterError(f'{where}: needs {self.length} values, got {len(v)}')
            else:
                if isinstance(value, bool):
                    raise TypeError
                v = float(value)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(f'{where}: must be {self.kind} ({self.description})') from None
        if self.choices and v not in self.choices:
            raise ParameterError(f'{where}: must be one of {self.choices}')
        for x in (v if isinstance(v, list) else [v]):
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                if not math.isfinite(x) or (self.lo is not None and x < self.lo) or (
                        self.hi is not None and x > self.hi):
                    raise ParameterError(
                        f'{where}: out of range {self.range_text()} ({self.description})')
        return v


def _p(name, kind, description, lo=None, hi=None, choices=None, default=None):
    return ParamSpec(name, kind, description, lo, hi, choices, default)


POS = 1e-9  # lower bound for quantities that must be strictly positive

SPECS = {p.name: p for p in [
    # Learning observer (docs/method.md, section 2). Gains are per sample, diagonal.
    _p('observer.type', 'str', 'proposed learning observer, TLO (K3 = 0) or none',
       choices=('proposed', 'tlo', 'none')),
    _p('observer.L', 'float[3]', 'observer gain L (1/s), diagonal', 0.0, 1e4),
    _p('observer.K2', 'float[3]', 'learning gain K2 (1/s per sample), diagonal', 0.0, 1e4),
    _p('observer.K3', 'float[3]', 'delayed learning gain K3 (1/s per sample), diagonal',
       0.0, 1e4),
    _p('observer.k1', 'float', 'learning forgetting factor k1 (1 removes the bias)', 0.0, 1.0),
    _p('observer.frame', 'str', 'frame f is learned in: world (the paper) or body (a speed '
       'lost along the heading stays there when the robot turns)', choices=('world', 'body')),
    _p('observer.calm_gain', 'float', 'share of K2, K3 used while the innovations look like '
       'noise (1: always the full rate)', POS, 1.0),
    _p('observer.load_z', 'float[3]', "innovation's recent mean, in its own standard "
       'deviations, up to which a channel of the learning frame learns at calm_gain (the '
       'full rate from 1.5 more)', 0.0, 100.0, default=[1.0, 1.0, 1.0]),
    _p('observer.load_hold', 'float', 'time constant (s) over which the learning share '
       'falls back to calm_gain once the load evidence is gone (it rises at once); 0: '
       'falls back at once', 0.0, 10.0, default=0.0),
    _p('observer.load_hold_paths', 'bool', 'load_hold on a path too (false: on a path the '
       'share falls back at once)'),
    _p('observer.fast_gain', 'float', 'scale on the loaded part of the learning share '
       "while the command path's delay + speed lag (as modelled, fitted online) is within "
       'fast_samples odometry periods; 1: off', 1.0, 5.0, default=1.0),
    _p('observer.fast_samples', 'float', 'response, in odometry periods (1 / '
       'expected_rate), up to which fast_gain holds; it falls to 1x by 1.25 times it',
       POS, 1000.0, default=10.0),
    _p('observer.calm_at_goal', 'bool', "while a path's goal is held, learn at calm_gain "
       'whatever the innovations look like'),
    # Adaptive barrier gain (docs/method.md, section 3).
    _p('gain.law', 'str', 'barrier (proposed), classic adaptive SMC (ASMC baseline) or '
       'fixed (K = K_a0, no adaptation)', choices=('barrier', 'classic', 'fixed')),
    _p('gain.adaptation_rate', 'float', 'Kbar: dK_a/dt = Kbar |s| in the reaching phase',
       0.0, 1e7),
    _p('gain.K_a0', 'float', 'initial reaching-phase gain K_a(0)', POS, 1e7),
    _p('gain.F', 'float', 'barrier numerator F', POS, 1e4),
    _p('gain.eps', 'float', 'error bound eps (m for x, y; rad for theta)', POS, 10.0),
    _p('gain.barrier', 'str', 'barrier function: F/(eps-|s|) or F|s|/(eps-|s|)',
       choices=('definite', 'semidefinite')),
    _p('gain.K_max', 'float', 'cap on every channel gain', POS, 1e9),
    _p('gain.freeze_when_limited', 'bool', 'anti-windup: hold the gains while the last '
       'command was limited'),
    # Switching and theta_d rate.
    _p('switching.mode', 'str', 'switching function: implicit, sign (paper) or sat',
       choices=('implicit', 'sign', 'sat')),
    _p('switching.phi', 'float', 'boundary-layer width for sat (m or rad)', POS, 10.0),
    _p('switching.max_slope', 'float', 'sat: largest slope K/phi of the boundary layer '
       '(1/s), the layer widening as K grows; 0 = no bound', 0.0, 1e6),
    # Control-law form (controller.py).
    _p('control.theta_d', 'str', 'desired heading from the full (u1, u2) with v = hypot '
       '(the paper) or from the smooth part with a signed v along the heading',
       choices=('full', 'smooth')),
    _p('control.state', 'str', 'pose the law acts on: the measured odometry, the '
       "learning observer's estimate (odometry noise filtered), or the measurement with "
       "only the noise part of the observer's innovation filtered (filtered)",
       choices=('measured', 'estimate', 'filtered')),
    _p('control.blend', 'float', 'estimate, filtered: share of the measurement in the pose '
       '(q_hat + blend (q - q_hat)); 1 = measured', 0.0, 1.0),
    _p('control.heading_blend', 'float', 'estimate, filtered: share of the measurement in the '
       'heading; 1 = measured, smaller filters heading noise out of omega', 0.0, 1.0),
    _p('control.split', 'bool', "smooth form: only f_hat's sideways part turns the "
       'desired heading; its part along the heading goes into v alone'),
    _p('control.along_floor', 'float', 'smooth form: the along-track error may slow the '
       'heading direction to no less than this share of the reference speed (0 = off)',
       0.0, 1.0),
    _p('control.stop_fade', 'float', 'smooth form, on a path: below this reference speed '
       "the heading's sideways correction fades with the larger of the reference speed and "
       'the correction (m/s; 0 = off)', 0.0, 10.0),
    _p('control.k_p', 'float', 'linear position gain k_p (1/s)', 0.0, 1e4),
    _p('control.k_lat', 'float', "smooth form: k_p for the part of s across the reference's "
       'direction, which sets the heading (1/s); -1 = k_p', -1.0, 1e4, default=-1.0),
    _p('control.k_lat_lag', 'float', 'smooth form: a k_lat above k_p falls toward k_p as the '
       "turn's response time T (compensation.delay + lag_omega, or their fits) grows: "
       'min(k_lat, max(k_p, k_lat_lag / T)) (s; 0 = k_lat at any T)', 0.0, 10.0),
    _p('control.k_lat_paths', 'bool', 'smooth form: k_lat on a path only (its corners and '
       'end), k_p across a trajectory'),
    _p('control.k_i', 'float', 'integral sliding surface s = e + k_i int e on x, y (1/s); '
       '0 = s = e, as in the paper', 0.0, 1e3),
    _p('control.k_i_path', 'float', 'k_i on a path (its corners and its held goal; 1/s); '
       '-1 = k_i', -1.0, 1e3, default=-1.0),
    _p('control.i_state', 'str', 'pose the position integral (control.k_i, kanayama.k_i) '
       "integrates: the law's own, or that pose less the sample-to-sample noise of the "
       "observer's innovation (filtered)", choices=('measured', 'filtered')),
    _p('control.i_state_path', 'str', 'control.i_state on a path (its corners and its held '
       'goal); same = control.i_state', choices=('same', 'measured', 'filtered'), default='same'),
    _p('control.i_max', 'float', 'bound on the integral shift k_i int e (m)', 0.0, 1e3),
    _p('control.k_theta', 'float', 'linear heading gain k_theta (1/s)', 0.0, 1e4),
    _p('control.reverse', 'bool', 'smooth form: drive backwards when the velocity to add '
       'points back along the path (else turn round)'),
    _p('theta_d_rate.method', 'str', 'theta_d rate: differentiators, analytic (smooth form '
       'only) or none', choices=('filter', 'levant', 'analytic', 'none')),
    _p('theta_d_rate.time_constant', 'float', 'low-pass time constant of the filter (s)',
       0.0, 10.0),
    _p('theta_d_rate.lipschitz', 'float', 'Levant bound on |theta_d second derivative| '
       '(rad/s^2)', POS, 1e7),
    # Limits for real robots (0 disables).
    _p('limits.v_max', 'float', 'max |v| (m/s), 0 = none', 0.0, 1e3),
    _p('limits.omega_max', 'float', 'max |omega| (rad/s), 0 = none', 0.0, 1e3),
    _p('limits.a_max', 'float', 'max |dv/dt| (m/s^2), 0 = none', 0.0, 1e4),
    _p('limits.alpha_max', 'float', 'max |domega/dt| (rad/s^2), 0 = none', 0.0, 1e4),
    # The robot's command path as the controller models it (actuation.py).
    _p('compensation.delay', 'float', 'transport delay of cmd_vel to the wheels (s): '
       'the observer uses the command that acted, the pose is predicted over the commands '
       'in flight', 0.0, 10.0),
    _p('compensation.predict', 'str', 'what the law takes delay ahead: the whole pose '
       'against the reference there (pose, a Smith predictor), or the heading and the '
       "reference's velocity only, the position error being the one measured now "
       '(feedforward: the disturbance estimate is not extrapolated over the delay); '
       'auto: pose up to 0.03 s of delay; beyond, the predicted heading and the position '
       'the share of the way to the prediction that has predicted best over the last '
       'seconds (from feedforward)',
       choices=('auto', 'pose', 'feedforward')),
    _p('compensation.lag', 'float', "time constant of v through the robot's servos (s), "
       'for the same model; 0 = none', 0.0, 10.0),
    _p('compensation.lag_omega', 'float', 'time constant of omega (s); negative = the same as '
       'compensation.lag', -1.0, 10.0),
    _p('compensation.fit_lag', 'bool', 'fit both lags online from the odometry (0.02-0.5 s), '
       'starting from the values above, which are kept without enough evidence'),
    _p('compensation.fit_delay', 'bool', 'fit the delay online too, upward from '
       'compensation.delay (the least the robot has) to 0.25 s; kept without enough evidence'),
    _p('compensation.fit_warmup', 'float', 'seconds of driving the fits take in before '
       'either moves anything (s)', 0.2, 100.0),
    # Progress control (progress.py): the reference's time slowed when the robot cannot keep up.
    _p('progress.enable', 'bool', 'advance the reference at a rate set by the limits and the '
       'tracking error (stay on the curve, late), instead of on the clock (on time, cutting '
       'across when the robot cannot keep up)'),
    _p('progress.free', 'float', 'share of gain.eps of along-track lag below which the '
       'reference is not slowed', 0.0, 0.99),
    _p('progress.keep_time', 'float', 'share of gain.eps of along-track lag below which the '
       'reference is not slowed while the wheels, net of the learned disturbance, can keep up '
       'and catch up (at or below progress.free: as when they cannot)', 0.0, 10.0),
    _p('progress.r_min', 'float', 'rate the barrier slows the reference to with the robot eps '
       'behind', 0.0, 1.0),
    _p('progress.release', 'float', 's at r_min after which a robot carried off the curve '
       '(2 gain.eps, and further than when the wait began) releases the barrier: on the '
       'clock until it is back within gain.eps of the point (0 = never)', 0.0, 60.0),
    _p('progress.headroom', 'float', 'share of v_max and omega_max the reference may ask for',
       0.05, 1.0),
    _p('progress.r_max', 'float', 'largest rate of the reference time, to catch up', 1.0, 10.0),
    _p('progress.catch_up', 'float', 'rate added per second behind schedule (1/s)', 0.0, 100.0),
    _p('progress.rate', 'float', 'largest change of the rate per second (1/s)', POS, 1e3),
    _p('progress.warn_lag', 'float', 'WARN while further behind schedule than this (s)', 0.0,
       1e6),
    # Controller choice (baselines) and Kanayama gains.
    _p('controller.type', 'str', 'tracking law: the barrier SMC, Kanayama (1990), or '
       "Kanayama with the observer's feed-forward",
       choices=('barrier_smc', 'kanayama', 'kanayama_ff', 'kanayama_i')),
    _p('kanayama.k_x', 'float', 'Kanayama k_x (1/s)', 0.0, 1e4),
    _p('kanayama.k_y', 'float', 'Kanayama k_y (1/m^2)', 0.0, 1e4),
    _p('kanayama.k_th', 'float', 'Kanayama k_theta (1/m)', 0.0, 1e4),
    _p('kanayama.bandwidth', 'float', 'kanayama_i: closed-loop bandwidth w_n the gains are '
       'scheduled for (rad/s); 0 = the fixed k_x, k_y, k_th', 0.0, 1e3),
    _p('kanayama.zeta', 'float', 'kanayama_i: damping ratio of the scheduled loop', POS, 10.0),
    _p('kanayama.k_i', 'float', 'kanayama_i: integral gain on the world-frame position error '
       '(1/s)', 0.0, 1e3),
    _p('kanayama.i_max', 'float', 'kanayama_i: bound on the integral shift (m)', 0.0, 1e3),
    _p('kanayama.speed_floor', 'float', 'kanayama_i: smallest reference speed the gains are '
       'scheduled for (m/s)', POS, 1e3),
    # Reference trajectory.
    _p('reference.type', 'str', 'reference trajectory',
       choices=tuple(references.TYPES) + ('path',)),
    _p('reference.waypoints_file', 'str', 'path: YAML (list of [x, y]) or CSV (x, y) of '
       'waypoints in the odom frame (m)', default=''),
    _p('reference.accel', 'float', 'path: longitudinal acceleration limit (m/s^2)', POS, 1e3,
       default=0.5),
    _p('reference.lateral_accel', 'float', 'path: lateral acceleration limit v^2 kappa '
       '(m/s^2)', POS, 1e3, default=0.5),
    _p('reference.corner_radius', 'float', 'path: radius of the arcs rounding its corners (m)',
       0.0, 1e3, default=0.3),
    _p('reference.goal_tolerance', 'float', 'path: goal reached within this distance of the '
       'last waypoint, once the profile has ended (m)', POS, 1e3, default=0.05),
    _p('reference.goal_hold', 'str', "path: at the goal, stop (zero), along (the law's "
       'speed along the heading, no turning: holds the goal against a load along it, as a '
       'P wheel servo on a slope) or heading (along, and the heading held against a yaw '
       "moment: the path's goal heading, else the direction of its last leg)",
       choices=('stop', 'along', 'heading'), default='stop'),
    _p('reference.goal_steer', 'float', 'path: goal_hold heading: while the held robot moves '
       'along the last leg, its heading is aimed back onto the leg by this x its speed x its '
       "offset across the leg (s/m^2; at most 0.3 rad; at rest the wheels' speed against a "
       "load takes the robot's, at most 0.02 rad; 0 = the leg's heading only)",
       0.0, 1e4, default=0.0),
    _p('reference.goal_heading_tolerance', 'float', 'path: where the last pose sets a '
       'heading, the robot turns in place to it within this (rad)', POS, math.pi,
       default=0.1),
    _p('reference.align_angle', 'float', 'path: a new path starting further than this from '
       'the heading of a robot at rest is turned to in place first (rad)', 0.0, math.pi,
       default=0.785),
    _p('reference.path_timing', 'str', 'path: speed profile within the limits, or the '
       "poses' header stamps as the times to pass them (a trajectory; where they increase)",
       choices=('profile', 'stamps'), default='profile'),
    _p('reference.t0', 'float', 'time the trajectory starts (s)', -1e9, 1e9),
    _p('reference.start', 'float[2]', 'line start [x, y] (m)', -1e6, 1e6),
    _p('reference.heading', 'float', 'line heading (rad)', -math.pi, math.pi),
    _p('reference.speed', 'float', 'line or path speed (m/s)', -1e3, 1e3),
    _p('reference.center', 'float[2]', 'circle or lemniscate center [x, y] (m)', -1e6, 1e6),
    _p('reference.radius', 'float', 'circle radius (m)', POS, 1e6),
    _p('reference.omega', 'float', 'circle or lemniscate angular rate (rad/s)', -1e3, 1e3),
    _p('reference.phase', 'float', 'circle start angle (rad)', -math.pi, math.pi),
    _p('reference.size', 'float', 'lemniscate half-width (m)', POS, 1e6),
    # Simulated robot and scenario.
    _p('sim.rate', 'float', 'odometry and control rate (Hz)', 1.0, 1e4),
    _p('sim.duration', 'float', 'scenario length (s)', 0.0, 1e7),
    _p('sim.initial_pose', 'float[3]', 'initial pose [x (m), y (m), theta (rad)]', -1e6, 1e6),
    _p('sim.max_step', 'float', 'largest plant integration sub-step (s)', 1e-6, 1.0),
    _p('sim.odom_noise_std', 'float[3]', 'odometry noise std [m, m, rad]', 0.0, 1e3),
    _p('sim.odometry', 'str', 'odometry pose: the true pose (pose, plus the noise: a '
       'localisation) or dead-reckoned from the wheels with the nominal radius and track '
       '(wheels, as diff_drive_controller: calibration error drifts, a slide does not '
       'show)', choices=wheel_odometry.ODOMETRY, default='pose'),
    _p('sim.encoder_ticks', 'int', 'encoder counts per wheel revolution for wheels (0 = '
       'exact angles)', 0, 10**7, default=0),
    _p('sim.gyro_yaw', 'bool', 'wheels: the heading change from a gyro (the true yaw, no '
       'drift) instead of the wheels', default=False),
    _p('sim.seed', 'int', 'seed for odometry noise', 0, 2**31 - 1),
    # A lossy odometry link (faults.py), for sim_robot and the offline simulation.
    _p('faults.drop', 'float', 'probability that an odometry sample is lost', 0.0, 1.0,
       default=0.0),
    _p('faults.drop_window', 'float[2]', '[start, end) of the losses (s)', 0.0, 1e9,
       default=[0.0, 1e9]),
    _p('faults.jitter', 'float', 'largest extra delay of an odometry sample (s, uniform): '
       'samples overtake each other', 0.0, 10.0, default=0.0),
    _p('faults.jitter_window', 'float[2]', '[start, end) of the jitter (s)', 0.0, 1e9,
       default=[0.0, 1e9]),
    _p('faults.duplicate', 'float', 'probability that an odometry sample arrives twice',
       0.0, 1.0, default=0.0),
    _p('faults.duplicate_window', 'float[2]', '[start, end) of the duplicates (s)', 0.0,
       1e9, default=[0.0, 1e9]),
    _p('faults.blackout_at', 'float', 'start of an odometry blackout (s); negative: none',
       -1.0, 1e9, default=-1.0),
    _p('faults.blackout_for', 'float', 'length of the blackout (s)', 0.0, 1e9, default=0.0),
    _p('faults.reset_at', 'float', 'time the published pose restarts at zero, as a '
       'restarted diff_drive_controller does (s); negative: never', -1.0, 1e9,
       default=-1.0),
    # Simulated robot (robots.py): the paper's unicycle or a wheel-level diff drive.
    _p('robot.model', 'str', 'simulated robot', choices=('unicycle', 'diff_drive')),
    _p('robot.delay', 'int', 'transport delay of commands (control samples)', 0, 100),
    _p('robot.wheel_radius', 'float', 'nominal wheel radius (m)', POS, 10.0),
    _p('robot.track', 'float', 'nominal track, wheel to wheel (m)', POS, 100.0),
    _p('robot.radius_error', 'float[2]', 'true radius error of the left, right wheel '
       '(fraction)', -0.5, 0.5),
    _p('robot.track_error', 'float', 'true track error (fraction)', -0.5, 0.5),
    _p('robot.mass', 'float', 'mass (kg)', POS, 1e5),
    _p('robot.inertia', 'float', 'yaw inertia (kg m^2)', POS, 1e6),
    _p('robot.servo_time_constant', 'float', 'wheel velocity servo time constant (s); '
       '0 = ideal', 0.0, 10.0),
    _p('robot.torque_max', 'float', 'wheel torque limit (N m); 0 = none', 0.0, 1e5),
    _p('robot.servo_integral', 'float', 'integral time of a PI wheel servo (s); 0 = '
       'proportional only', 0.0, 100.0, default=0.0),
    _p('robot.coulomb', 'float', 'rolling resistance per wheel (N m); 0 = none', 0.0, 1e4,
       default=0.0),
    _p('robot.lateral_static', 'float', 'sideways force the tyres hold without sliding (N); '
       '0 = they slide under any', 0.0, 1e6, default=0.0),
    _p('robot.lateral_damping', 'float', 'sideways tyre force per sliding speed (N s/m); '
       '0 = no sliding', 0.0, 1e7),
    _p('push.force', 'float[3]', 'world-frame push on the diff drive [Fx (N), Fy (N), '
       'Mz (N m)]', -1e5, 1e5),
    _p('push.start', 'float', 'push onset (s)', 0.0, 1e9),
    _p('push.end', 'float', 'push end (s); 0 = never', 0.0, 1e9),
    _p('disturbance.type', 'str', 'injected disturbance profile',
       choices=tuple(disturbances.TYPES)),
    _p('disturbance.start', 'float', 'disturbance onset (s)', 0.0, 1e9),
    _p('disturbance.end', 'float', 'disturbance end (s); 0 = never', 0.0, 1e9),
    _p('disturbance.value', 'float[3]', 'step or constant value [m/s, m/s, rad/s]',
       -1e3, 1e3),
    _p('disturbance.amplitude', 'float[3]', 'sinusoid amplitude [m/s, m/s, rad/s]',
       -1e3, 1e3),
    _p('disturbance.frequency', 'float[3]', 'sinusoid angular frequency (rad/s)', 0.0, 1e4),
    _p('disturbance.phase', 'float[3]', 'sinusoid phase (rad)', -1e3, 1e3),
    _p('disturbance.offset', 'float[3]', 'sinusoid offset [m/s, m/s, rad/s]', -1e3, 1e3),
    _p('disturbance.std', 'float[3]', 'noise standard deviation [m/s, m/s, rad/s]', 0.0, 1e3),
    _p('disturbance.cutoff_hz', 'float', 'noise bandwidth (Hz)', POS, 1e4),
    _p('disturbance.seed', 'int', 'noise seed', 0, 2**31 - 1),
    # ---- Node runtime settings (defaults here: they are not tuning numbers). ----
    _p('frame_id', 'str', 'world frame of odometry and reference (REP-105)', default='odom'),
    _p('child_frame_id', 'str', 'robot body frame (REP-105)', default='base_link'),
    _p('cmd_vel_stamped', 'bool', 'cmd_vel as TwistStamped (Jazzy diff_drive_controller) '
       'instead of Twist', default=False),
    _p('observer.source', 'str', 'where the controller takes f_hat from: auto (topic when '
       'published, else internal), topic, internal, none',
       choices=('auto', 'topic', 'internal', 'none'), default='auto'),
    _p('observer.max_tau', 'float', 'odometry gap (s) above which the observer resets: its '
       'discrete update needs L tau < 2 (0.2 s with L = 10)', 1e-4, 1e3, default=0.1),
    _p('reference.source', 'str', 'where the controller takes the reference from: auto '
       '(topic when published, else parameters), topic, internal',
       choices=('auto', 'topic', 'internal'), default='auto'),
    _p('reference.trigger', 'str', 'reference node publishes once per odometry sample '
       '(same stamp) or on a timer', choices=('odom', 'timer'), default='odom'),
    _p('reference.rate', 'float', 'reference publish rate for trigger timer (Hz)', 0.1, 1e4,
       default=100.0),
    _p('reference.start_on_odom', 'bool', 'trajectory time starts at the first odometry '
       '(else at node-clock time reference.t0)', default=True),
    _p('reference.path_duration', 'float', 'length of the published reference_path (s)',
       0.0, 1e5, default=60.0),
    _p('reference.path_resolution', 'float', 'time between reference_path poses (s)',
       1e-3, 1e3, default=0.1),
    _p('odom_timeout', 'float', 'odometry older than this (s, node clock) stops the robot',
       1e-3, 60.0, default=0.5),
    _p('odom_gap.coast', 'bool', 'while an odometry sample is overdue (1.5 periods, up to '
       'odom_timeout) run the law once a period on the pose predicted from the last sample '
       'and the commands sent since; false: the last command stands', default=True),
    _p('odom_jump.action', 'str', 'odometry that jumps further than the robot can move (a '
       'reset): reanchor keeps the trajectory on the same physical path, stop sends zero '
       'until ~/reset (an external reference always stops)', choices=('reanchor', 'stop'),
       default='reanchor'),
    _p('odom_jump.distance', 'float', 'position change beyond the modelled motion and the '
       'limits that counts as a jump (m)', POS, 1e6, default=0.1),
    _p('odom_jump.angle', 'float', 'heading change beyond the modelled motion and the limits '
       'that counts as a jump (rad), with or without a position jump', POS,
       2 * math.pi, default=0.3),
    _p('input_wait', 'float', 'longest wait (s, wall) for the estimate or reference that '
       'matches an odometry stamp before the latest one is used', 0.0, 10.0, default=0.05),
    _p('expected_rate', 'float', 'odometry rate the controller expects (Hz): tau of the first '
       'sample, and the loop-rate check in diagnostics', 0.1, 1e5, default=100.0),
    _p('managed', 'bool', 'controller: a lifecycle node (unconfigured at start; configure '
       'and activate through ~/change_state, silent until active); false: active at start',
       default=False),
    _p('publish_state', 'bool', 'controller publishes controller_state (for bags and reports)',
       default=True),
    _p('diagnostics_period', 'float', 'period of /diagnostics (s, node clock)', 0.01, 3600.0,
       default=1.0),
    _p('diagnostics.band_time', 'float', 'WARN when a position |s| stays above eps this long '
       '(s)', 0.0, 3600.0, default=1.0),
    _p('diagnostics.limited_share', 'float', 'WARN when more than this share of the last '
       "second's commands the limits held back (more than two samples of their rate)", 0.0, 1.0,
       default=0.5),
    _p('diagnostics.error_limit', 'float', 'ERROR when the position error exceeds this (m)',
       POS, 1e6, default=0.5),
    _p('clock.mode', 'str', 'sim_robot time: realtime (system clock), scaled (simulated '
       'time at rate_factor), lockstep (advance once the command for the step arrived)',
       choices=('realtime', 'scaled', 'lockstep'), default='realtime'),
    _p('clock.rate_factor', 'float', 'simulated seconds per wall second in scaled mode',
       1e-3, 1e3, default=1.0),
    _p('clock.step_timeout', 'float', 'lockstep: wall seconds to wait for a command before '
       'sending the step again', 1e-3, 60.0, default=0.25),
    _p('clock.max_resends', 'int', 'lockstep: times a step is sent again before it advances '
       'holding the last command', 0, 1000, default=20),
    _p('lockstep.min_odom_subscribers', 'int', 'lockstep starts once odom has this many '
       'subscribers', 0, 1000, default=1),
    _p('lockstep.min_clock_subscribers', 'int', 'lockstep starts once /clock has this many '
       'subscribers', 0, 1000, default=0),
    _p('lockstep.settle_time', 'float', 'wall seconds to let discovery settle once the '
       'subscribers are there, before the first step', 0.0, 60.0, default=1.0),
    _p('lockstep.start_timeout', 'float', 'wall seconds to wait for subscribers before '
       'starting anyway', 0.0, 3600.0, default=30.0),
    _p('lockstep.wait_for_recorder', 'bool', 'lockstep: also wait for the recorder to say '
       'on recorder/ready that it is matched with every publisher it waits for',
       default=False),
    _p('identify.duration', 'float', 'length of the identify excitation (s): steps in v, then '
       'in omega, at most 40 s', 13.4, 40.0, default=30.0),
    _p('identify.amplitude', 'float', 'share of limits.v_max and limits.omega_max the '
       'excitation steps to', 0.05, 1.0, default=1.0),
    _p('identify.output', 'str', 'params file the identify node writes',
       default='identified_robot.yaml'),
    _p('sim.exit_at_end', 'bool', 'sim_robot exits after sim.duration (0 = run forever)',
       default=False),
    _p('bag.path', 'str', 'output folder of the rosbag2 (MCAP); empty: rosbag2_<date>',
       default=''),
    _p('bag.compression', 'str', 'MCAP chunk compression', choices=('zstd', 'lz4', 'none'),
       default='zstd'),
    _p('bag.max_size', 'int', 'split the bag past this many bytes per file (0: never)',
       0, 2**62, default=0),
    _p('bag.max_duration', 'float', 'split the bag past this many seconds per file (0: never)',
       0.0, 1e9, default=0.0),
    _p('replay.bag', 'str', 'rosbag2 folder to replay (MCAP or sqlite3)', default=''),
    _p('replay.rate', 'float', 'replay speed factor (2: twice as fast)', 1e-3, 1e3,
       default=1.0),
    _p('replay.loop', 'bool', 'start again at the end (simulated time jumps back)',
       default=False),
    _p('replay.topics', 'str[]', 'topics to replay (empty: all)', default=['']),
    _p('replay.clock', 'bool', 'publish /clock from the bag time', default=True),
    _p('viewer.host', 'str', 'address the Foxglove WebSocket server listens on (127.0.0.1: '
       'this machine only; 0.0.0.0 opens it to the network)', default='127.0.0.1'),
    _p('viewer.port', 'int', 'port of the Foxglove WebSocket server (0: any free port)', 0,
       65535, default=8765),
    _p('viewer.topics', 'str[]', 'topics shown live (relative names resolve in the namespace)',
       default=list(topics.VIEWED)),
    _p('viewer.trajectory_length', 'int', 'poses kept in /viewer/trajectory', 1, 1000000,
       default=20000),
    _p('replay.service_events', 'bool', 'also replay service-event topics (*/srv/*_Event)',
       default=False),
    _p('replay.clock_period', 'float', 'publish /clock at least this often (s of bag time)',
       1e-4, 10.0, default=0.01),
    _p('replay.start_delay', 'float', 'wall seconds to wait for subscribers before playing',
       0.0, 600.0, default=1.0),
    _p('replay.wait_subscribers', 'int', 'play once every topic has this many matched '
       'subscribers (or after replay.wait_timeout)', 0, 1000, default=0),
    _p('replay.wait_timeout', 'float', 'longest wall wait for replay.wait_subscribers (s)',
       0.0, 3600.0, default=30.0),
    _p('replay.exit_at_end', 'bool', 'exit after the last message (when not looping)',
       default=True),
    _p('bag.topics', 'str[]', 'topics to record (relative names follow the namespace)',
       default=list(topics.RECORDED)),
    _p('bag.wait_for_publishers', 'str[]', 'of the topics in bag.topics, those that must each '
       'have a matched publisher before the recorder says true on ~/ready (empty: at once)',
       default=['']),
]}


def group(*prefixes, exclude=()):
    """
    Names of the parameters under the given prefixes, in schema order.

    Nodes declare their parameters as groups, so a parameter added to the schema under a
    group's prefix (a new reference's reference.*) reaches every node using that group.
    """
    return tuple(n for n in SPECS if n.startswith(prefixes) and n not in exclude)


# Where each node's parameters come from. The node-side settings (sources, time-outs,
# publishing) are named, the tuning groups are whole prefixes.
OBSERVER_TUNING = group('observer.', exclude=('observer.source', 'observer.max_tau'))
TRAJECTORY = group('reference.', exclude=(
    'reference.source', 'reference.trigger', 'reference.rate', 'reference.start_on_odom',
    'reference.path_duration', 'reference.path_resolution'))
CONTROL_TUNING = OBSERVER_TUNING + group(
    'gain.', 'switching.', 'control.', 'compensation.', 'theta_d_rate.', 'limits.',
    'controller.', 'kanayama.', 'progress.')


def validate(name, value):
    """Validate one parameter by name; raise ParameterError naming value and range."""
    if name not in SPECS:
        raise ParameterError(f'unknown parameter {name!r}')
    return SPECS[name].validate(value)


def config_dir():
    """Return the directory holding the preset YAML files (source tree, then install share)."""
    candidates = [Path(__file__).resolve().parents[2] / 'config',
                  Path(sys.prefix) / 'share' / 'btsmc_ros' / 'config']
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('btsmc_ros')) / 'config')
    except Exception:  # noqa: B902 - not installed with ament: the other places remain
        pass
    for c in candidates:
        if (c / 'recommended.yaml').is_file():
            return c
    raise FileNotFoundError(f'no btsmc_ros config directory in {candidates}')


def _flatten(tree, prefix=''):
    out = {}
    for k, v in tree.items():
        key = f'{prefix}{k}'
        if isinstance(v, dict):
            out.update(_flatten(v, key + '.'))
        else:
            out[key] = v
    return out


def read_params_file(path, node='/**'):
    """
    Read a ROS 2 params file; return the flat {dotted name: value} for ``node``.

    Entries under ``/**`` apply to every node; a section for ``node`` overrides them.
    """
    with open(path) as fh:
        doc = yaml.safe_load(fh) or {}
    flat = {}
    for key in ('/**', node):
        sect = doc.get(key, {})
        flat.update(_flatten(sect.get('ros__parameters', {})) if sect else {})
    return flat


def preset_path(name):
    """Path of a preset by name ('paper', 'recommended') or a path to a YAML file."""
    if os.sep in str(name) or str(name).endswith(('.yaml', '.yml')):
        return Path(name)
    return config_dir() / f'{name}.yaml'


def load_preset(name='recommended', overrides=None):
    """
    Return the full validated parameter set: recommended values, then preset, overrides.

    Unknown names in the package's namespaces are refused (a typo must not pass silently).
    """
    params = {n: s.default for n, s in SPECS.items() if s.default is not None}
    params.update(read_params_file(preset_path('recommended')))
    if str(name) != 'recommended':
        params.update(read_params_file(preset_path(name)))
    params.update(overrides or {})
    spaces = {n.split('.')[0] for n in SPECS if '.' in n}
    out = {}
    for k, v in params.items():
        if k in SPECS:
            out[k] = validate(k, v)
        elif k.split('.')[0] in spaces:
            raise ParameterError(f'unknown parameter {k!r} in preset {name!r}')
    missing = sorted(set(SPECS) - set(out))
    if missing:
        raise ParameterError(f'preset {name!r} leaves parameters unset: {missing}')
    return out
