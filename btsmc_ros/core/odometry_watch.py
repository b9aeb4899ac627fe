"""
The controller's watch over its odometry: arrival checks and a time-out. No ROS.

What it decides, the controller node only carries out (README, "Safety"):

- a non-finite pose, a frame other than ``frame_id``, or a stamp that does not advance
  is refused: zero velocity, and a counter says why;
- a sample older than the newest one taken (late, or reordered on a lossy link) is
  dropped and counted: no zero, the last command stands until a newer sample is answered;
- the stamp last answered, sent again (a lockstep resend), gets the same answer again;
- a stamp far back (more than ``odom_timeout``: a replay that loops, a /clock reset) is
  stepped after a clean start that also restarts the trajectory's time;
- odometry older than ``odom_timeout`` on the node clock: zero velocity until it comes
  back, then a resume from rest (learning kept); a gap that ends before the time-out
  fired is counted and stepped as it is (the last command kept acting).
"""

from typing import NamedTuple

import numpy as np

COUNTS = ('nonfinite_odom', 'wrong_frame', 'stamp_not_advancing', 'late_dropped',
          'time_jumps', 'gaps', 'timeouts')
INTERVAL_GAIN = 0.05  # of the running mean of the odometry period (about 20 samples)
LATE = 'late odometry sample (older than the newest): dropped, the last command stands'


def stamp_check(last, t, limit):
    """
    Classify the stamp t against the previous one, last (None before the first sample).

    Returns 'ok'; 'backwards' for t <= last within ``limit`` (refused); 'jump' for a jump
    back further than limit (time itself restarted); 'gap' for a step forward larger than
    limit. Any unit, the same for all three (s, or integer ns for exact comparisons).
    """
    if last is None:
        return 'ok'
    if t <= last:
        return 'backwards' if last - t <= limit else 'jump'
    return 'gap' if t - last > limit else 'ok'


class Arrival(NamedTuple):
    """What to do with one odometry sample."""

    # 'refuse' (send zero), 'same' (send the last answer), 'step', or 'drop' (send
    # nothing: the last command stands)
    action: str
    why: str = ''          # 'refuse': the reason, to log ('step': a note to log, or '')
    clean: str = ''        # 'step': the reason of a clean start to make first ('' none)
    restart: bool = False  # that clean start also restarts the trajectory's time


