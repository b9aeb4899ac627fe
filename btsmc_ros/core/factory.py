"""Build core objects from a flat, validated parameter dict (see params.py)."""

import math

import numpy as np

from . import disturbances, references, wheel_odometry
from . import reference_spec as reference_spec_module
from .actuation import CommandModel
from .barrier_gain import AdaptiveBarrierGain, ClassicAdaptiveGain, FixedGain
from .baselines import Kanayama, KanayamaIntegral
from .controller import BarrierSMC
from .differentiator import make_differentiator
from .faults import Faults, OdometryLink
from .goal import GoalSettings
from .health import Health
from .identification import summary
from .limits import Limits
from .observer import LearningObserver, NullObserver
from .odometry_watch import OdometryWatch
from .params import group, ParameterError
from .path_reference import load_waypoints
from .pose_jump import Anchor
from .progress import Progress
from .robots import DiffDriveRobot, UnicycleRobot
from .run_settings import RunSettings
from .tracking import LoopParts, LoopSettings, TrackingLoop

GAIN_LAWS = {'barrier': AdaptiveBarrierGain, 'classic': ClassicAdaptiveGain, 'fixed': FixedGain}


def make_observer(p):
    """Build the observer named by observer.type: proposed, tlo (K3 = 0) or none."""
    kind = p['observer.type']
    if kind == 'none':
        return NullObserver()
    k3 = [0.0, 0.0, 0.0] if kind == 'tlo' else p['observer.K3']
    return LearningObserver(p['observer.L'], p['observer.K2'], k3, p['observer.k1'],
                            p['observer.frame'], p['observer.calm_gain'],
                            p['observer.calm_at_goal'], p['observer.load_z'],
                            p['observer.load_hold'], p['observer.load_hold_paths'],
                            p['observer.fast_gain'], p['observer.fast_samples'])


def make_command_model(p):
    """Build the controller's model of the robot's command path (compensation.*)."""
    lag_omega = p['compensation.lag_omega']
    return CommandModel(p['compensation.delay'], p['compensation.lag'],
                        None if lag_omega < 0.0 else lag_omega, p['compensation.fit_lag'],
                        p['compensation.fit_delay'], p['compensation.fit_warmup'])


def make_limits(p):
    """Build the velocity and acceleration limits from limits.*."""
    return Limits(p['limits.v_max'], p['limits.omega_max'], p['limits.a_max'],
                  p['limits.alpha_max'])


def make_gain(p):
    """Build one channel's gain: adaptive barrier, classic adaptive or fixed (gain.law)."""
    return GAIN_LAWS[p['gain.law']](
        adaptation_rate=p['gain.adaptation_rate'], K_a0=p['gain.K_a0'], F=p['gain.F'],
        eps=p['gain.eps'], barrier=p['gain.barrier'], K_max=p['gain.K_max'])


def _kanayama_i(p):
    return KanayamaIntegral(p['kanayama.k_x'], p['kanayama.k_y'], p['kanayama.k_th'],
                            make_limits(p), bandwidth=p['kanayama.bandwidth'],
                            zeta=p['kanayama.zeta'], k_i=p['kanayama.k_i'],
                            i_max=p['kanayama.i_max'], speed_floor=p['kanayama.speed_floor'])


def _kanayama(p, feedforward=False):
    return Kanayama(p['kanayama.k_x'], p['kanayama.k_y'], p['kanayama.k_th'], make_limits(p),
                    feedforward=feedforward)


def _barrier_smc(p):
    method = p['theta_d_rate.method']
    rate = None if method == 'analytic' else make_differentiator(
        method, p['theta_d_rate.time_constant'], p['theta_d_rate.lipschitz'])
    return BarrierSMC([make_gain(p) for _ in range(3)], p['switching.mode'],
                      p['switching.phi'], rate, make_limits(p), theta_d=p['control.theta_d'],
                      k_p=p['control.k_p'], k_lat=p['control.k_lat'],
                      k_theta=p['control.k_theta'],
                      max_slope=p['switching.max_slope'],
                      freeze_when_limited=p['gain.freeze_when_limited'],
                      reverse=p['control.reverse'], split=p['control.split'],
                      along_floor=p['control.along_floor'], k_i=p['control.k_i'],
                      i_max=p['control.i_max'], stop_fade=p['control.stop_fade'],
                      k_lat_lag=p['control.k_lat_lag'],
                      k_lat_paths=p['control.k_lat_paths'], k_i_path=p['control.k_i_path'])


