"""
Identify a robot's command path from the commands it was sent and its odometry.

What the controller models of a robot (actuation.py: ``compensation.*``) and the rate its
per-sample observer gains are tuned for (``expected_rate``), fitted per channel c in
{v, omega} to

    y_c(t) = K_c x_c(t),    tau_c dx_c/dt = u_c(t - d_c) - x_c(t)

with u_c the command (held until the next), d_c the delay from the stamp of the odometry
sample a command answers to the command's acting (the controller's convention: it
includes computing and the odometry's own latency), tau_c the servos' lag and K_c the
gain (wheel calibration: 1 when the odometry and the wheels agree; encoder odometry
cannot see a radius error, it needs a gyro or an external reference).

The measured y is the distance along the heading and the heading change over windows of
about 0.1 s of odometry, from differences of the pose, not from the odometry's twist:
diff_drive_controller averages its twist over ``velocity_rolling_window_size`` samples,
which looks like delay. The model is integrated exactly over the recorded command times
and compared over the same windows (an output-error fit): K by least squares at each
(d, tau) of a grid, coarse then fine; the ranges are where the squared error stays within
one standard error of its least (a profile of the error, overlapping windows counted
once).

Used by ``btsmc-identify`` (a bag), the ``identify`` node (its own excitation,
excitation.py) and the zoo's check against the simulated robots' known values.
"""

from dataclasses import asdict, dataclass, field
import math

import numpy as np

from .model import wrap

WINDOW_S = 0.1          # s of odometry per compared window
ACCEL_WINDOW_S = 0.2    # s: speeds for the reached accelerations (noise / window^2)
DELAY_GRID = (0.0, 0.5, 0.01)   # s: first, last, step of the coarse grid
LAG_GRID = (0.0, 1.0, 0.01)
FINE_STEP = 0.001       # s, over two coarse steps either side of the coarse best
MIN_DURATION = 5.0      # s of recording
MIN_STEPS = 4           # excursions of a command beyond half its largest value
MIN_R2 = 0.9
MIN_TRUST_R2 = 0.7  # below this on a channel no file: the model does not hold (zoo >= 0.89)
# A channel fitted with no lag beside one with a lag, and a delay of several samples: how
# a PI wheel servo's slow integral tail looks to a first-order fit (the zoo's 150 / 250 ms
# PI servos: the turn's lag 0, 56-92 ms of delay where the true one is 10-20 ms).
NO_LAG = 0.005  # s
SOME_LAG = 0.02  # s
CHANNELS = ('v', 'omega')


@dataclass
class Recording:
    """
    Commands and odometry on one time base (the odometry's stamps).

    Attributes
    ----------
    t_odom : ndarray of int, shape (M,)
        Odometry stamps (ns).
    q : ndarray, shape (M, 3)
        Poses [x (m), y (m), theta (rad)].
    t_cmd : ndarray of int, shape (N,)
        Times the commands were sent (ns, the stamp of the odometry each answers).
    u : ndarray, shape (N, 2)
        Commands [v (m/s), omega (rad/s)], each held until the next.

    """

    t_odom: np.ndarray
    q: np.ndarray
    t_cmd: np.ndarray
    u: np.ndarray


@dataclass
class ChannelFit:
    """The fit of one channel (v or omega): delay and lag in s, gain, quality."""

    name: str
    delay: float
    lag: float
    gain: float
    r2: float
    delay_range: tuple
    lag_range: tuple
    command_std: float
    steps: int
    at_edge: bool


@dataclass
class Identification:
    """What was found; ``warnings`` says what the recording could not tell."""

    rate_hz: float
    jitter_s: float
    lost_share: float
    duration_s: float
    noise: tuple          # (m, m, rad): standard deviation of the pose noise
    delay: float          # s, shared by the channels
    delay_range: tuple
    v: ChannelFit
    omega: ChannelFit
    reached: dict         # v (m/s), omega (rad/s), a (m/s^2), alpha (rad/s^2)
    warnings: list = field(default_factory=list)

    def as_dict(self):
        """Return a JSON-ready dict."""
        return asdict(self)


def _sorted_unique(t, x):
    order = np.argsort(t, kind='stable')
    t, x = np.asarray(t)[order], np.asarray(x)[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], x[keep]


def timing(t_ns):
    """Return (rate Hz, jitter s, lost share) of odometry stamps (sorted, unique)."""
    dt = np.diff(t_ns) * 1e-9
    period = float(np.median(dt))
    lost = np.clip(np.round(dt / period) - 1.0, 0.0, None).sum()
    regular = dt[dt < 1.5 * period]
    jitter = float(np.std(regular)) if regular.size else 0.0
    return 1.0 / period, jitter, float(lost / (dt.size + lost))


