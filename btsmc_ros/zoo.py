"""
The robot zoo: every tracking law on robots from the ideal unicycle to a realistic one.

Rows add one effect at a time to the wheel-level differential drive (robots.py), then all
of them at once; each runs at 50 and 100 Hz on four references (the real-robot preset's
1 m circle, a lemniscate, the paper's curve, an L-shaped path of waypoints) under three
disturbances (none, the paper's kinematic one from 30 s, a push from 10 s). Columns are
the tracking laws, each from its preset. Figures: max and RMS position error |p - p_d| of
the true pose over the last 10 s, command total variation, share of limited commands,
divergence.

Used by ``btsmc-bench --zoo`` (docs/robustness.md) and by the tests.
"""

import functools
import itertools
import math

import numpy as np

from .core.params import config_dir, load_preset, SPECS
from .core.reference_spec import from_spec
from .core.simulation import simulate

DURATION = 40.0  # s; the paper's disturbance starts at 30 s, the push at 10 s
WINDOW = 10.0    # s at the end over which the errors are taken
NOISE = [0.002, 0.002, 0.002]
CALIBRATION = {'robot.radius_error': [0.03, -0.01], 'robot.track_error': 0.03}
SERVO = {'robot.servo_time_constant': 0.05}
LIMITS = {'robot.torque_max': 5.0, 'limits.v_max': 0.5, 'limits.omega_max': 1.5,
          'limits.a_max': 1.0, 'limits.alpha_max': 3.0}
EFFECTS = {
    'ideal': {},
    'noise': {'sim.odom_noise_std': NOISE},
    'delay1': {'robot.delay': 1},
    'delay2': {'robot.delay': 2},
    'servo': SERVO,
    'limits': LIMITS,
    'calibration': CALIBRATION,
    'all': {'sim.odom_noise_std': NOISE, 'robot.delay': 1, **SERVO, **LIMITS, **CALIBRATION},
}
EFFECT_TEXT = {
    'ideal': 'ideal servos, no error (the kinematic unicycle)',
    'noise': '+ odometry noise 2 mm, 2 mm, 0.002 rad',
    'delay1': '+ 1 sample of command delay',
    'delay2': '+ 2 samples of command delay',
    'servo': '+ 50 ms wheel servo lag',
    'limits': '+ controller limits (0.5 m/s, 1.5 rad/s, 1 m/s^2, 3 rad/s^2) and 5 N m wheel '
              'torque',
    'calibration': '+ wheel radii +3 % / -1 %, track +3 %',
    'all': 'all of the above (1 sample of delay)',
}
# Stress rows: the 'all' robot with one effect made harsher, to show where the real-robot
# law stops holding (btsmc-bench --zoo --effects stress).
ALL = EFFECTS['all']
STRESS = {
    'all_servo100': {**ALL, 'robot.servo_time_constant': 0.10},
    'all_servo150': {**ALL, 'robot.servo_time_constant': 0.15},
    'all_servo250': {**ALL, 'robot.servo_time_constant': 0.25},
    'all_delay3': {**ALL, 'robot.delay': 3},
    'all_delay8': {**ALL, 'robot.delay': 8},
    'all_noise5mm': {**ALL, 'sim.odom_noise_std': [0.005, 0.005, 0.005]},
    'all_torque2': {**ALL, 'robot.torque_max': 2.0},
    'all_calib5': {**ALL, 'robot.radius_error': [0.05, -0.03], 'robot.track_error': 0.05},
}
EFFECT_TEXT.update({
    'all_servo100': "'all' with a 100 ms servo time constant",
    'all_servo150': "'all' with a 150 ms servo time constant",
    'all_servo250': "'all' with a 250 ms servo time constant (five times the preset's model)",
    'all_delay3': "'all' with 3 samples of delay (compensation still set for 1)",
    'all_delay8': "'all' with 8 samples of delay (160 ms at 50 Hz; compensation set for 1)",
    'all_noise5mm': "'all' with 5 mm, 5 mm, 0.005 rad odometry noise",
    'all_torque2': "'all' with a 2 N m wheel torque limit",
    'all_calib5': "'all' with radii +5 % / -3 %, track +5 %",
})
# Plant rows: the 'all' robot with what a real drive train adds and the base plant leaves
# out (btsmc-bench --zoo --effects plant): PI wheel servos, rolling resistance, tyres that
# grip below mu m g (0.7 x 22.6 kg x 9.81: 155 N, so the 40 N push no longer slides them).
GRIP = {'robot.lateral_static': 155.0}
FRICTION = {'robot.coulomb': 0.25}
PLANT = {
    'all_pi': {**ALL, 'robot.servo_integral': 0.1},
    'all_pi_servo150': {**ALL, 'robot.servo_time_constant': 0.15,
                        'robot.servo_integral': 0.3},
    # Integral time = its time constant: underdamped, a response the delay fit takes for
    # 125 ms of dead time (docs/method.md 6.8).
    'all_pi_servo250': {**ALL, 'robot.servo_time_constant': 0.25,
                        'robot.servo_integral': 0.25},
    'all_friction': {**ALL, **FRICTION},
    'all_grip': {**ALL, **GRIP},
    'all_plant': {**ALL, 'robot.servo_integral': 0.1, **FRICTION, **GRIP},
}
EFFECT_TEXT.update({
    'all_pi': "'all' with PI wheel servos (integral time 0.1 s)",
    'all_pi_servo150': "'all' with 150 ms PI wheel servos (integral time 0.3 s)",
    'all_pi_servo250': "'all' with 250 ms PI wheel servos (integral time 0.25 s: underdamped)",
    'all_friction': "'all' with 0.25 N m of rolling resistance per wheel",
    'all_grip': "'all' with tyres that hold 155 N sideways before sliding",
    'all_plant': "'all' with PI servos, rolling resistance and gripping tyres",
})
# Fault rows: the 'all' robot, its odometry through a lossy link (core/faults.py) during
# the measured last 10 s, to compare with the 'all' row over the same window
# (btsmc-bench --zoo --effects faults).
FAULT_START = DURATION - WINDOW
FAULTS = {
    'all_drop20': {**ALL, 'faults.drop': 0.2, 'faults.drop_window': [FAULT_START, DURATION]},
    'all_jitter': {**ALL, 'faults.jitter': 0.04,
                   'faults.jitter_window': [FAULT_START, DURATION]},
    'all_duplicate': {**ALL, 'faults.duplicate': 1.0,
                      'faults.duplicate_window': [FAULT_START, DURATION]},
    'all_blackout': {**ALL, 'faults.blackout_at': FAULT_START + 3.0,
                     'faults.blackout_for': 0.5},
    'all_reset': {**ALL, 'faults.reset_at': FAULT_START + 5.0},
    # One after the other, as a bad Wi-Fi link does them.
    'all_lossy': {**ALL, 'faults.drop': 0.2,
                  'faults.drop_window': [FAULT_START, FAULT_START + 3.0],
                  'faults.jitter': 0.04,
                  'faults.jitter_window': [FAULT_START + 3.0, FAULT_START + 6.0],
                  'faults.blackout_at': FAULT_START + 6.0, 'faults.blackout_for': 0.5,
                  'faults.duplicate': 1.0,
                  'faults.duplicate_window': [FAULT_START + 7.0, FAULT_START + 9.0]},
}
EFFECT_TEXT.update({
    'all_drop20': "'all' losing 20 % of its odometry samples over the last 10 s",
    'all_jitter': "'all' with 0-40 ms of random odometry delay (reordered) over the last 10 s",
    'all_duplicate': "'all' with every odometry sample twice over the last 10 s",
    'all_blackout': "'all' with no odometry for 0.5 s at 33 s (past odom_timeout)",
    'all_reset': "'all' with its odometry restarting at zero at 35 s",
    'all_lossy': "'all' with 20 % lost [30, 33) s, 0-40 ms jitter [33, 36) s, a 0.5 s "
                 'blackout at 36 s, every sample twice [37, 39) s',
})
# Trajectories faster than the robot: the 'all' robot with v_max 0.25 m/s under references
# 1.75 times as fast (the circle at 0.35 m/s), v_max not raised to what the task needs
# (btsmc-bench --zoo --effects fast).
FAST_FACTOR = 1.75
FAST = {'all_fast': {**ALL, 'limits.v_max': 0.25},
        'all_fast_torque2': {**ALL, 'limits.v_max': 0.25, 'robot.torque_max': 2.0}}