class OdometryWatch:
    """
    Check odometry samples as they arrive; tell when they stop coming.

    Parameters
    ----------
    frame_id : str
        The frame odometry must be in (a leading '/' is accepted).
    timeout : float
        odom_timeout (s): the longest silence, and the largest gap or jump back that is
        not a restart.

    """

    def __init__(self, frame_id, timeout):
        self.frame_id = frame_id
        self.timeout_ns = int(timeout * 1e9)
        self.counts = dict.fromkeys(COUNTS, 0)
        self.last_ns = None   # stamp of the last sample stepped (int ns)
        self.last_rx = None   # node-clock time (ns) the last good sample arrived
        self.last_q = None    # the pose of the last sample stepped
        self.refused = ''     # why the last sample was refused, if none was good since
        self.stale = False    # timed out, and nothing good since
        self.interval_ns = None  # the odometry period, averaged over recent samples
        self.repeats = 0      # the last stepped stamp arrived again, this many times

    def _refuse(self, counter, why):
        self.counts[counter] += 1
        self.refused = why
        return Arrival('refuse', why)

    def arrive(self, t_ns, q, frame_id, now_ns, answered=True):
        """
        Classify the sample q = [x, y, theta] stamped t_ns (int ns) in frame frame_id.

        ``now_ns``: the node clock (ns) at arrival; ``answered``: a command was sent for
        the last stepped stamp (only then is a resend answered again). Returns an Arrival.
        """
        if not np.all(np.isfinite(q)):
            return self._refuse('nonfinite_odom', 'non-finite odometry')
        if frame_id.lstrip('/') != self.frame_id:
            return self._refuse('wrong_frame', f'odometry in frame {frame_id!r}, expected '
                                f'{self.frame_id!r}')
        if t_ns == self.last_ns and answered:
            if self.last_q is None or np.allclose(q, self.last_q, rtol=0.0, atol=1e-9):
                # A resend (lockstep), or a robot whose stamps do not advance while it
                # stands still: said if the silence lasts until the time-out.
                self.repeats += 1
                self.refused = (f'its stamp does not advance ({t_ns * 1e-9:.3f} s again, '
                                f'{self.repeats} times, the same pose): is header.stamp '
                                'filled in?')
                return Arrival('same')
            # Not a resend: the pose moved under the same stamp.
            return self._refuse('stamp_not_advancing', 'odometry stamp did not advance '
                                f'({t_ns * 1e-9:.3f} s again) while the pose changed: is '
                                'header.stamp filled in?')
        kind = stamp_check(self.last_ns, t_ns, self.timeout_ns)
        if kind == 'backwards':
            if t_ns == self.last_ns:
                return self._refuse('stamp_not_advancing', 'odometry stamp did not advance '
                                    f'({t_ns * 1e-9:.3f} s again)')
            self.counts['late_dropped'] += 1
            return Arrival('drop', LATE)
        clean, restart, note = '', False, ''
        if kind == 'jump':
            self.counts['time_jumps'] += 1
            clean, restart = f'time jumped back {(self.last_ns - t_ns) * 1e-9:.3f} s', True
        elif kind == 'gap':
            # Only a gap that the time-out answered with zero is a resume from rest; one
            # that ends before the time-out fired left the last command acting.
            self.counts['gaps'] += 1
            gap = f'odometry gap of {(t_ns - self.last_ns) * 1e-9:.3f} s'
            if self.stale:
                clean = gap
            else:
                note = (f'{gap}, longer than odom_timeout, before the time-out fired: the '
                        'last command acted throughout')
        if self.stale:
            self.stale = False
            clean = clean or 'odometry is back'
        if kind == 'ok' and self.last_ns is not None:
            iv = t_ns - self.last_ns
            self.interval_ns = iv if self.interval_ns is None else (
                self.interval_ns + INTERVAL_GAIN * (iv - self.interval_ns))
        self.last_rx = now_ns
        self.last_q = np.array(q, dtype=float)
        self.refused = ''
        self.repeats = 0
        return Arrival('step', note, clean, restart)

    def stepped(self, t_ns):
        """Note that the sample stamped t_ns (int ns) was answered: later ones follow it."""
        self.last_ns = t_ns

    def forget_stamp(self):
        """Take the next sample as the first (the node's own state was rebuilt)."""
        self.last_ns = None

    def age(self, now_ns):
        """
        Return how long (int ns) the last sample stepped is old at node-clock time now_ns.

        Since it arrived, but never more than its stamp says: on a simulated clock the
        sample can be taken before the /clock message of its own time, which would make it
        look older than it is (a robot whose clock runs ahead of the node's gets the
        arrival's figure).
        """
        return min(now_ns - self.last_rx, now_ns - self.last_ns)

    def coast_stamp(self, now_ns):
        """Return the stamp (int ns) a sample arriving at now_ns would carry: last's + age."""
        return self.last_ns + self.age(now_ns)

    def overdue(self, now_ns):
        """
        Return (age in s, first time) when the odometry is older than the time-out, else None.

        Nothing before the first good sample is overdue (nothing has been sent then).
        """
        if self.last_rx is None:
            return None
        age = (now_ns - self.last_rx) * 1e-9
        if age * 1e9 <= self.timeout_ns:
            return None
        first = not self.stale
        if first:
            self.stale = True
            self.counts['timeouts'] += 1
        return age, first

    def take_over(self, old):
        """Carry on from the watch ``old`` (rebuilt for new parameters): stamps, counts."""
        self.counts = old.counts
        self.last_ns, self.last_rx, self.stale = old.last_ns, old.last_rx, old.stale
        self.interval_ns = old.interval_ns

    def clock_jumped(self):
        """Forget what arrived before: the node clock went back."""
        self.counts['time_jumps'] += 1
        self.last_rx = None
        self.stale = False
        self.last_ns = None