# controller.type -> the law's builder (params.py offers these names).
LAWS = {'barrier_smc': _barrier_smc, 'kanayama': _kanayama,
        'kanayama_ff': lambda p: _kanayama(p, feedforward=True), 'kanayama_i': _kanayama_i}


def make_controller(p):
    """Build the tracking law named by controller.type."""
    return LAWS[p['controller.type']](p)


def make_robot(p):
    """Build the simulated robot named by robot.model, at sim.initial_pose."""
    dist = make_disturbance(p)
    if p['robot.model'] == 'unicycle':
        return UnicycleRobot(p['sim.initial_pose'], dist, p['sim.max_step'], p['robot.delay'])
    return DiffDriveRobot(
        p['sim.initial_pose'], dist, wheel_radius=p['robot.wheel_radius'],
        track=p['robot.track'], radius_error=p['robot.radius_error'],
        track_error=p['robot.track_error'], mass=p['robot.mass'], inertia=p['robot.inertia'],
        servo_time_constant=p['robot.servo_time_constant'], torque_max=p['robot.torque_max'],
        lateral_damping=p['robot.lateral_damping'], push=p['push.force'],
        push_start=p['push.start'], push_end=p['push.end'] or math.inf,
        servo_integral=p['robot.servo_integral'], coulomb=p['robot.coulomb'],
        lateral_static=p['robot.lateral_static'],
        max_step=p['sim.max_step'], delay=p['robot.delay'])


def make_loop_settings(p):
    """Build the tracking loop's own settings (tracking.LoopSettings) from parameters."""
    return LoopSettings(
        expected_rate=p['expected_rate'], observer_max_tau=p['observer.max_tau'],
        state=p['control.state'], blend=p['control.blend'],
        heading_blend=p['control.heading_blend'], jump_action=p['odom_jump.action'],
        eps=p['gain.eps'], warn_lag=p['progress.warn_lag'], coast=p['odom_gap.coast'],
        predict=p['compensation.predict'], i_state=p['control.i_state'],
        i_state_path=p['control.i_state_path'])


def make_goal_settings(p):
    """Build a path goal's settings (goal.GoalSettings) from reference.goal_* parameters."""
    return GoalSettings(hold=p['reference.goal_hold'], tolerance=p['reference.goal_tolerance'],
                        heading_tolerance=p['reference.goal_heading_tolerance'],
                        align_angle=p['reference.align_angle'],
                        steer=p['reference.goal_steer'])


def make_tracking_loop(p, observer=True):
    """
    Build the tracking loop from a flat validated parameter dict.

    Parameters
    ----------
    p : dict
        As params.load_preset returns (observer.*, gain.*, switching.*, control.*,
        compensation.*, limits.*, controller.type, reference.*, diagnostics.*,
        odom_timeout, expected_rate, observer.max_tau).
    observer : bool
        Run the loop's own observer (observer.type; False: f_hat comes with each sample,
        or is zero when none is given).

    """
    return TrackingLoop(LoopParts(
        cfg=make_loop_settings(p), law=make_controller(p),
        observer=make_observer(p) if observer else NullObserver(),
        reference=make_reference(p), model=make_command_model(p),
        watch=make_odometry_watch(p), anchor=make_anchor(p), progress=make_progress(p),
        health=make_health(p), goal=make_goal_settings(p)))


def make_run_settings(p):
    """Build a simulated run's settings (run_settings.RunSettings) from sim.* and the rest."""
    return RunSettings(
        rate=p['sim.rate'], duration=p['sim.duration'],
        noise_std=tuple(p['sim.odom_noise_std']), seed=p['sim.seed'],
        onset=p['disturbance.start'], eps=p['gain.eps'],
        path_errors=str(p['controller.type']).startswith('kanayama'))


def at_rate(p, rate):
    """Return a copy of the parameters for a controller that expects odometry at rate Hz."""
    return {**p, 'expected_rate': float(rate)}


# Parameters a running loop takes in place, nothing learned lost (apply_dynamic); a change
# of any other one rebuilds the loop from a clean state.
DYNAMIC = ('limits.v_max', 'limits.omega_max', 'limits.a_max', 'limits.alpha_max',
           'diagnostics.band_time', 'diagnostics.limited_share', 'diagnostics.error_limit',
           'progress.warn_lag', 'reference.goal_tolerance', 'reference.goal_heading_tolerance',
           'reference.goal_steer', 'reference.align_angle', 'odom_gap.coast', 'odom_jump.action',
           'odom_jump.distance', 'odom_jump.angle', 'odom_timeout', 'frame_id')