def pose_noise(q):
    """
    Return the standard deviation of white noise on each pose axis, shape (3,).

    From second differences (6 sigma^2 for white noise; a smooth motion adds little at
    odometry rates), as a median absolute deviation so that steps do not count.
    """
    qq = np.array(q, dtype=float)
    qq[:, 2] = np.unwrap(qq[:, 2])
    d2 = np.diff(qq, n=2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return tuple(float(x) for x in 1.4826 * mad / math.sqrt(6.0))


def increments(q):
    """Per odometry interval: distance along the mid heading (m), heading change (rad)."""
    dth = np.angle(np.exp(1j * np.diff(q[:, 2])))
    mid = q[:-1, 2] + 0.5 * dth
    dp = np.diff(q[:, :2], axis=0)
    return dp[:, 0] * np.cos(mid) + dp[:, 1] * np.sin(mid), dth


def travelled(q0, q1):
    """Return increments() for one interval, pose q0 to q1: (m, rad), scalars (lag_fit.py)."""
    dth = wrap(q1[2] - q0[2])
    mid = q0[2] + 0.5 * dth
    return ((q1[0] - q0[0]) * math.cos(mid) + (q1[1] - q0[1]) * math.sin(mid), dth)


class _Response:
    """The lagged command's integral C(t) = int x dt, exact for a held command."""

    def __init__(self, events, u):
        self.e = np.asarray(events, dtype=float)
        self.u = np.asarray(u, dtype=float)
        self.du = np.diff(self.e)

    def at_events(self, tau):
        """Return (x, C) at each event for the lag tau (s); steady at u_0 before."""
        n = self.e.size
        x, c = np.empty(n), np.empty(n)
        x[0], c[0] = self.u[0], 0.0
        a = np.exp(-self.du / tau)
        g = tau * (1.0 - a)
        for j in range(n - 1):
            dx = x[j] - self.u[j]
            x[j + 1] = self.u[j] + dx * a[j]
            c[j + 1] = c[j] + self.u[j] * self.du[j] + dx * g[j]
        return x, c

    def index(self, t):
        """Return (event index, time since it) for query times t (any shape)."""
        j = np.searchsorted(self.e, t, side='right') - 1
        jc = np.clip(j, 0, None)
        return j, jc, t - self.e[jc]

    def integral(self, tau, j, jc, dt, xc):
        """C at the queries (j, jc, dt from index()) with (x, C) = xc from at_events()."""
        x, c = xc
        uj = self.u[jc]
        before = j < 0  # steady at the first command before it was sent
        decay = np.exp(-np.where(before, 0.0, dt) / tau)
        out = c[jc] + uj * dt + (x[jc] - uj) * tau * (1.0 - decay)
        return np.where(before, self.u[0] * dt, out)


class _Channel:
    """One channel's data: the command's response and the measured window sums."""

    def __init__(self, name, t_cmd, u, t_odom, y_inc, k):
        self.name, self.u, self.t, self.k = name, np.asarray(u, dtype=float), t_odom, k
        self.resp = _Response(t_cmd, u)
        cum = np.concatenate([[0.0], np.cumsum(y_inc)])
        self.meas = cum[k:] - cum[:-k]

    def grid(self, delays, lags):
        """Return SSE and gain over the (delay, lag) grid, each (len(delays), len(lags))."""
        k, meas = self.k, self.meas
        sse = np.empty((delays.size, lags.size))
        gain = np.empty_like(sse)
        j, jc, dt = self.resp.index(self.t[None, :] - delays[:, None])
        s2 = float(meas @ meas)
        for il, tau in enumerate(lags):
            tau = max(tau, 1e-6)
            cum = self.resp.integral(tau, j, jc, dt, self.resp.at_events(tau))
            model = cum[:, k:] - cum[:, :-k]
            mm = np.einsum('ij,ij->i', model, model)
            ms = model @ meas
            ok = mm > 0.0
            g = np.where(ok, ms / np.where(ok, mm, 1.0), 0.0)
            gain[:, il] = g
            sse[:, il] = s2 - g * ms
        return sse, gain


def _grid(lo, hi, step):
    return np.round(np.arange(lo, hi + 0.5 * step, step), 9)


def _around(x, step, lo=0.0):
    span = 2.0 * step
    return _grid(max(x - span, lo), x + span, FINE_STEP)


def _range(grid, profile, threshold):
    inside = grid[profile <= threshold]
    return float(inside.min()), float(inside.max())


def _steps(u):
    """Count the excursions of a command beyond half its largest |value| (each sign)."""
    if not np.any(u):
        return 0
    label = np.where(np.abs(u) > 0.5 * np.max(np.abs(u)), np.sign(u), 0.0)
    starts = (label != 0.0) & (label != np.concatenate([[0.0], label[:-1]]))
    return int(np.count_nonzero(starts))


def fit(channels):
    """
    Fit one delay for all channels and a lag and gain per channel.

    The transport delay is the same for v and omega (one command message): it is the
    delay that minimises the channels' squared errors, each scaled by its own residual
    variance; each channel's lag and gain are then its best at that delay. A channel
    whose own best delay differs from the shared one by more than its range says so in
    the ranges reported (``delay_range`` is the channel's own).

    Returns (delay s, delay range, [ChannelFit]).
    """
    delays, lags = _grid(*DELAY_GRID), _grid(*LAG_GRID)
    coarse = [c.grid(delays, lags) for c in channels]
    n = channels[0].meas.size
    k = channels[0].k
    scale = [max(float(sse.min()), 1e-30) / max(n - 3, 1) for sse, _ in coarse]
    total = sum(sse.min(axis=1) / sc for (sse, _), sc in zip(coarse, scale))
    i = int(np.argmin(total))
    fd = _around(delays[i], DELAY_GRID[2])
    fine = []
    for c, (sse, _) in zip(channels, coarse):
        fl = _around(lags[int(np.argmin(sse[i]))], LAG_GRID[2])
        fine.append((fl, *c.grid(fd, fl)))
    total_f = sum(fs.min(axis=1) / sc for (_, fs, _), sc in zip(fine, scale))
    a = int(np.argmin(total_f))
    limit = float(total_f[a]) + k  # one standard error, overlapping windows counted once
    d_rng = _range(np.concatenate([delays, fd]), np.concatenate([total, total_f]), limit)
    fits = []
    for c, (sse, gain), (fl, fs, fg), sc in zip(channels, coarse, fine, scale):
        b = int(np.argmin(fs[a]))
        own = np.unravel_index(np.argmin(sse), sse.shape)
        own_limit = float(sse.min()) + k * sc
        row = sse[int(np.argmin(np.abs(delays - fd[a])))]
        var = float(np.sum((c.meas - c.meas.mean()) ** 2))
        fits.append(ChannelFit(
            name=c.name, delay=float(delays[own[0]]), lag=float(fl[b]),
            gain=float(fg[a, b]),
            r2=1.0 - float(fs[a, b]) / var if var > 0.0 else 0.0,
            delay_range=_range(delays, sse.min(axis=1), own_limit),
            lag_range=_range(np.concatenate([lags, fl]), np.concatenate([row, fs[a]]),
                             float(fs[a, b]) + k * sc),
            command_std=float(np.std(c.u)), steps=_steps(c.u),
            at_edge=bool(own[0] == delays.size - 1 or own[1] == lags.size - 1)))
    return float(fd[a]), d_rng, fits


def _reached(t, inc, window):
    """99th percentile of |speed| over windows, and of |change| between them."""
    k = max(1, int(round(window / np.median(np.diff(t)))))
    cum = np.concatenate([[0.0], np.cumsum(inc)])
    speed = (cum[k:] - cum[:-k]) / (t[k:] - t[:-k])
    acc = (speed[k:] - speed[:-k]) / (t[k:] - t[:-k])[:speed.size - k] if speed.size > k \
        else np.zeros(1)
    return float(np.percentile(np.abs(speed), 99)), float(np.percentile(np.abs(acc), 99))


def identify(rec):
    """Identify the command path from a Recording; return an Identification."""
    t_ns, q = _sorted_unique(rec.t_odom, rec.q)
    tc_ns, u = _sorted_unique(rec.t_cmd, rec.u)
    if t_ns.size < 20 or tc_ns.size < 2:
        raise ValueError(f'too little data to identify: {t_ns.size} odometry samples, '
                         f'{tc_ns.size} commands')
    rate, jitter, lost = timing(t_ns)
    t0 = t_ns[0]
    t = (t_ns - t0) * 1e-9
    tc = (tc_ns - t0) * 1e-9
    k = max(1, int(round(WINDOW_S * rate)))
    ds, dth = increments(q)
    delay, delay_range, fits = fit([_Channel(c, tc, u[:, i], t, inc, k) for i, (c, inc) in
                                    enumerate(zip(CHANNELS, (ds, dth)))])
    v_r, a_r = _reached(t, ds, ACCEL_WINDOW_S)
    w_r, al_r = _reached(t, dth, ACCEL_WINDOW_S)
    v_w, _ = _reached(t, ds, WINDOW_S)
    w_w, _ = _reached(t, dth, WINDOW_S)
    ident = Identification(
        rate_hz=float(rate), jitter_s=jitter, lost_share=lost, duration_s=float(t[-1]),
        noise=pose_noise(q), delay=delay, delay_range=delay_range, v=fits[0], omega=fits[1],
        reached={'v': max(v_r, v_w), 'omega': max(w_r, w_w), 'a': a_r, 'alpha': al_r})
    ident.warnings = _warnings(ident, 1.0 / rate)
    return ident


def _warnings(ident, period):
    out = []
    if ident.duration_s < MIN_DURATION:
        out.append(f'only {ident.duration_s:.1f} s of odometry: record {MIN_DURATION:g} s '
                   'or more')
    for c in (ident.v, ident.omega):
        if c.steps < MIN_STEPS:
            out.append(f'{c.name}: the commands changed too little ({c.steps} excursions, '
                       f'need {MIN_STEPS}): the fit cannot tell delay from lag; record '
                       'steps both ways (the identify node does)')
        if c.at_edge:
            out.append(f'{c.name}: the best fit is at the edge of the search (delay '
                       f'{DELAY_GRID[1]:g} s, lag {LAG_GRID[1]:g} s): is this topic the '
                       "robot's command?")
        if c.r2 < MIN_R2:
            share = f'only {100 * c.r2:.0f} %' if c.r2 > 0.0 else 'none'
            out.append(f'{c.name}: the model explains {share} of the motion (a load, '
                       'slip, a disturbance, or a servo that is not first order)')
        if c.lag_range[1] - c.lag_range[0] > max(c.lag, 0.02):
            out.append(f'{c.name}: the lag is uncertain ({c.lag_range[0]:.3f}-'
                       f'{c.lag_range[1]:.3f} s): more steps, or less noise')
    lo, hi = ident.delay_range
    if hi - lo > max(2.0 * period, 0.02):
        out.append(f'the delay is uncertain ({lo:.3f}-{hi:.3f} s): more steps, or less noise')
    for c in (ident.v, ident.omega):
        if not c.delay_range[0] - period <= ident.delay <= c.delay_range[1] + period:
            out.append(f'{c.name} alone fits a delay of {c.delay:.3f} s, not the '
                       f'{ident.delay:.3f} s both channels share: is the command path the '
                       'same for both (one message)?')
    lags = sorted((c.lag, c.name) for c in (ident.v, ident.omega))
    if lags[0][0] <= NO_LAG and lags[1][0] >= SOME_LAG and ident.delay > 2.0 * period:
        out.append(f'{lags[0][1]} fits no lag but {1e3 * ident.delay:.0f} ms of delay while '
                   f'{lags[1][1]} has a {1e3 * lags[1][0]:.0f} ms lag: a servo that is not '
                   "first order (a PI servo's integral looks like delay to this fit); check "
                   'compensation.delay against the latency you know')
    if ident.lost_share > 0.05:
        out.append(f'{100 * ident.lost_share:.0f} % of the odometry samples are missing')
    return out


def untrusted(ident):
    """Return why the fit is not to be used (a channel's R^2 below MIN_TRUST_R2), or ''."""
    bad = [f'{c.name} R^2 {c.r2:.2f}' for c in (ident.v, ident.omega) if c.r2 < MIN_TRUST_R2]
    return (f'the model does not hold ({", ".join(bad)} < {MIN_TRUST_R2}): record steps in v '
            'and omega on a calm robot (the identify node does)') if bad else ''


def summary(ident):
    """Return a few lines a person reads: the figures and the warnings."""
    lines = [f'odometry: {ident.rate_hz:.2f} Hz, jitter {1e3 * ident.jitter_s:.2f} ms, '
             f'{100 * ident.lost_share:.1f} % lost, {ident.duration_s:.1f} s; pose noise '
             f'{1e3 * ident.noise[0]:.2f} mm, {1e3 * ident.noise[1]:.2f} mm, '
             f'{1e3 * ident.noise[2]:.2f} mrad']
    lo, hi = ident.delay_range
    lines.append(f'delay {1e3 * ident.delay:.1f} ms ({1e3 * lo:.0f}-{1e3 * hi:.0f}), shared by '
                 'v and omega')
    for c in (ident.v, ident.omega):
        lines.append(f'{c.name}: lag {1e3 * c.lag:.1f} ms ({1e3 * c.lag_range[0]:.0f}-'
                     f'{1e3 * c.lag_range[1]:.0f}), gain {c.gain:.3f}, fit R^2 {c.r2:.3f}, '
                     f'{c.steps} excursions; alone it fits a delay of {1e3 * c.delay:.0f} ms '
                     f'({1e3 * c.delay_range[0]:.0f}-{1e3 * c.delay_range[1]:.0f})')
    r = ident.reached
    lines.append(f"reached: {r['v']:.3f} m/s, {r['omega']:.3f} rad/s, {r['a']:.2f} m/s^2, "
                 f"{r['alpha']:.2f} rad/s^2")
    lines += [f'WARNING: {w}' for w in ident.warnings]
    return lines
