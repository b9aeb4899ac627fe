"""
Disturbance profiles f(t) = [f1, f2, f3] (m/s, m/s, rad/s), world frame.

Every profile is described by plain data (a dict, so a YAML file can name it) and built
with :func:`from_spec`. Profiles compose with ``{'type': 'sum', 'terms': [...]}``.
Each object has ``values(ts) -> (N, 3)`` for an array of times and ``value(t) -> (3,)``.
"""

import math

import numpy as np

PAPER_ONSET = 30.0


def _vec3(x, name):
    a = np.broadcast_to(np.asarray(x, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f'disturbance {name} must be finite, got {x}')
    return a


class Disturbance:
    """Base class: f(t) is zero before ``start`` and after ``end`` (s)."""

    def __init__(self, start=0.0, end=math.inf):
        self.start = float(start)
        self.end = float(end)

    def _raw(self, ts):
        raise NotImplementedError

    def values(self, ts):
        """Return f at the times ts (s, shape (N,)), shape (N, 3)."""
        ts = np.atleast_1d(np.asarray(ts, dtype=float))
        out = self._raw(ts)
        active = (ts >= self.start) & (ts < self.end)
        return np.where(active[:, None], out, 0.0)

    def value(self, t):
        """Return f(t), shape (3,)."""
        return self.values(np.array([t]))[0]


class NoDisturbance(Disturbance):
    """f = 0."""

    def _raw(self, ts):
        return np.zeros((ts.size, 3))


class PaperDisturbance(Disturbance):
    """The paper's profile: f = [0.8 cos(0.2 t), 4.8 sin(0.2 t), 0.1] for t >= onset."""

    def __init__(self, start=PAPER_ONSET, end=math.inf):
        super().__init__(start, end)

    def _raw(self, ts):
        return np.stack(
            [0.8 * np.cos(0.2 * ts), 4.8 * np.sin(0.2 * ts), np.full(ts.shape, 0.1)], axis=1)


class StepDisturbance(Disturbance):
    """A constant value (3,) from ``start`` to ``end``; ``constant`` is a step at 0."""

    def __init__(self, value, start=0.0, end=math.inf):
        super().__init__(start, end)
        self.value_ = _vec3(value, 'value')

    def _raw(self, ts):
        return np.broadcast_to(self.value_, (ts.size, 3))


class SinusoidDisturbance(Disturbance):
    """offset + amplitude * sin(frequency * t + phase); frequency in rad/s, per channel."""

    def __init__(self, amplitude, frequency, phase=0.0, offset=0.0, start=0.0, end=math.inf):
        super().__init__(start, end)
        self.amplitude = _vec3(amplitude, 'amplitude')
        self.frequency = _vec3(frequency, 'frequency')
        self.phase = _vec3(phase, 'phase')
        self.offset = _vec3(offset, 'offset')

    def _raw(self, ts):
        return self.offset + self.amplitude * np.sin(
            np.outer(ts, self.frequency) + self.phase)


class NoiseDisturbance(Disturbance):
    """
    Band-limited noise: a seeded sum of sinusoids with frequencies up to ``cutoff_hz``.

    Evaluable at any time (the plant's RK4 sub-steps need that), repeatable for a seed,
    zero mean, with standard deviation ``std`` (3,) per channel.
    """

    def __init__(self, std, cutoff_hz=1.0, seed=0, components=32, start=0.0, end=math.inf):
        super().__init__(start, end)
        if not cutoff_hz > 0.0:
            raise ValueError(f'noise cutoff_hz must be > 0, got {cutoff_hz}')
        if int(components) < 1:
            raise ValueError(f'noise components must be >= 1, got {components}')
        self.std = _vec3(std, 'std')
        rng = np.random.default_rng(int(seed))
        n = int(components)
        self._w = 2.0 * math.pi * rng.uniform(0.0, cutoff_hz, size=(n, 3))
        self._phi = rng.uniform(0.0, 2.0 * math.pi, size=(n, 3))
        # Each unit sinusoid has variance 1/2: scale the sum of n to variance std^2.
        self._a = self.std * math.sqrt(2.0 / n)

    def _raw(self, ts):
        arg = ts[:, None, None] * self._w[None] + self._phi[None]
        return self._a * np.sin(arg).sum(axis=1)


class SumDisturbance(Disturbance):
    """The sum of several profiles."""

    def __init__(self, terms, start=0.0, end=math.inf):
        super().__init__(start, end)
        self.terms = list(terms)

    def _raw(self, ts):
        out = np.zeros((ts.size, 3))
        for term in self.terms:
            out = out + term.values(ts)
        return out


TYPES = {  # disturbance.type -> class (params.py offers these, 'sum' composes them)
    'paper': PaperDisturbance,
    'none': NoDisturbance,
    'constant': StepDisturbance,
    'step': StepDisturbance,
    'sinusoid': SinusoidDisturbance,
    'noise': NoiseDisturbance,
}


def from_spec(spec):
    """
    Build a profile from plain data, e.g. ``{'type': 'paper'}``.

    ``{'type': 'sum', 'terms': [spec, ...]}`` composes profiles. Raises ValueError naming
    the type and the keys it accepts when the spec does not fit.
    """
    if isinstance(spec, str):
        spec = {'type': spec}
    spec = dict(spec)
    kind = spec.pop('type', None)
    if kind == 'sum':
        terms = [from_spec(s) for s in spec.pop('terms', [])]
        return SumDisturbance(terms, **spec)
    if kind not in TYPES:
        raise ValueError(
            f"disturbance type must be one of {sorted(TYPES) + ['sum']}, got {kind!r}")
    try:
        return TYPES[kind](**spec)
    except TypeError as exc:
        raise ValueError(f'disturbance {kind!r}: {exc}') from None