EFFECT_TEXT.update({
    'all_fast': "'all' with v_max 0.25 m/s under references 1.75x as fast (circle 0.35 m/s)",
    'all_fast_torque2': "'all_fast' with a 2 N m wheel torque limit (the push beyond it)",
})
# Odometry from the wheels, as diff_drive_controller publishes it (sim.odometry wheels,
# 4096 counts per wheel revolution, no white noise): what the wheels do not turn for (the
# zoo's tyres sliding under the push) does not show, and a calibration error drifts
# (btsmc-bench --zoo --effects wheels).
WHEEL_ODOMETRY = {'sim.odometry': 'wheels', 'sim.encoder_ticks': 4096,
                  'sim.odom_noise_std': [0.0, 0.0, 0.0]}
CALIBRATED = {'robot.radius_error': [0.0, 0.0], 'robot.track_error': 0.0}
WHEELS = {
    'all_wheels': {**ALL, **WHEEL_ODOMETRY, **CALIBRATED},
    'all_wheels_servo150': {**ALL, **WHEEL_ODOMETRY, **CALIBRATED,
                            'robot.servo_time_constant': 0.15},
    'all_wheels_grip': {**ALL, **WHEEL_ODOMETRY, **CALIBRATED, **GRIP},
    'all_wheels_calib': {**ALL, **WHEEL_ODOMETRY},
    'all_wheels_gyro': {**ALL, **WHEEL_ODOMETRY, 'sim.gyro_yaw': True},
}
EFFECT_TEXT.update({
    'all_wheels': "'all' with odometry from 4096-count wheel encoders instead of the pose "
                  'and its noise, the wheels calibrated',
    'all_wheels_servo150': "'all_wheels' with a 150 ms servo time constant",
    'all_wheels_grip': "'all_wheels' with tyres that hold 155 N sideways before sliding",
    'all_wheels_calib': "'all_wheels' with 'all's calibration error (radii +3 % / -1 %, "
                        'track +3 %): the odometry drifts',
    'all_wheels_gyro': "'all_wheels_calib' with the heading from a gyro: the radii's "
                       'scale error is left',
})
ALL_EFFECTS = {**EFFECTS, **STRESS, **PLANT, **FAULTS, **FAST, **WHEELS}
REFERENCES = {
    'circle': {'reference.type': 'circle', 'reference.center': [0.0, 1.0],
               'reference.radius': 1.0, 'reference.phase': -math.pi / 2,
               'reference.omega': 0.2, 'sim.initial_pose': [0.0, 0.0, 0.0]},
    'lemniscate': {'reference.type': 'lemniscate', 'reference.center': [0.0, 0.0],
                   'reference.size': 1.5, 'reference.omega': 0.15,
                   'sim.initial_pose': [0.0, 0.0, math.atan2(1.0, 1.0)]},
    'paper': {'reference.type': 'paper', 'sim.initial_pose': [-2.0, 2.0, 0.0]},
    # config/waypoints_example.yaml: an L of 2 m + 2 m at 0.3 m/s, at rest at its end by
    # about 14 s, so the last 10 s measure how well the goal is reached and held.
    'path': {'reference.type': 'path', 'reference.speed': 0.3,
             'reference.waypoints_file': str(config_dir() / 'waypoints_example.yaml'),
             'sim.initial_pose': [0.0, 0.0, 0.0]},
}
DISTURBANCES = {
    'none': {'disturbance.type': 'none'},
    'paper': {'disturbance.type': 'paper', 'disturbance.start': 30.0},
    # 40 N sideways in the world frame and 2 N m of yaw (a low-friction tyre); the tyres
    # slide sideways against 1000 N s/m.
    'push': {'disturbance.type': 'none', 'push.force': [0.0, 40.0, 2.0], 'push.start': 10.0,
             'robot.lateral_damping': 1000.0},
}
# The loop's settings under the baselines, each their better one: the whole pose predicted
# over the delay, whatever it is (better for them than the feedforward form, docs/method.md
# 6.8). They hold a path's goal as the preset does (reference.goal_hold, goal_steer), and
# integral action integrates the pose less the odometry's noise on a trajectory and the
# measured pose on a path (control.i_state, i_state_path: its better form on each). Its
# filter reads the loop's learning observer: observer.load_hold and observer.fast_gain are
# kept off for it, as its records were measured; integral action with each was measured
# as a column of its own in the section that brought it (docs/robustness.md, "The learning
# share held after a load", "A load learned faster behind a quick servo").
BASELINE_LOOP = {'control.state': 'measured', 'progress.enable': False,
                 'compensation.predict': 'pose', 'control.i_state': 'filtered',
                 'control.i_state_path': 'measured', 'observer.load_hold': 0.0,
                 'observer.fast_gain': 1.0}
