"""
Tracking health: what /diagnostics and the log say about how the tracking is going.

Judged once per control sample from the loop's own figures, so an operator is told when
tracking fails even though every message is valid:

- ERROR when the position error |p - p_d| exceeds ``error_limit`` (m);
- WARN when |s| of a position channel has stayed above eps for longer than
  ``band_time`` (s), when more than ``limited_share`` of the last second's commands
  were held back by the limits (Limits.held_back: not a rate limit trimming noise), or
  when a channel's gain has sat at K_max for longer than ``band_time`` (touching the cap
  for a few samples is the adaptive gain at work, not a failure).

Until the error has first come within ``error_limit`` (a start away from the trajectory)
a large error that is shrinking over the last second, or has had less than a second since
the start to shrink, is WARN 'converging', not ERROR. The message names every
reason; :attr:`Health.changed` tells the caller to log a change once it has held for
``HOLD`` seconds (an ERROR at once), so a reason that comes and goes several times a second
is not logged each time.
"""

import collections
import math

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = ('OK', 'WARN', 'ERROR')
HOLD = 1.0  # s a new level and reasons must hold before they are logged


class Health:
    """
    Rolling judgement of one tracking loop.

    Parameters
    ----------
    eps : float
        Error band of the position channels (m).
    band_time : float
        Seconds |s| may stay above eps before a WARN.
    limited_share : float
        Share (0..1) of limited commands over the last second that gives a WARN.
    error_limit : float
        Position error (m) past which the level is ERROR.

    """

    def __init__(self, eps, band_time=1.0, limited_share=0.5, error_limit=0.5):
        self.eps, self.band_time = float(eps), float(band_time)
        self.limited_share, self.error_limit = float(limited_share), float(error_limit)
        self.reset()

    def reset(self):
        """Forget the history (a clean start)."""
        self.out_since = None
        self.window = collections.deque()
        self.n_limited = 0         # of the window's samples, limited (a running count)
        self.level, self.message = OK, 'tracking'
        self.changed = False
        self.position_error = 0.0
        self.share = 0.0
        self.at_cap = ()
        self.cap_since = {}        # channel -> time its gain reached K_max
        self._key = (OK, ())       # the state last reported
        self._pending = None       # (key, since) of a state not yet held for HOLD
        self.converged = False     # the error has been within error_limit once
        self.errors = collections.deque()  # (t, position error) over the last second
        self.started = None        # time of the first sample since the reset

    def update(self, t, s, limited, gains, gain_cap):
        """
        Judge one sample at time t (s).

        ``s`` are the sliding variables (3,), ``limited`` whether the command was limited,
        ``gains`` the channel gains (3,), ``gain_cap`` K_max.
        """
        err = math.hypot(s[0], s[1])
        self.position_error = err
        if max(abs(s[0]), abs(s[1])) > self.eps:
            if self.out_since is None:
                self.out_since = t
        else:
            self.out_since = None
        self.window.append((t, bool(limited)))
        self.n_limited += bool(limited)
        while self.window and self.window[0][0] <= t - 1.0:
            self.n_limited -= self.window.popleft()[1]
        self.errors.append((t, err))
        if self.started is None:
            self.started = t
        while self.errors and self.errors[0][0] <= t - 1.0:
            self.errors.popleft()
        self.converged = self.converged or err <= self.error_limit
        self.share = self.n_limited / len(self.window)
        capped = [ch for ch, k in zip('xyt', gains) if math.isfinite(gain_cap) and k >= gain_cap]
        self.cap_since = {ch: self.cap_since.get(ch, t) for ch in capped}
        self.at_cap = tuple(ch for ch in capped if t - self.cap_since[ch] > self.band_time)
        reasons = []
        level = OK
        if err > self.error_limit:
            # Before a second of history the trend tells nothing: from rest a robot
            # answers only after its delay, servo lag and acceleration limit.
            young = t - self.started < 1.0
            shrinking = young or err < self.errors[0][1]
            if not self.converged and shrinking:
                level = WARN
                reasons.append(('converging', f'converging: position error {err:.3f} m'))
            else:
                level = ERROR
                reasons.append(('error', f'position error {err:.3f} m above the limit '
                                         f'{self.error_limit:g} m'))
        if self.out_since is not None and t - self.out_since > self.band_time:
            level = max(level, WARN)
            reasons.append(('band', f'|s| above eps = {self.eps:g} m for '
                                    f'{t - self.out_since:.1f} s'))
        if self.share > self.limited_share:
            level = max(level, WARN)
            reasons.append(('limited', f"{100 * self.share:.0f} % of the last second's "
                                       'commands limited'))
        if self.at_cap:
            level = max(level, WARN)
            names = {'x': 'x', 'y': 'y', 't': 'theta'}
            reasons.append(('cap', 'gain at K_max on ' + ', '.join(names[c] for c in self.at_cap)))
        message = '; '.join(text for _, text in reasons) if reasons else 'tracking'
        # Log on a change of level or reason, not on every changed figure in the text.
        key = (level, tuple(tag for tag, _ in reasons))
        self.changed = False
        if key == self._key:
            self._pending = None
        elif self._pending is None or self._pending[0] != key:
            self._pending = (key, t)
        if self._pending is not None and (level == ERROR or t - self._pending[1] >= HOLD):
            self.changed, self._key, self._pending = True, key, None
        self.level, self.message = level, message
        return level
