"""Build core objects from a flat, validated parameter dict (see params.py)."""

import math

from . import disturbances, references
from .barrier_gain import AdaptiveBarrierGain, ClassicAdaptiveGain
from .baselines import Kanayama
from .controller import BarrierSMC
from .differentiator import make_differentiator
from .limits import Limits
from .observer import LearningObserver, NullObserver


def make_observer(p):
    """Build the observer named by observer.type: proposed, tlo (K3 = 0) or none."""
    kind = p['observer.type']
    if kind == 'none':
        return NullObserver()
    k3 = [0.0, 0.0, 0.0] if kind == 'tlo' else p['observer.K3']
    return LearningObserver(p['observer.L'], p['observer.K2'], k3, p['observer.k1'])


def make_limits(p):
    """Build the velocity and acceleration limits from limits.*."""
    return Limits(p['limits.v_max'], p['limits.omega_max'], p['limits.a_max'],
                  p['limits.alpha_max'])


def make_gain(p):
    """Build one channel's gain: the adaptive barrier gain, or the classic one (gain.law)."""
    cls = AdaptiveBarrierGain if p['gain.law'] == 'barrier' else ClassicAdaptiveGain
    return cls(adaptation_rate=p['gain.adaptation_rate'], K_a0=p['gain.K_a0'], F=p['gain.F'],
               eps=p['gain.eps'], barrier=p['gain.barrier'], K_max=p['gain.K_max'])


def make_controller(p):
    """Build the tracking controller named by controller.type."""
    if p['controller.type'] == 'kanayama':
        return Kanayama(p['kanayama.k_x'], p['kanayama.k_y'], p['kanayama.k_th'],
                        make_limits(p))
    rate = make_differentiator(p['theta_d_rate.method'], p['theta_d_rate.time_constant'],
                               p['theta_d_rate.lipschitz'])
    return BarrierSMC([make_gain(p) for _ in range(3)], p['switching.mode'],
                      p['switching.phi'], rate, make_limits(p))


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
    """Plain-data reference spec (references.from_spec) from reference.*."""
    kind = p['reference.type']
    spec = {'type': kind, 't0': p['reference.t0']}
    if kind == 'line':
        spec.update(start=p['reference.start'], heading=p['reference.heading'],
                    speed=p['reference.speed'])
    elif kind == 'circle':
        spec.update(center=p['reference.center'], radius=p['reference.radius'],
                    omega=p['reference.omega'], phase=p['reference.phase'])
    elif kind == 'lemniscate':
        spec.update(center=p['reference.center'], size=p['reference.size'],
                    omega=p['reference.omega'])
    return spec


def make_reference(p):
    """Build the reference trajectory from reference.*."""
    return references.from_spec(reference_spec(p))