# Columns: (name, preset, overrides). Kanayama acts on the raw odometry, as the classic law
# does; the real-robot preset's observer drives the Kanayama feed-forward column, so that
# column differs from Kanayama by f_hat alone.
CONTROLLERS = {
    'real_robot': ('diff_drive_robot', {}),
    'recommended': ('recommended', {}),
    'paper_literal': ('paper', {}),
    'asmc': ('diff_drive_robot', {'gain.law': 'classic'}),
    'fixed_gain': ('diff_drive_robot', {'gain.law': 'fixed', 'gain.K_a0': 1.0}),
    'kanayama': ('diff_drive_robot', {'controller.type': 'kanayama', **BASELINE_LOOP}),
    # The strong simple baseline: Kanayama gain-scheduled for 2.5 rad/s with integral action
    # on the position (anti-windup), on the raw odometry (btsmc_ros/core/baselines.py).
    'kanayama_i': ('diff_drive_robot', {'controller.type': 'kanayama_i', **BASELINE_LOOP}),
    'kanayama_ff': ('diff_drive_robot', {'controller.type': 'kanayama_ff', **BASELINE_LOOP}),
}
# What each part of the real-robot law contributes: the preset with one part taken out
# (btsmc-bench --zoo --controllers real_robot,no_body_frame,...).
ABLATIONS = {
    'no_body_frame': ('diff_drive_robot', {'observer.frame': 'world'}),
    # The full learning rate always (observer.calm_gain off).
    'no_calm_gain': ('diff_drive_robot', {'observer.calm_gain': 1.0}),
    # The whole pose predicted over the delay whatever it is (the preset before
    # compensation.predict; the preset's auto gives the same up to 0.03 s), and the
    # feedforward form whatever it is.
    'pose_prediction': ('diff_drive_robot', {'compensation.predict': 'pose'}),
    'feedforward': ('diff_drive_robot', {'compensation.predict': 'feedforward'}),
    'no_split': ('diff_drive_robot', {'control.split': False}),
    'no_along_floor': ('diff_drive_robot', {'control.along_floor': 0.0}),
    'no_observer': ('diff_drive_robot', {'observer.type': 'none'}),
    'no_integral': ('diff_drive_robot', {'control.k_i': 0.0, 'control.k_i_path': 0.0}),
    # The integral fed the odometry's noise too, at the path's k_i everywhere (the preset
    # before control.i_state).
    'raw_integral': ('diff_drive_robot', {'control.i_state': 'measured', 'control.k_i': 1.0}),
    'no_progress': ('diff_drive_robot', {'progress.enable': False}),
    # The servos' lag as configured only, not fitted while driving.
    'no_fit_lag': ('diff_drive_robot', {'compensation.fit_lag': False}),
    # The goal held along the heading without holding the heading (the preset before).
    'hold_along': ('diff_drive_robot', {'reference.goal_hold': 'along'}),
    # The goal's heading held on the last leg's, not aimed back onto the leg as the held
    # robot moves along it (the preset before reference.goal_steer).
    'no_goal_steer': ('diff_drive_robot', {'reference.goal_steer': 0.0}),
    'no_switching': ('diff_drive_robot', {'gain.law': 'fixed', 'gain.K_a0': 1e-9}),
    # The preset before the integral surface (k_p 2, layer slope 4).
    'before_integral': ('diff_drive_robot', {'control.k_i': 0.0, 'control.k_i_path': 0.0,
                                             'control.k_p': 2.0,
                                             'switching.max_slope': 4.0,
                                             'progress.enable': False,
                                             'compensation.predict': 'pose',
                                             'reference.goal_steer': 0.0}),
    # The preset before the body-frame observer, the split and the floor as well.
    'previous_preset': ('diff_drive_robot', {
        'observer.frame': 'world', 'control.split': False, 'control.along_floor': 0.0,
        'control.state': 'estimate', 'control.heading_blend': 0.2, 'control.k_theta': 4.0,
        'switching.max_slope': 3.0, 'control.k_i': 0.0, 'control.k_i_path': 0.0,
        'control.k_p': 2.0,
        'progress.enable': False, 'compensation.predict': 'pose', 'reference.goal_steer': 0.0}),
}
# The real-robot preset with the file btsmc-identify writes for the row's robot, at the
# row's rate (btsmc-bench --zoo --identify).
IDENTIFIED = {'identified': ('diff_drive_robot', {})}
ALL_CONTROLLERS = {**CONTROLLERS, **ABLATIONS, **IDENTIFIED}
BASELINES = ('kanayama', 'kanayama_i')  # the targets compare with the stronger per row
CONTOUR_FROM = 0.05  # m: a run further off than this records its contour error too
BEYOND = 0.3  # m: a row every law ends this far off on the clock is beyond the limits
RATES = (50.0, 100.0)
ROBOT = {'robot.model': 'diff_drive', 'sim.duration': DURATION}