def apply_dynamic(loop, p):
    """Apply the DYNAMIC parameters of p to a running TrackingLoop, in place."""
    lim = make_limits(p)
    for k in ('v_max', 'omega_max', 'a_max', 'alpha_max'):  # the law's own Limits object
        setattr(loop.ctl.limits, k, getattr(lim, k))
    h = loop.health
    h.band_time, h.limited_share = p['diagnostics.band_time'], p['diagnostics.limited_share']
    h.error_limit = p['diagnostics.error_limit']
    loop.cfg = make_loop_settings(p)  # settings only, no state
    loop.goal.cfg = make_goal_settings(p)
    loop.watch.frame_id = p['frame_id']
    loop.watch.timeout_ns = int(p['odom_timeout'] * 1e9)
    loop.anchor.distance, loop.anchor.angle = p['odom_jump.distance'], p['odom_jump.angle']


def make_odometry_watch(p):
    """Build the odometry validity check: frame_id, odom_timeout."""
    return OdometryWatch(p['frame_id'], p['odom_timeout'])


def make_anchor(p):
    """Build the pose-jump anchor: odom_jump.distance and .angle."""
    return Anchor(p['odom_jump.distance'], p['odom_jump.angle'])


def make_progress(p):
    """Build progress control from progress.* (None when off, or for a path)."""
    if not p['progress.enable'] or p['reference.type'] == 'path':
        return None
    return Progress(p['gain.eps'], p['progress.free'], p['progress.headroom'],
                    p['progress.r_max'], p['progress.catch_up'], p['progress.rate'],
                    p['progress.r_min'], p['progress.keep_time'],
                    p['progress.release'])


def make_odometry_link(p, rng):
    """Build the lossy odometry link (faults.OdometryLink) from faults.*."""
    return OdometryLink(Faults(**{n.split('.', 1)[1]: (tuple(p[n]) if isinstance(p[n], list)
                                                       else p[n]) for n in group('faults.')}),
                        rng)


def make_health(p):
    """Build the tracking health judgement from gain.eps and diagnostics.*."""
    return Health(p['gain.eps'], p['diagnostics.band_time'], p['diagnostics.limited_share'],
                  p['diagnostics.error_limit'])


def disturbance_spec(p):
    """Plain-data disturbance spec (disturbances.from_spec) from disturbance.*."""
    kind = p['disturbance.type']
    end = p['disturbance.end'] or math.inf
    spec = {'type': kind}
    if kind == 'paper':
        spec.update(start=p['disturbance.start'], end=end)
    elif kind in ('constant', 'step'):
        spec.update(value=p['disturbance.value'], end=end,
                    start=0.0 if kind == 'constant' else p['disturbance.start'])
    elif kind == 'sinusoid':
        spec.update(amplitude=p['disturbance.amplitude'],
                    frequency=p['disturbance.frequency'], phase=p['disturbance.phase'],
                    offset=p['disturbance.offset'], start=p['disturbance.start'], end=end)
    elif kind == 'noise':
        spec.update(std=p['disturbance.std'], cutoff_hz=p['disturbance.cutoff_hz'],
                    seed=p['disturbance.seed'], start=p['disturbance.start'], end=end)
    return spec


def make_disturbance(p):
    """Build the injected disturbance profile from disturbance.*."""
    return disturbances.from_spec(disturbance_spec(p))


def reference_spec(p):
    """Plain-data reference spec (reference_spec.from_spec) from reference.*."""
    kind = p['reference.type']
    spec = {'type': kind, 't0': p['reference.t0']}
    if kind in references.TYPES:
        spec.update({k: p[f'reference.{k}'] for k in references.TYPES[kind].PARAMS})
    elif kind == 'path':
        pts = np.zeros((0, 2))  # no file: wait at rest for a nav_msgs/Path on plan
        if p['reference.waypoints_file']:
            try:
                pts = load_waypoints(p['reference.waypoints_file'])
            except (OSError, ValueError) as exc:
                raise ParameterError(f'parameter reference.waypoints_file: {exc}') from None
        spec.update(waypoints=pts.tolist(), **path_limits(p))
    return spec


