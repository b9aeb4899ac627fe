"""
Discrete learning observer for the disturbance f (docs/method.md, section 2).

At each odometry sample k, with sampling interval tau (s):

    e_k         = q_k - q_hat_k                              (theta component wrapped)
    f_hat_k     = k1 f_hat_{k-1} + K2 e_k + K3 e_{k-1}
    q_hat_{k+1} = q_hat_k + tau (S(q_k) u_k + L e_k + f_hat_k)

The traditional learning observer (TLO) is the same with K3 = 0.

Sign convention, and how it differs from the paper: the paper writes L (q_hat - q) and
-k1 f_hat(t - tau) with positive gains. Taken literally, the first is positive feedback
on the estimation error (q_hat diverges) and the second makes f_hat alternate in sign
every sample. The form above is the stable one.

Bias: for a slowly varying f the fixed point is f_hat = f / (1 + L (1 - k1) / (K2 + K3))
(:func:`steady_state_ratio`); only k1 = 1 removes it. With the paper's gains it is
about 0.62 f.

Gains are per sample (K2, K3, k1 are not scaled by tau), so a tuning holds for the rate
it was tuned at.
"""

import math

import numpy as np

from .model import wrap


def steady_state_ratio(L, K2, K3, k1):
    """f_hat / f at the observer's fixed point for a constant f (per channel)."""
    L, K2, K3 = (np.asarray(x, dtype=float) for x in (L, K2, K3))
    return 1.0 / (1.0 + L * (1.0 - k1) / (K2 + K3))


FRAMES = ('world', 'body')
E_MEAN_SHARE = 0.03  # per sample: the innovation's running mean over about 30 samples
E_RECENT_TIME = 0.2  # s: its short mean, for the position less the noise (position())
# Load evidence (LearningObserver's calm_gain): the innovation's mean over about 10
# samples against its noise, in standard deviations of that mean. Below load_z the
# innovations look white (the learning rate drops to calm_gain), LOAD_WIDTH above it a
# load is being missed (the full rate); 10 samples see a push's onset within 0.2 s at 50 Hz.
LOAD_SHARE = 0.1
NOISE_SHARE = 0.01  # the noise variance from sample-to-sample differences, over 2 s
LOAD_WIDTH = 1.5
FULL_RATE = np.ones(3)
FULL_RATE.setflags(write=False)  # shared by every observer: the share while learning fully
FAST_FADE = 1.25  # fast_gain falls to 1x between fast_samples and this times it
LOADED_TIME = 0.5  # s: the mean of the share's loaded part that fast_gain scales by


def fast_scale(response, fast_gain, fast_samples):
    """
    Return the learning rate's scale for a command response time (1 to ``fast_gain``).

    ``response``: the command path's delay plus its speed lag, as the loop models it, in
    odometry periods. ``fast_gain`` up to ``fast_samples`` periods, falling linearly to 1
    at FAST_FADE times it; 1 with no response known (None).
    """
    if fast_gain <= 1.0 or response is None:
        return 1.0
    fade = (FAST_FADE * fast_samples - response) / ((FAST_FADE - 1.0) * fast_samples)
    return 1.0 + (fast_gain - 1.0) * min(max(fade, 0.0), 1.0)


def to_body(v, theta):
    """Rotate a world-frame (x, y, theta) vector into the frame of heading theta."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


def to_world(v, theta):
    """Rotate a body-frame (along, left, theta) vector into the world frame."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