def required_speed(ref_over, dist_over):
    """Largest |xd_dot - f| (m/s) of a reference/disturbance pair: what v_max must allow."""
    from .core.disturbances import from_spec as dist_from_spec
    from .core.factory import disturbance_spec, reference_spec
    p = load_preset('recommended', {**ref_over, **dist_over})
    ref = from_spec(reference_spec(p))
    ts = np.arange(0.0, DURATION, 0.05)
    f = dist_from_spec(disturbance_spec(p)).values(ts)
    vel = np.array([ref.sample(t).vel for t in ts])
    return float(np.max(np.hypot(vel[:, 0] - f[:, 0], vel[:, 1] - f[:, 1])))


def required_change(ref_over, dist_over):
    """
    Return (largest step in m/s, largest rate in m/s^2) of xd_dot - f over a run.

    What the wheels must add changes by this much: a row whose disturbance steps by more
    than the robot can change its speed in a sample, or changes faster than a_max, cannot
    be tracked by any law within the limits.
    """
    from .core.disturbances import from_spec as dist_from_spec
    from .core.factory import disturbance_spec, reference_spec
    p = load_preset('recommended', {**ref_over, **dist_over})
    ref = from_spec(reference_spec(p))
    dt = 0.001
    ts = np.arange(0.0, DURATION, dt)
    f = dist_from_spec(disturbance_spec(p)).values(ts)
    vel = np.array([ref.sample(t).vel for t in ts])
    w = vel - f[:, :2]
    d = np.hypot(*np.diff(w, axis=0).T)
    step = float(d.max())
    smooth = d < 0.01  # away from steps
    return step, float((d[smooth] / dt).max()) if smooth.any() else 0.0


def plan(effects=None, rates=None, references=None, disturbances=None, controllers=None,
         seeds=(0,), window=None):
    """
    Return the runs (dicts) of the zoo for the selection (None: everything).

    ``window`` (start, end) in s: the errors are taken over [start, end) instead of the
    last ``WINDOW`` s (a push's onset at 10 s, say).
    """
    runs = []
    grid = itertools.product(effects or EFFECTS, rates or RATES, references or REFERENCES,
                             disturbances or DISTURBANCES, controllers or CONTROLLERS,
                             seeds)
    for e, r, ref, d, c, seed in grid:
        runs.append({'name': f'{e}/{int(r)}Hz/{ref}/{d}/{c}/seed{seed}', 'effect': e,
                     'rate_hz': r, 'reference': ref, 'disturbance': d, 'controller': c,
                     'seed': int(seed)})
        if window is not None:
            runs[-1]['window_s'] = [float(window[0]), float(window[1])]
    return runs


def law_of(name):
    """Return the law a zoo column runs: 'kanayama_i' for 'kanayama_i@control.k_i=1'."""
    return name.partition('@')[0]


def column(name):
    """
    Split a zoo column into its law and parameter overrides.

    'real_robot@control.k_p=2;control.k_i=0' is the real-robot preset with those two
    values ('true' / 'false' for switches, numbers, '[2 1 1]' for arrays, else text); ','
    also separates them. Raises ValueError for an unknown law or parameter name.
    """
    base, _, rest = name.partition('@')
    if base not in ALL_CONTROLLERS:
        raise ValueError(f'{base}: not a zoo law {tuple(ALL_CONTROLLERS)}')
    over = {}
    for item in filter(None, rest.replace(';', ',').split(',')):
        k, _, v = item.partition('=')
        if k not in SPECS:
            raise ValueError(f'{name}: no parameter {k}')
        if v in ('true', 'false'):
            over[k] = v == 'true'
            continue
        if v.startswith('[') and v.endswith(']'):
            over[k] = [float(x) for x in v[1:-1].split()]
            continue
        try:
            over[k] = float(v)
        except ValueError:
            over[k] = v
    return base, over


def run_params(run):
    """Return the full parameter set of one planned run."""
    preset, ctl_over = ALL_CONTROLLERS[run['controller']]
    over = dict(ROBOT)
    over.update(REFERENCES[run['reference']])
    over.update(DISTURBANCES[run['disturbance']])
    over.update(ALL_EFFECTS[run['effect']])
    over['sim.rate'] = run['rate_hz']
    over['sim.seed'] = int(run.get('seed', 0))
    fast = run['effect'] in FAST
    if fast:
        for k in ('reference.omega', 'reference.speed'):
            if k in over:
                over[k] *= FAST_FACTOR
    if 'limits.v_max' in over and not fast:
        # A robot that cannot go as fast as the task needs fails every law alike; give it
        # 1.5 times the speed the reference and the disturbance ask for.
        need = required_speed(REFERENCES[run['reference']], DISTURBANCES[run['disturbance']])
        over['limits.v_max'] = max(over['limits.v_max'], 1.5 * need)
    p = load_preset(preset, ctl_over)
    # The robot, scenario and effects are the zoo's; the law and its tuning the preset's,
    # except the limits of the 'limits' rows, which every law gets alike.
    p.update(over)
    if 'limits.v_max' not in over:
        p.update({'limits.v_max': 0.0, 'limits.omega_max': 0.0, 'limits.a_max': 0.0,
                  'limits.alpha_max': 0.0})
    if run['controller'] in IDENTIFIED:
        from .core.factory import controller_params
        ident = run.get('identification') or identified(run['effect'], run['rate_hz'],
                                                        int(run.get('seed', 0)))
        p.update(controller_params(ident, p)[0])
    return load_preset('recommended', p)


