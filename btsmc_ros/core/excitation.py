"""
A short, safe excitation for identifying a robot's command path (identification.py).

Steps in v alone (short moves forward and back), then in omega alone (turns in place),
each step held long enough for the servos to settle (0.4-1 s against lags of 0.02-0.3 s),
at two amplitudes and in both directions. Every step is paired with one of the opposite
sign and the same length, so the robot ends each pattern where it started (up to the
servos' lag and the disturbance): with v_amp = 0.5 m/s it stays within about half a metre
of its start. The commands are meant to go through the controller's limits
(core/limits.py), which turn the steps into ramps at a_max and alpha_max.
"""

import numpy as np

# (level as a share of the amplitude, hold time in s): each level is undone by one of
# the opposite sign and the same hold, so the pattern moves the robot by zero.
PATTERN = ((1.0, 1.0), (0.0, 0.5), (-1.0, 1.0), (0.0, 0.5), (0.5, 0.6), (-0.5, 0.6),
           (0.0, 0.4), (-1.0, 0.8), (1.0, 0.8), (0.0, 0.5))
PATTERN_S = sum(h for _, h in PATTERN)
MAX_DURATION = 40.0  # s


class Excitation:
    """
    The command schedule: v patterns over the first half, omega patterns over the second.

    Parameters
    ----------
    duration : float
        Total length (s), in [2 PATTERN_S, MAX_DURATION]; whole patterns only, the rest of
        each half at rest.
    v_amp : float
        Largest |v| asked for (m/s), > 0.
    omega_amp : float
        Largest |omega| asked for (rad/s), > 0.

    """

    def __init__(self, duration, v_amp, omega_amp):
        if not 2.0 * PATTERN_S - 1e-9 <= duration <= MAX_DURATION:
            raise ValueError(f'identify.duration must be in [{2.0 * PATTERN_S:g}, '
                             f'{MAX_DURATION:g}] s, got {duration}')
        if not (v_amp > 0.0 and omega_amp > 0.0):
            raise ValueError('the excitation needs limits.v_max > 0 and limits.omega_max > 0 '
                             f'(got {v_amp} m/s, {omega_amp} rad/s)')
        self.duration = float(duration)
        self.v_amp, self.omega_amp = float(v_amp), float(omega_amp)
        self.half = 0.5 * self.duration
        self.repeats = int((self.half + 1e-9) // PATTERN_S)
        edges = np.cumsum([0.0] + [h for _, h in PATTERN])
        self._edges, self._levels = edges, np.array([lv for lv, _ in PATTERN])

    def _level(self, t):
        k, tp = divmod(t, PATTERN_S)
        if k >= self.repeats:
            return 0.0
        i = int(np.searchsorted(self._edges, tp, side='right')) - 1
        return float(self._levels[min(i, len(self._levels) - 1)])

    def command(self, t):
        """Return the (v m/s, omega rad/s) asked for at t s after the start; zeros after."""
        if t < 0.0 or t >= self.duration:
            return 0.0, 0.0
        if t < self.half:
            return self.v_amp * self._level(t), 0.0
        return 0.0, self.omega_amp * self._level(t - self.half)