def path_limits(p):
    """Return the speed-profile limits of a path reference from reference.*."""
    return {'speed': abs(p['reference.speed']), 'accel': p['reference.accel'],
            'lateral_accel': p['reference.lateral_accel'],
            'corner_radius': p['reference.corner_radius']}


def make_reference(p):
    """Build the reference trajectory from reference.*."""
    return reference_spec_module.from_spec(reference_spec(p))


# -- parameters for an identified robot (identification.py fits it) ------------------
GAIN_EXPONENT = 0.25  # observer gains x (tuned rate / rate) ** this (controller_params)


def controller_params(ident, base):
    """
    Return the controller's parameters for the identified robot (dotted names).

    ``base`` is the parameter set the file will be layered on (the real-robot preset).
    Its observer gains K2 and K3 are per sample, tuned at its ``expected_rate``; at another
    rate they are scaled by (tuned rate / rate) ** GAIN_EXPONENT. Odometry noise of the
    same size per sample weighs less per second at a higher rate: kept per sample (0), the
    gains spend all of that on learning faster (the estimate's noise as tuned); scaled by
    the full ratio (1), all of it on less noise (learning as fast as tuned). Measured at
    100 Hz on the zoo against the preset as shipped (which keeps them): the full ratio cost
    up to 1.8x under the push; the square root up to 1.4x under the push (1.14-1.42x on
    the pushed lemniscates) for 0.8x calm; the fourth root, on the ideal, all, servo and
    100 and 150 ms servo robots, 1.03-1.13x on the pushed lemniscates (1.29x on the servo
    robot without delay) for 0.8-1.0x calm. The
    speed limits are narrowed to what the robot was seen to reach when that is less than
    90 % of them (the fit says nothing beyond). Returns (params, notes): notes say what
    was narrowed.
    """
    rate = round(ident.rate_hz, 1)
    out = {'expected_rate': rate,
           'compensation.delay': round(ident.delay, 4),
           'compensation.lag': round(ident.v.lag, 4),
           'compensation.lag_omega': round(ident.omega.lag, 4)}
    scale = (float(base['expected_rate']) / rate) ** GAIN_EXPONENT
    for name in ('observer.K2', 'observer.K3'):
        out[name] = [round(float(x) * scale, 6) for x in base[name]]
    notes = []
    for name, key in (('limits.v_max', 'v'), ('limits.omega_max', 'omega')):
        seen = ident.reached[key]
        if base[name] > 0.0 and seen < 0.9 * base[name]:
            out[name] = round(seen, 3)
            notes.append(f'{name} narrowed from {base[name]:g} to {seen:.3f}: the recording '
                         'reached no more')
    return out, notes


def params_yaml(params, header_lines=()):
    """Return a ROS 2 params file (text) for the flat dict, with comment lines on top."""
    tree = {}
    for name, value in params.items():
        node = tree
        parts = name.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value

    def emit(node, indent):
        for key, value in node.items():
            if isinstance(value, dict):
                yield f'{indent}{key}:'
                yield from emit(value, indent + '  ')
            elif isinstance(value, (list, tuple)):
                yield f'{indent}{key}: [{", ".join(repr(float(x)) for x in value)}]'
            else:
                yield f'{indent}{key}: {value!r}'
    lines = [f'# {line}' for line in header_lines] + ['/**:', '  ros__parameters:']
    return '\n'.join(lines + list(emit(tree, '    '))) + '\n'


def params_file(ident, base, source):
    """
    Return (text, notes): the params file for the identified robot, with what was found.

    Layer it after the preset it was fitted for: ``--params-file
    config/diff_drive_robot.yaml --params-file FILE`` (the later file wins).
    """
    params, notes = controller_params(ident, base)
    head = [f'Identified by btsmc_ros from {source}.',
            'Use after the preset: --params-file config/diff_drive_robot.yaml '
            '--params-file <this file>.']
    head += summary(ident) + [f'NOTE: {n}' for n in notes]
    return params_yaml(params, head), notes


def make_odometer(p, robot):
    """Return the simulated robot's odometry pose source (wheel_odometry.make_odometer)."""
    return wheel_odometry.make_odometer(
        p['sim.odometry'], robot, p['robot.wheel_radius'], p['robot.track'],
        int(p['sim.encoder_ticks']), bool(p['sim.gyro_yaw']))