def run_one(run, robot=None, overrides=None):
    """
    Simulate one planned run; return its JSON record.

    ``overrides`` (a parameter dict) is applied over the run's parameters; ``robot``, a
    callable of those parameters, builds the plant to run on instead of the zoo's.
    """
    base, col = column(run['controller'])
    p = run_params({**run, 'controller': base})
    p.update(col)  # a column's law settings, then the caller's (a row's robot)
    p.update(overrides or {})
    res = simulate(p, robot=None if robot is None else robot(p))
    t = res.t
    rec = dict(run)
    rec['theta_d'] = p['control.theta_d']
    rec['switching'] = p['switching.mode']
    rec['preset'] = ALL_CONTROLLERS[base][0]
    win = t >= DURATION - WINDOW
    if run.get('window_s'):
        win = (t >= run['window_s'][0]) & (t < run['window_s'][1])
    if res.diverged or not win.any():
        rec.update(max_error_m=None, rms_error_m=None, tv_v=None, tv_omega=None,
                   limited_share=None, diverged=True, diverged_at_s=float(t[-1]))
        return rec
    e = res.position_error[win]
    tw = t[win]
    span = max(tw[-1] - tw[0], 1e-9)
    if p['progress.enable'] or run['effect'] in FAST:
        rec.update(lag_s=float(t[-1] - res.ref_time[-1]),
                   mean_rate=float(res.ref_rate[win].mean()), releases=res.releases)
    # The distance from the curve: what a row beyond the limits is judged by (issue 20's
    # rows: the robot leaves eps on the clock, or is followed late on purpose).
    if run['effect'] in FAST or e.max() > CONTOUR_FROM or rec.get('lag_s', 0.0) > 0.5:
        rec['contour_error_m'] = float(res.contour_error(win).max())
    if p['sim.odometry'] == 'wheels':
        # What the controller sees and can correct: the odometry against the reference.
        rec['odom_error_m'] = float(np.hypot(res.q_meas[win, 0] - res.ref[win, 0],
                                             res.q_meas[win, 1] - res.ref[win, 1]).max())
    rec.update(max_error_m=float(e.max()), rms_error_m=float(np.sqrt(np.mean(e * e))),
               tv_v=float(np.abs(np.diff(res.v[win])).sum() / span),
               tv_omega=float(np.abs(np.diff(res.omega[win])).sum() / span),
               limited_share=float(res.limited[win].mean()),
               warn_share=float((res.health[win] > 0).mean()),
               diverged=False, diverged_at_s=None)
    return rec


def _key(r):
    return r['effect'], r['rate_hz'], r['reference'], r['disturbance'], r['controller']


def _groups(records):
    """Return {cell key (_key): [its runs, one per seed]}."""
    groups = {}
    for r in records:
        groups.setdefault(_key(r), []).append(r)
    return groups


def aggregate(records):
    """
    Group the runs of each cell over its seeds; return {cell key: summary}.

    A summary has the number of seeds and whether any diverged; if none did, also the
    worst and the median max error over the seeds (m) and the RMS error of the worst seed.
    """
    out = {}
    for k, rs in _groups(records).items():
        ok = [r for r in rs if not r['diverged']]
        if len(ok) < len(rs):
            out[k] = {'diverged': True, 'seeds': len(rs)}
            continue
        worst = max(ok, key=lambda r: r['max_error_m'])
        out[k] = {'diverged': False, 'seeds': len(rs), 'worst_m': worst['max_error_m'],
                  'median_m': float(np.median([r['max_error_m'] for r in ok])),
                  'rms_m': worst['rms_error_m']}
    return out


def _cell(a):
    if a is None:
        return '-'
    if a['diverged']:
        return 'div.'
    if a['seeds'] > 1:
        return f"{1000 * a['worst_m']:.1f} ({1000 * a['median_m']:.1f})"
    return f"{1000 * a['worst_m']:.1f} ({1000 * a['rms_m']:.1f})"


def _columns(names):
    """Order the laws seen: the zoo's own in their order, then parameterized columns as given."""
    seen = list(dict.fromkeys(names))
    return [c for c in ALL_CONTROLLERS if c in seen] + [c for c in seen
                                                        if c not in ALL_CONTROLLERS]


def parse_window(text):
    """Return [start, end] (s) from 'START,END'; ValueError unless 0 <= START < END."""
    try:
        window = [float(x) for x in text.split(',')]
    except ValueError:
        window = []
    if len(window) != 2 or not 0.0 <= window[0] < window[1]:
        raise ValueError(f'want START,END in s with 0 <= START < END, got {text}')
    return window