class LearningObserver:
    """
    The learning observer; gains L, K2, K3 are diagonals, shape (3,); k1 a scalar.

    Call :meth:`update` once per odometry sample with the measured state and the command
    that was held since the previous sample. It returns f_hat_k, shape (3,), in m/s,
    m/s, rad/s (world frame).
    """

    def __init__(self, L, K2, K3, k1, frame='world', calm_gain=1.0, calm_at_goal=False,
                 load_z=(1.0, 1.0, 1.0), load_hold=0.0, load_hold_paths=False,
                 fast_gain=1.0, fast_samples=10.0):
        if frame not in FRAMES:
            raise ValueError(f'frame must be one of {FRAMES}, got {frame!r}')
        if not 0.0 < calm_gain <= 1.0:
            raise ValueError(f'calm_gain must be in (0, 1], got {calm_gain!r}')
        if not load_hold >= 0.0:
            raise ValueError(f'load_hold must be >= 0 s, got {load_hold!r}')
        if not (fast_gain >= 1.0 and fast_samples > 0.0):
            raise ValueError(f'fast_gain must be >= 1 and fast_samples > 0, got '
                             f'{fast_gain!r}, {fast_samples!r}')
        self.fast_gain, self.fast_samples = float(fast_gain), float(fast_samples)
        # Set by the loop: the command path's delay + speed lag, in odometry periods.
        self.response = None
        self.frame = frame
        self.calm_gain = float(calm_gain)
        self.urgent = False  # set by the loop: the robot is well off, learn at the full rate
        self.calm_at_goal = bool(calm_at_goal)
        self.load_z = [float(z) for z in np.broadcast_to(np.asarray(load_z, dtype=float), (3,))]
        self.load_hold = float(load_hold)
        self.load_hold_paths = bool(load_hold_paths)
        self.on_path = False  # set by the loop: a path run (load_hold_paths decides the hold)
        self._calm_share = np.full(3, self.calm_gain)  # the share while a goal is held
        self._calm_share.setflags(write=False)
        self.resting = False  # set by the loop: a goal is held (calm_at_goal: at calm_gain)
        self.L = np.broadcast_to(np.asarray(L, dtype=float), (3,)).copy()
        self.K2 = np.broadcast_to(np.asarray(K2, dtype=float), (3,)).copy()
        self.K3 = np.broadcast_to(np.asarray(K3, dtype=float), (3,)).copy()
        self.k1 = float(k1)
        # A channel with L = 0 keeps no prediction to average into; the others set the end.
        self._slowest = float(self.L[self.L > 0.0].min()) if (self.L > 0.0).any() else np.inf
        self.reset()

    def reset(self):
        """Forget the state; the next update re-initialises q_hat at the measurement."""
        self.f_hat = np.zeros(3)
        self.f_body = np.zeros(3)
        self.e_mean = np.zeros(3)
        self.loaded = None  # the share's loaded part, its mean over LOADED_TIME (fast_gain)
        self.restart()
        self.averaging = False  # at the start the robot stands at its first pose

    def restart(self, f_hat=None, theta=None):
        """
        Start the pose estimate again at the next measurement, keeping f_hat.

        After a gap in the odometry: the disturbance learned is usually still there, the
        innovation over the gap is not a measure of it. Kept too is the innovation's
        recent mean e_mean, the lag of q_hat behind q under a load (L e_mean is the part
        of the drift f_hat has not learned yet): q_hat restarts at the measurement less
        that lag.

        That start holds one sample's noise; with the gain L alone the offset would decay
        as exp(-L t), and learned, the decay would become a drift in f_hat that moves the
        robot for about a second. So until 1 / n falls below L tau, the n-th innovation's
        part beyond e_mean is taken in with the weight 1 / n: q_hat is the mean of the
        measurements so far carried along by the model (a Kalman filter's gain after a
        vague start), and the offset shrinks as 1 / sqrt(n) instead.

        ``f_hat`` (world frame, shape (3,)) at the heading ``theta`` (rad) replaces the
        learned one when the caller knows better: the drift the loop carried over the gap
        as the robot turned (tracking.TrackingLoop.coast), which a push fixed in the world
        changes while a body-frame f_hat would be kept as it was.
        """
        if f_hat is not None:
            self.f_hat = np.array(f_hat, dtype=float)
            self.f_body = to_body(self.f_hat, theta)
        self.q_hat = None
        self.q_prev = None
        self.e = self.e_mean.copy()
        self.e_recent = self.e_mean.copy()
        self.samples = 0
        self.e_load = [0.0, 0.0, 0.0]  # innovation mean over ~10 samples, learning frame
        self.e_last = None             # last innovation in the learning frame
        self.noise_var = None          # its noise variance per channel
        self.share = FULL_RATE  # learning rate in use / the full one, per channel
        self.averaging = True   # the weight 1 / n on the innovation's news (see above)

    def update(self, q, u_prev, tau):
        """
        Process one sample.

        Parameters
        ----------
        q : sequence of 3 float
            Measured state q_k = [x (m), y (m), theta (rad)].
        u_prev : sequence of 2 float
            Command [v (m/s), omega (rad/s)] held over the interval that ends at this sample.
        tau : float
            Time since the previous sample (s).

        Returns
        -------
        f_hat : ndarray, shape (3,)

        """
        q = np.asarray(q, dtype=float)
        if self.q_hat is None:
            # First sample: start at the measurement (less the lag kept by a restart).
            self.q_hat = q - self.e_mean
            self.q_prev = q.copy()
            self.samples = 1
            return self.f_hat.copy()
        th = self.q_prev[2]
        self.q_hat = self.predict(u_prev, tau)
        e_prev = self.e
        self.e = q - self.q_hat
        self.e[2] = wrap(self.e[2])
        self.e_mean += E_MEAN_SHARE * (self.e - self.e_mean)
        self.e_recent += min(1.0, tau / E_RECENT_TIME) * (self.e - self.e_recent)
        if self.frame == 'world':
            k = self._scheduled(self._learning_share(self.e, tau), tau)
            self.f_hat = self.k1 * self.f_hat + k * (self.K2 * self.e + self.K3 * e_prev)
        else:
            # Learn in the robot's frame: a speed lost along the heading stays along the
            # heading when the robot turns, instead of leaking into a sideways estimate.
            e_b, e_prev_b = to_body(self.e, q[2]), to_body(e_prev, th)
            k = self._scheduled(self._learning_share(e_b, tau), tau)
            self.f_body = self.k1 * self.f_body + k * (self.K2 * e_b + self.K3 * e_prev_b)
            self.f_hat = to_world(self.f_body, q[2])
        self.q_prev = q.copy()
        self.samples += 1
        if self.averaging and 1.0 / self.samples <= self._slowest * tau:
            self.averaging = False
        return self.f_hat.copy()

    def _learning_share(self, e, tau):
        """
        Return the share of the full learning rate for this sample, shape (3,).

        calm_gain while the innovations e (learning frame) look like noise, 1 while their
        recent mean stands LOAD_WIDTH standard deviations beyond ``load_z`` (per channel,
        in between a ramp): learning the noise moves the robot as much as the
        law's own feedback does, and a slower rate halves that but learns a load late.
        With ``load_hold`` (s) the share rises at once but falls back as
        exp(-t / load_hold) (``tau``, s, since the last sample): a load that turns in the
        learning frame (a push fixed in the world, seen on a circle) keeps the evidence
        near its threshold, and a share switching with it moved the robot more than
        either rate. Not on a path (``on_path``, set by the loop) unless
        ``load_hold_paths``: on slow PI servos the held share rang at the corners.
        While ``urgent`` the full rate is used and the statistics are held; while
        ``resting`` (a goal held, with calm_at_goal), calm_gain before all: the load to
        hold at rest is constant, and on a 250 ms PI servo the learning loop rang along
        the heading at rest (+-5 mm, 1.8 s) at the full rate (a robot pushed out of the
        goal has left it, and learns at the full rate again).
        """
        if self.resting and self.calm_at_goal:
            self.share = self._calm_share
            return self.share
        if self.calm_gain >= 1.0 or self.urgent:
            self.share = FULL_RATE
            return self.share
        # Per channel in plain floats: three numbers a sample, numpy's overhead would
        # double the observer's cost.
        e = [float(x) for x in e]
        if self.e_last is None:
            self.e_last = e
            return self.share
        share, var_new = [], []
        hold = self.load_hold if self.load_hold_paths or not self.on_path else 0.0
        for i in range(3):
            d = e[i] - self.e_last[i]
            d2 = 0.5 * d * d  # white noise: the variance; a slow load: ~0
            var = d2 if self.noise_var is None else \
                self.noise_var[i] + NOISE_SHARE * (d2 - self.noise_var[i])
            var_new.append(var)
            self.e_load[i] += LOAD_SHARE * (e[i] - self.e_load[i])
            sd = math.sqrt(max(var, 1e-18) * LOAD_SHARE / (2.0 - LOAD_SHARE))
            up = min(max((abs(self.e_load[i]) / sd - self.load_z[i]) / LOAD_WIDTH, 0.0), 1.0)
            s = self.calm_gain + (1.0 - self.calm_gain) * up
            if hold > 0.0 and s < self.share[i]:
                s = s + (self.share[i] - s) * math.exp(-tau / hold)
            share.append(s)
        self.noise_var, self.e_last = var_new, e
        self.share = np.array(share)
        return self.share

    def _scheduled(self, share, tau):
        """
        Return the learning share with its loaded part scaled by :func:`fast_scale`.

        Behind a quick servo (``response``, set by the loop, within ``fast_samples``
        odometry periods) a load is learned up to ``fast_gain`` times faster: a push that
        changes round a lemniscate is otherwise learned late, and the robot runs off by
        the lag; behind a slow one the faster learning loop rings. In periods, since K2
        and K3 act per sample: at 100 Hz they already learn twice as fast per second as
        at 50. Only the part of the share above calm_gain is scaled, by its mean over
        LOADED_TIME (``tau``, s, since the last sample): noise that looks like a load for
        a sample or two is not learned faster, a load that stays is. Not on a path
        (``on_path``), where slow PI servos rang at the corners and nothing was gained
        (docs/method.md section 2).
        """
        if self.on_path:
            return share
        scale = fast_scale(self.response, self.fast_gain, self.fast_samples)
        if scale == 1.0:
            return share
        loaded = 1.0 if self.calm_gain >= 1.0 else \
            (share - self.calm_gain) / (1.0 - self.calm_gain)
        if self.loaded is None:
            self.loaded = loaded
        else:
            self.loaded = self.loaded + min(1.0, tau / LOADED_TIME) * (loaded - self.loaded)
        return share * (1.0 + (scale - 1.0) * self.loaded)

    def noise_sd(self, channel):
        """Return the innovation's noise (one std dev; m, m, rad) on a channel, or None."""
        if self.noise_var is None:
            return None
        return math.sqrt(max(self.noise_var[channel], 0.0))

    def predict(self, u_prev, tau):
        """
        Return the prediction q_hat of the coming sample, shape (3,); nothing is updated.

        Over the interval that just ended (tau, s), with the previous sample's terms and
        the command u_prev = [v, omega] held over it. None before the first sample.
        """
        if self.q_hat is None:
            return None
        th = self.q_prev[2]
        v, w = float(u_prev[0]), float(u_prev[1])
        drive = np.array([v * math.cos(th), v * math.sin(th), w])
        if self.averaging:
            gain = np.maximum(self.L * tau, 1.0 / self.samples)
            q_hat = self.q_hat + tau * (drive + self.f_hat + self.L * self.e_mean) + \
                gain * (self.e - self.e_mean)
        else:
            q_hat = self.q_hat + tau * (drive + self.L * self.e + self.f_hat)
        q_hat[2] = wrap(q_hat[2])
        return q_hat

    def steady_drift(self, f_hat=None):
        """
        Return f_hat + L times the innovation's recent mean, shape (3,) (m/s, m/s, rad/s).

        The velocity beyond the commanded one that the prediction adds in steady state:
        with k1 < 1, or a load that turns in the robot's frame faster than f_hat learns,
        f_hat alone is short of it and L e makes up the rest. ``f_hat``: the estimate in
        use (another node's; None: this observer's).
        """
        return (self.f_hat if f_hat is None else np.asarray(f_hat, dtype=float)) + \
            self.L * self.e_mean

    def predict_unbiased(self, u_prev, tau):
        """Return :meth:`predict` plus the innovation's recent mean (its lag under a load)."""
        q_hat = self.predict(u_prev, tau)
        if q_hat is not None:
            q_hat = q_hat + self.e_mean
            q_hat[2] = wrap(q_hat[2])
        return q_hat

    def position(self):
        """
        Return the position at this sample less its noise (m, shape (2,)): q_hat_k + e_recent.

        e_recent is the innovation's mean over about E_RECENT_TIME, shorter than e_mean's
        30 samples: under a load that changes (a push round a lemniscate on tyres that
        grip) the innovation grows, and e_mean lags it by millimetres.
        """
        return self.q_hat[:2] + self.e_recent[:2]

    def estimate(self, blend=0.0, heading_blend=1.0, unbiased=False):
        """
        Return the filtered pose q_hat_k + (blend, blend, heading_blend) e_k; shape (3,).

        q_hat_k is the observer's prediction of this sample, e_k = q_k - q_hat_k the
        innovation; a share of 1 gives the measurement back, 0 the prediction (odometry
        noise filtered by L tau). Heading noise goes into omega through the stiff heading
        loop, so a heading share of about 0.2 halves the command's total variation; at 0
        the heading would lag by the observer's time constant.

        ``unbiased``: the prediction corrected by the innovation's recent mean first,
        q_k - (1 - share) (e_k - e_mean): only the sample-to-sample part of the innovation
        (the noise) is filtered out, not the lag a load the observer is still learning
        gives its prediction.
        """
        share = np.array([blend, blend, heading_blend])
        q = self.q_hat + share * self.e
        if unbiased:
            q = q + (1.0 - share) * self.e_mean
        q[2] = wrap(q[2])
        return q


class NullObserver:
    """No observer: f_hat = 0 (the 'no observer' baseline)."""

    samples = 0
    urgent = False
    resting = False
    response = None

    def reset(self):
        """Nothing to forget."""

    restart = reset

    def predict(self, u_prev, tau):
        """No prediction: None."""
        return None

    predict_unbiased = predict

    def noise_sd(self, channel):
        """No estimate: None."""
        return None

    def steady_drift(self, f_hat=None):
        """No estimate: f_hat as given, else zeros; shape (3,)."""
        return np.zeros(3) if f_hat is None else np.asarray(f_hat, dtype=float)

    def update(self, q, u_prev, tau):
        """Return zeros, shape (3,)."""
        return np.zeros(3)
