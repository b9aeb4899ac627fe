"""
Matching inputs to odometry samples by stamp. No ROS.

An odometry sample is answered with the disturbance estimate and the reference of the
same stamp when those come from other nodes (observer, reference). In lockstep every
input arrives and the answer is exact; on a real robot one may be late or lost, so a
sample waits at most ``wait`` seconds (the caller's wall clock) and then goes with the
latest input, and a newer sample releases the one held before it.

Stamps are integer nanoseconds, compared exactly.
"""

KEEP = 64  # inputs kept by stamp while waiting for their odometry


class StampStore:
    """
    Values by stamp (ns), the ``keep`` newest, and the latest value received.

    ``take(t)`` returns the value of stamp t, or the latest when t never came.
    """

    def __init__(self, keep=KEEP):
        self.keep = keep
        self.values = {}
        self.latest = None

    def add(self, t_ns, value):
        """Store value under stamp t_ns; the oldest goes when more than keep are held."""
        self.values[t_ns] = value
        self.latest = value
        if len(self.values) > self.keep:
            del self.values[min(self.values)]

    def __contains__(self, t_ns):
        return t_ns in self.values

    def take(self, t_ns, default=None):
        """Remove and return the value of stamp t_ns (absent: default, or the latest)."""
        return self.values.pop(t_ns, self.latest if default is None else default)

    def clear(self, forget_latest=False):
        """Drop what is stored (and the latest, when time restarted)."""
        self.values.clear()
        if forget_latest:
            self.latest = None


class Held:
    """One sample held while it waits, with the time (ns, caller's clock) it was held."""

    def __init__(self):
        self.sample = None
        self.since = 0

    def hold(self, sample, now_ns):
        """Hold sample from now_ns."""
        self.sample, self.since = sample, now_ns

    def release(self):
        """Return the held sample (None when nothing is held) and hold nothing."""
        sample, self.sample = self.sample, None
        return sample

    def overdue(self, now_ns, wait):
        """Tell whether a sample has been held for wait seconds or more."""
        return self.sample is not None and (now_ns - self.since) * 1e-9 >= wait


class SampleMatcher:
    """
    Pairs odometry samples with the estimate and reference of their stamp.

    ``need_estimate`` and ``need_reference`` say which inputs come from outside (the
    caller sets them as publishers appear). Each call returns the samples now ready as
    a list of ``(t_ns, sample, estimate, reference)``; estimate and reference are None
    where not needed (or never received).

    Parameters
    ----------
    wait : float
        Longest wait (s) for a sample's inputs before it goes with the latest ones.

    """

    def __init__(self, wait):
        self.wait = wait
        self.need_estimate = self.need_reference = False
        self.estimates = StampStore()
        self.references = StampStore()
        self.held = Held()
        self.held_t = None

    def _inputs(self, t_ns):
        est = self.estimates.take(t_ns) if self.need_estimate else None
        ref = self.references.take(t_ns) if self.need_reference else None
        return t_ns, est, ref

    def _release(self):
        t_ns, sample = self.held_t, self.held.release()
        if sample is None:
            return []
        t_ns, est, ref = self._inputs(t_ns)
        return [(t_ns, sample, est, ref)]

    def _complete(self, t_ns):
        return (not self.need_estimate or t_ns in self.estimates) and (
            not self.need_reference or t_ns in self.references)

    def is_held(self, t_ns):
        """Tell whether the sample of stamp t_ns is the one waiting (a resend)."""
        return self.held.sample is not None and self.held_t == t_ns

    def odometry(self, t_ns, sample, now_ns):
        """Take a new sample: the one held before goes first, then this one when complete."""
        ready = self._release()
        if self._complete(t_ns):
            return ready + [(t_ns, sample, *self._inputs(t_ns)[1:])]
        self.held.hold(sample, now_ns)
        self.held_t = t_ns
        return ready

    def estimate(self, t_ns, f_hat):
        """Take an estimate for stamp t_ns; release the held sample when that completes it."""
        self.estimates.add(t_ns, f_hat)
        return self._ready()

    def reference(self, t_ns, ref):
        """Take a reference for stamp t_ns; release the held sample when that completes it."""
        self.references.add(t_ns, ref)
        return self._ready()

    def _ready(self):
        if self.held.sample is not None and self._complete(self.held_t):
            return self._release()
        return []

    def poll(self, now_ns):
        """Release the held sample once overdue, if each needed input has come at least once."""
        if (self.need_estimate and self.estimates.latest is None) or (
                self.need_reference and self.references.latest is None):
            return []  # nothing to fall back on yet: keep waiting
        return self._release() if self.held.overdue(now_ns, self.wait) else []

    @property
    def waiting(self):
        """Tell whether a sample is held."""
        return self.held.sample is not None

    def clear(self, forget_latest=False):
        """Drop the held sample and the stored inputs (and the latest, on a time restart)."""
        self.held.release()
        self.estimates.clear(forget_latest)
        self.references.clear(forget_latest)
