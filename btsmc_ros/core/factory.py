"""Build core objects from a flat, validated parameter dict (see params.py)."""

import math

import numpy as np

from . import disturbances, references
from . import reference_spec as reference_spec_module
from .barrier_gain import AdaptiveBarrierGain, ClassicAdaptiveGain, FixedGain
from .baselines import Kanayama, KanayamaIntegral
from .controller import BarrierSMC
from .differentiator import make_differentiator
from .health import Health
from .limits import Limits
from .observer import LearningObserver, NullObserver
from .odometry_watch import OdometryWatch
from .params import ParameterError
from .path_reference import load_waypoints
from .pose_jump import Anchor
from .progress import Progress
from .robots import DiffDriveRobot, UnicycleRobot

GAIN_LAWS = {'barrier': AdaptiveBarrierGain, 'classic': ClassicAdaptiveGain, 'fixed': FixedGain}


def make_observer(p):
    """Build the observer named by observer.type: proposed, tlo (K3 = 0) or none."""
    kind = p['observer.type']
    if kind == 'none':
        return NullObserver()
    k3 = [0.0, 0.0, 0.0] if kind == 'tlo' else p['observer.K3']
    return LearningObserver(p['observer.L'], p['observer.K2'], k3, p['observer.k1'],
                            p['observer.frame'])


def make_command_model(p):
    """Build the controller's model of the robot's command path (compensation.*)."""
    from .actuation import CommandModel
    lag_omega = p['compensation.lag_omega']
    return CommandModel(p['compensation.delay'], p['compensation.lag'],
                        None if lag_omega < 0.0 else lag_omega, p['compensation.fit_lag'])


def make_limits(p):
    """Build the velocity and acceleration limits from limits.*."""
    return Limits(p['limits.v_max'], p['limits.omega_max'], p['limits.a_max'],
                  p['limits.alpha_max'])


def make_gain(p):
    """Build one channel's gain: adaptive barrier, classic adaptive or fixed (gain.law)."""
    return GAIN_LAWS[p['gain.law']](
        adaptation_rate=p['gain.adaptation_rate'], K_a0=p['gain.K_a0'], F=p['gain.F'],
        eps=p['gain.eps'], barrier=p['gain.barrier'], K_max=p['gain.K_max'])


def make_controller(p):
    """Build the tracking law named by controller.type."""
    if p['controller.type'] == 'kanayama_i':
        return KanayamaIntegral(p['kanayama.k_x'], p['kanayama.k_y'], p['kanayama.k_th'],
                                make_limits(p), bandwidth=p['kanayama.bandwidth'],
                                zeta=p['kanayama.zeta'], k_i=p['kanayama.k_i'],
                                i_max=p['kanayama.i_max'],
                                speed_floor=p['kanayama.speed_floor'])
    if p['controller.type'] in ('kanayama', 'kanayama_ff'):
        return Kanayama(p['kanayama.k_x'], p['kanayama.k_y'], p['kanayama.k_th'],
                        make_limits(p), feedforward=p['controller.type'] == 'kanayama_ff')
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
                      i_max=p['control.i_max'])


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
    from .tracking import LoopSettings
    return LoopSettings(
        expected_rate=p['expected_rate'], observer_max_tau=p['observer.max_tau'],
        use_estimate=p['control.state'] == 'estimate', blend=p['control.blend'],
        heading_blend=p['control.heading_blend'], jump_action=p['odom_jump.action'],
        eps=p['gain.eps'], warn_lag=p['progress.warn_lag'], coast=p['odom_gap.coast'])


def make_goal_settings(p):
    """Build a path goal's settings (goal.GoalSettings) from reference.goal_* parameters."""
    from .goal import GoalSettings
    return GoalSettings(hold=p['reference.goal_hold'], tolerance=p['reference.goal_tolerance'],
                        heading_tolerance=p['reference.goal_heading_tolerance'],
                        align_angle=p['reference.align_angle'])


def make_tracking_loop(p):
    """Build the tracking loop, its own observer unless observer.type is none."""
    from .tracking import TrackingLoop
    return TrackingLoop(p, observer=p['observer.type'] != 'none')


def make_run_settings(p):
    """Build a simulated run's settings (simulation.RunSettings) from sim.* and the rest."""
    from .simulation import RunSettings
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
           'reference.align_angle', 'odom_gap.coast', 'odom_jump.action', 'odom_jump.distance',
           'odom_jump.angle', 'odom_timeout', 'frame_id')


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
                    p['progress.r_min'])


def make_odometry_link(p, rng):
    """Build the lossy odometry link (faults.OdometryLink) from faults.*."""
    from .faults import Faults, NAMES, OdometryLink
    return OdometryLink(Faults(**{n.split('.', 1)[1]: (tuple(p[n]) if isinstance(p[n], list)
                                                       else p[n]) for n in NAMES}), rng)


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