def window_arg(text):
    """:func:`parse_window` as an argparse ``type`` (--window of btsmc-bench and mujoco_check)."""
    import argparse
    try:
        return parse_window(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def window_text(records):
    """Say over which window the records' errors were taken ('the last 10 s' by default)."""
    windows = {tuple(r['window_s']) for r in records if r.get('window_s')}
    if not windows:
        return f'the last {WINDOW:g} s'
    return ', '.join(f'[{a:g}, {b:g}) s' for a, b in sorted(windows))


def markdown(records):
    """
    Render the zoo as Markdown: one table per rate.

    Cells: max (RMS) position error in mm for one seed; with several seeds, the worst
    max (median max) over the seeds.
    """
    by = aggregate(records)
    cols = _columns(k[4] for k in by)
    seeds = max((a['seeds'] for a in by.values()), default=1)
    what = ('max (RMS) position error' if seeds == 1 else
            f'worst (median) over {seeds} seeds of the max position error')
    over = window_text(records)
    out = []
    for rate in sorted({k[1] for k in by}):
        out.append(f'\n### {int(rate)} Hz: {what} over {over}, mm\n')
        out.append('| effect | reference | disturbance | ' + ' | '.join(cols) + ' |')
        out.append('|' + '---|' * (3 + len(cols)))
        for e, ref, d in itertools.product(ALL_EFFECTS, REFERENCES, DISTURBANCES):
            if not any((e, rate, ref, d, c) in by for c in cols):
                continue
            cells = [_cell(by.get((e, rate, ref, d, c))) for c in cols]
            out.append(f'| {e} | {ref} | {d} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(out)


def markdown_quality(records, effect='all'):
    """Command total variation and limited share on one effect row, per controller."""
    first = min((r.get('seed', 0) for r in records), default=0)
    rows = [r for r in records if r['effect'] == effect and not r['diverged']
            and r.get('seed', 0) == first]
    if not rows:
        return ''
    out = [f'\n### Commands on the "{effect}" rows: TV v (m/s/s), TV omega (rad/s/s), '
           'limited share, WARN share\n',
           '| rate | reference | disturbance | controller | TV v | TV omega | limited | WARN |',
           '|---|---|---|---|---|---|---|---|']
    for r in rows:
        out.append(f"| {int(r['rate_hz'])} | {r['reference']} | {r['disturbance']} | "
                   f"{r['controller']} | {r['tv_v']:.2f} | {r['tv_omega']:.2f} | "
                   f"{r['limited_share']:.2f} | {r['warn_share']:.2f} |")
    return '\n'.join(out)


def _baselines(by, cell):
    """
    Return the baselines' summaries (aggregate) for the (effect, rate, ref, disturbance).

    Every column of a baseline law counts: the BASELINES and their variants
    (``kanayama_i@control.i_state=measured``), so that the strongest form run is the one
    compared with.
    """
    return {c: a for (*k, c), a in by.items()
            if tuple(k) == tuple(cell) and law_of(c) in BASELINES}


def _strongest(base):
    """Return (name, summary) of the baseline with the least worst error (None: all diverged)."""
    ok = [(b, a) for b, a in base.items() if not a['diverged']]
    return min(ok, key=lambda x: x[1]['worst_m']) if ok else None


def targets(records, effects=('all',)):
    """
    Check the real-robot preset against the strongest baseline; return lines of text.

    Per row (worst seed of each law), the baseline is the better of BASELINES there. The
    bound is 0.5x with a disturbance and 1.0x without; a row that no law can track within
    the limits says so, and a row beyond them (beyond_limits) is left to progress_targets.
    """
    by = aggregate(records)
    beyond = set(beyond_limits(records))
    lines = []
    for (e, rate, ref, d, c), r in sorted(by.items()):
        if c != 'real_robot' or e not in effects:
            continue
        base = _baselines(by, (e, rate, ref, d))
        row = f'- {e}/{int(rate)} Hz/{ref}/{d}'
        if not base:
            continue
        if (e, rate, ref, d) in beyond:
            lines.append(f'{row}: beyond the limits (every law on the clock ends '
                         f'{1000 * BEYOND:.0f} mm or more off): judged by the contour error')
            continue
        strongest = _strongest(base)
        if r['diverged'] or strongest is None:
            lines.append(f'{row}: diverged (real_robot {r["diverged"]}, baselines '
                         f'{ {b: a["diverged"] for b, a in base.items()} })')
            continue
        name, best = strongest
        ratio = r['worst_m'] / best['worst_m']
        bound = 1.0 if d == 'none' else 0.5
        ok = ratio <= bound
        why = ''
        step, rate_need = required_change(REFERENCES[ref], DISTURBANCES[d])
        a_max = LIMITS['limits.a_max']
        if not ok and (rate_need > a_max or step > a_max / rate):
            why = (f' (infeasible within the limits: the velocity to add steps by {step:.2f} '
                   f'm/s and changes at up to {rate_need:.2f} m/s^2; a_max is {a_max:g} '
                   'm/s^2)')
        lines.append(f'{row}: {1000 * r["worst_m"]:.1f} mm against {name} '
                     f'{1000 * best["worst_m"]:.1f} mm, ratio {ratio:.2f} (target <= {bound}): '
                     f'{"met" if ok else "MISSED"}{why}')
    return lines


def fault_targets(records):
    """
    Check the fault rows; return lines of text.

    Per row (worst seed): the real-robot preset's max error during the faults within 2x
    its fault-free run (the 'all' row, same window) and no worse than the strongest
    baseline under the same faults.
    """
    by = aggregate(records)
    lines = []
    for (e, rate, ref, d, c), r in sorted(by.items()):
        if c != 'real_robot' or e not in FAULTS:
            continue
        free = by.get(('all', rate, ref, d, c))
        strongest = _strongest(_baselines(by, (e, rate, ref, d)))
        row = f'- {e}/{int(rate)} Hz/{ref}/{d}'
        if r['diverged']:
            lines.append(f'{row}: diverged: MISSED')
            continue
        parts, ok = [f'{1000 * r["worst_m"]:.1f} mm'], True
        if free is not None and not free['diverged']:
            ratio = r['worst_m'] / free['worst_m']
            ok &= ratio <= 2.0
            parts.append(f'{ratio:.2f}x fault-free (<= 2)')
        if strongest is not None:
            name, best = strongest
            ratio = r['worst_m'] / best['worst_m']
            ok &= ratio <= 1.0
            parts.append(f'{ratio:.2f}x {name} {1000 * best["worst_m"]:.1f} mm (<= 1)')
        lines.append(f'{row}: ' + ', '.join(parts) + f': {"met" if ok else "MISSED"}')
    return lines


def beyond_limits(records):
    """
    Return the (effect, rate, reference, disturbance) rows beyond the robot's limits.

    Every row on which each law on the clock (the baselines in any form, and the preset with
    progress control off; on a path every law: progress control does not act there) ends BEYOND
    or more off: a trajectory faster than the robot, a disturbance beyond what its wheels
    can take.
    """
    cells = {}
    for k, a in aggregate(records).items():
        cells.setdefault(k[:4], {})[k[4]] = a
    rows = set()
    clock = BASELINES + ('no_progress',)
    for cell, laws in cells.items():
        if REFERENCES.get(cell[2], {}).get('reference.type') == 'path':
            on_clock = list(laws.values())
        else:
            on_clock = [a for c, a in laws.items() if law_of(c) in clock]
        if on_clock and all(a['diverged'] or a['worst_m'] >= BEYOND for a in on_clock):
            rows.add(cell)
    return sorted(rows)


def markdown_progress(records):
    """
    Render the rows beyond the limits: contour and time-indexed error, lag, per law.

    Cells: worst over the seeds of the max distance from the reference's curve over the
    last 10 s, mm / the max time-indexed error, mm / the lag behind schedule at the end, s.
    """
    rows = [r for r in records if not r['diverged'] and 'contour_error_m' in r]
    cells = beyond_limits(records)
    if not rows or not cells:
        return ''
    groups = _groups(rows)
    cols = _columns(r['controller'] for r in rows)
    out = ['\n### Beyond the limits: contour error mm / time-indexed error mm / lag s, '
           'worst of the seeds\n',
           '| effect | rate | reference | disturbance | ' + ' | '.join(cols) + ' |',
           '|' + '---|' * (4 + len(cols))]
    for cell in cells:
        line = []
        for c in cols:
            rs = groups.get((*cell, c))
            if not rs:
                line.append('-')
                continue
            line.append(f"{1000 * max(r['contour_error_m'] for r in rs):.1f} / "
                        f"{1000 * max(r['max_error_m'] for r in rs):.0f} / "
                        f"{max(r.get('lag_s', 0.0) for r in rs):.1f}")
        e, rate, ref, d = cell
        out.append(f'| {e} | {int(rate)} | {ref} | {d} | ' + ' | '.join(line) + ' |')
    return '\n'.join(out)


def markdown_odometry(records):
    """
    Render the runs whose odometry came from the wheels: truth and odometry frame.

    Each cell: the max position error of the true pose over the window, then of the
    odometry (what the controller sees and can correct), mm, worst of the seeds. '' when
    no record has ``odom_error_m``.
    """
    recs = [r for r in records if r.get('odom_error_m') is not None]
    if not recs:
        return ''
    ctls = _columns(sorted({r['controller'] for r in recs}))
    cells = {}
    for r in recs:
        key = (r['effect'], r['rate_hz'], r['reference'], r['disturbance'], r['controller'])
        old = cells.get(key, (0.0, 0.0))
        cells[key] = (max(old[0], r['max_error_m']), max(old[1], r['odom_error_m']))
    lines = ['### Odometry from the wheels: against the true pose / in the odometry frame, '
             'mm, worst of the seeds', '',
             '| effect | rate | reference | disturbance | ' + ' | '.join(ctls) + ' |',
             '|' + '---|' * (len(ctls) + 4)]
    for e, rate, ref, d in sorted({k[:4] for k in cells}):
        row = []
        for c in ctls:
            v = cells.get((e, rate, ref, d, c))
            row.append('-' if v is None else f'{1e3 * v[0]:.1f} / {1e3 * v[1]:.1f}')
        lines.append(f'| {e} | {rate:g} | {ref} | {d} | ' + ' | '.join(row) + ' |')
    return '\n'.join(lines)


def progress_targets(records, eps=0.05):
    """
    Check the real-robot preset on the rows beyond the limits; return lines of text.

    Per row, worst seed: the contour error within eps, and against the law on the clock
    that ends closest to the curve.
    """
    by_run = _groups(records)
    lines = []
    for cell in beyond_limits(records):
        rs = by_run.get((*cell, 'real_robot'))
        row = f'- {cell[0]}/{int(cell[1])} Hz/{cell[2]}/{cell[3]}'
        if not rs:
            continue
        if any(r['diverged'] or 'contour_error_m' not in r for r in rs):
            lines.append(f'{row}: diverged or no contour error: MISSED')
            continue
        mine = max(r['contour_error_m'] for r in rs)
        rate = min(r.get('mean_rate', 1.0) for r in rs)
        others = []
        for c in BASELINES + ('no_progress',):
            o = by_run.get((*cell, c))
            if o and all(not r['diverged'] and 'contour_error_m' in r for r in o):
                others.append((max(r['contour_error_m'] for r in o), c))
        best = ''
        if others:
            closest, name = min(others)
            best = f', the closest law on the clock {name} {1000 * closest:.0f} mm'
        lines.append(f'{row}: contour {1000 * mine:.1f} mm at rate {rate:.2f}{best} '
                     f'(target <= {1000 * eps:.0f} mm): {"met" if mine <= eps else "MISSED"}')
    return lines


# -- identification against the robots' known values -------------------------------------
IDENTIFY_ROBOTS = tuple(EFFECTS) + tuple(STRESS) + tuple(PLANT)
IDENTIFIABLE = IDENTIFY_ROBOTS + tuple(WHEELS)  # the wheel-odometry rows when asked for
IDENTIFY_DURATION = 30.0  # s of excitation, as the identify node's default
IDENTIFY_SEED = 100       # the excitations' noise seeds are not the tracking runs'
IDENTIFY_REFERENCES = ('circle', 'lemniscate', 'path')  # the paper's curve is infeasible


def excitation_params(effect, rate, seed):
    """Return the parameters of a row's robot for its excitation (no push, no disturbance)."""
    p = run_params({'effect': effect, 'rate_hz': rate, 'reference': 'circle',
                    'disturbance': 'none', 'controller': 'real_robot',
                    'seed': IDENTIFY_SEED + int(seed)})
    # Rows without limits give the controller none; the excitation keeps to the preset's.
    preset = load_preset('diff_drive_robot')
    for k in ('limits.v_max', 'limits.omega_max', 'limits.a_max', 'limits.alpha_max'):
        if p[k] <= 0.0:
            p[k] = preset[k]
    return p


@functools.lru_cache(maxsize=None)
def identified(effect, rate, seed=0):
    """Return the Identification of a row's robot from the identify node's excitation."""
    from .core.excitation import Excitation
    from .core.identification import identify
    from .core.simulation import simulate_excitation
    p = excitation_params(effect, rate, seed)
    ex = Excitation(IDENTIFY_DURATION, p['limits.v_max'], p['limits.omega_max'])
    return identify(simulate_excitation(p, ex))


def command_path_truth(p):
    """
    Return the known (delay s, v lag s, omega lag s) of a zoo robot; lags None for PI.

    The delay is robot.delay samples. A P servo of body-speed time constant T sets the
    wheel gain kv = m r^2 / (2 T); the same gain turns the body with a time constant of
    4 I T / (m b_t^2) (b_t the true track). A PI servo is not first order: no lag to
    compare with.
    """
    delay = p['robot.delay'] / p['sim.rate']
    if p['robot.servo_integral'] > 0.0:
        return delay, None, None
    T = p['robot.servo_time_constant']
    b_t = p['robot.track'] * (1.0 + p['robot.track_error'])
    return delay, T, 4.0 * p['robot.inertia'] * T / (p['robot.mass'] * b_t * b_t)


def identify_one(job):
    """Identify one (effect, rate, seed) job; return its record with the known values."""
    effect, rate, seed = job['effect'], job['rate_hz'], job['seed']
    ident = identified(effect, rate, seed)
    delay, lag_v, lag_w = command_path_truth(excitation_params(effect, rate, seed))
    return {'effect': effect, 'rate_hz': rate, 'seed': seed, 'identification': ident,
            'delay': ident.delay,
            'lag_v': ident.v.lag, 'lag_omega': ident.omega.lag, 'gain_v': ident.v.gain,
            'gain_omega': ident.omega.gain, 'r2': [ident.v.r2, ident.omega.r2],
            'true_delay': delay, 'true_lag_v': lag_v, 'true_lag_omega': lag_w,
            'warnings': list(ident.warnings)}


LAG_FLOOR = 0.005  # s: a lag this small is "none" (the ideal servo's 0 within 5 ms)


def _lag_ok(found, true):
    return abs(found - true) <= max(0.25 * true, LAG_FLOOR)


def markdown_identification(records):
    """Render identified against known values (worst seed); return (markdown, all met)."""
    rows = {}
    for r in records:
        rows.setdefault((r['effect'], r['rate_hz']), []).append(r)
    out = ['| robot | Hz | delay: true / found (ms) | v lag: true / found (ms) | '
           'omega lag: true / found (ms) | within one sample and 25 % |',
           '|---|---|---|---|---|---|']
    met = True
    for (e, rate), rs in rows.items():
        t = rs[0]
        d_err = max(abs(r['delay'] - r['true_delay']) for r in rs)
        d_ok = d_err <= 1.0 / rate
        found_d = '-'.join(sorted({f'{1e3 * r["delay"]:.0f}' for r in rs}, key=float))

        def lag_cell(key, true):
            vals = sorted(1e3 * r[key] for r in rs)
            text = f'{vals[0]:.0f}-{vals[-1]:.0f}' if vals[-1] - vals[0] >= 0.5 else \
                f'{vals[0]:.0f}'
            if true is None:
                return f'PI, not first order / {text}', True
            return f'{1e3 * true:.0f} / {text}', all(_lag_ok(r[key], true) for r in rs)
        lv, lv_ok = lag_cell('lag_v', t['true_lag_v'])
        lw, lw_ok = lag_cell('lag_omega', t['true_lag_omega'])
        ok = d_ok and lv_ok and lw_ok
        met &= ok
        out.append(f'| {e} | {int(rate)} | {1e3 * t["true_delay"]:.0f} / {found_d} | {lv} | '
                   f'{lw} | {"yes" if ok else "NO"} |')
    return '\n'.join(out), met


def markdown_identified_tracking(records):
    """
    Render tracking with the identified file against the hand-set preset, per robot.

    Per (rate, reference, disturbance) cell the worst seed of each; then, per robot, the
    largest and the median ratio identified / hand-set over the trajectory cells (circle,
    lemniscate) and over the path cells apart: a path's last 10 s are its goal held at
    rest, which measures where the robot stopped, not how it tracks. Returns (markdown,
    {'trajectory' | 'path': (cells worse by more than 10 %, better by more than 10 %,
    cells)}).
    """
    by = aggregate(records)
    per = {}
    for (e, rate, ref, d, c), a in by.items():
        hand = by.get((e, rate, ref, d, 'real_robot'))
        if c != 'identified' or hand is None:
            continue
        ratio = None
        if not (a['diverged'] or hand['diverged']):
            ratio = a['worst_m'] / hand['worst_m']
        kind = 'path' if ref == 'path' else 'trajectory'
        per.setdefault(e, {}).setdefault(kind, []).append((ratio, rate, ref, d, a, hand))
    out = ['| robot | trajectories: worst cell | best cell | median | path goal: worst cell | '
           'median |', '|---|---|---|---|---|---|']
    counts = {k: [0, 0, 0] for k in ('trajectory', 'path')}
    for e, kinds in per.items():
        cells = []
        for kind in ('trajectory', 'path'):
            rows = kinds.get(kind, [])
            ratios = [r[0] for r in rows if r[0] is not None]
            n = counts[kind]
            n[0] += sum(1 for x in ratios if x > 1.1) + len(rows) - len(ratios)
            n[1] += sum(1 for x in ratios if x < 1.0 / 1.1)
            n[2] += len(rows)
            if not ratios:
                cells += ['diverged' if rows else '-', ''] + ([''] if kind == 'trajectory' else [])
                continue
            ok = [r for r in rows if r[0] is not None]
            picks = [max(ok, key=lambda r: r[0])]
            if kind == 'trajectory':
                picks.append(min(ok, key=lambda r: r[0]))
            for ratio, rate, ref, d, a, hand in picks:
                cells.append(f'{ratio:.2f} ({ref}/{d}/{int(rate)} Hz: '
                             f'{1e3 * a["worst_m"]:.1f} / {1e3 * hand["worst_m"]:.1f} mm)')
            cells.append(f'{float(np.median(ratios)):.2f}')
        out.append(f'| {e} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(out), {k: tuple(v) for k, v in counts.items()}
