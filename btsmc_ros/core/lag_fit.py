"""
The command path fitted online: the wheel servos' lag and, optionally, the delay.

The command model (actuation.py) needs the robot's servo time constant, per channel (v,
omega), and its transport delay. A robot nobody measured may be several times slower than
``compensation.lag`` says, or later than ``compensation.delay`` says, and the tracking
loop then closes through a lag it does not model: the learning observer takes the lag for
a disturbance and feeds it forward, which adds about as much lag again (on a 300 ms servo
with the 50 ms default, a heading oscillation of 0.6 rad that never dies out; with 160 ms
of delay against the 20 ms default, a heading limit cycle at the angular-acceleration
limit, 30 mm off a circle). This fit finds both while the robot drives.

It is the output-error fit of identification.py, made recursive. For each candidate
(delay D_i, lag T_j) of a fixed grid (lags log-spaced 0.02-0.5 s plus the configured one;
the configured delay and the longer ones of 0-0.25 s, or the configured delay alone) the
command sent is taken to act D_i after it went out and passes through a first-order lag,
exactly over each piece of held command, giving the distance x_ij it predicts over each
odometry interval. Over windows of ``window`` s, the measured distance along the heading
(or the heading change) y is regressed on x_ij and the window's length (a gain for
calibration error, a rate for a load) by least squares with exponential forgetting
(``memory`` s); the lag with the least residual wins, refined by a parabola in log T.
Window sums telescope, so odometry noise enters only at the window's two ends, and a lost
sample only lengthens one interval (both sides are integrated over the same time).

With too little excitation every candidate explains the motion about equally well; the
fit then keeps what it models (at first the configured values). A lag moves only where the
best candidate's residual is below ``1 - contrast`` times that of the lag modelled now,
and then towards the best at a bounded pace (ln T moves at most ``pace`` per second). The
delay, one for both channels, moves one grid step at a time, at most every
``delay_every`` s, toward the delay that, each delay at its best lags, explains the two
channels together (the product of their residual ratios) by ``delay_contrast`` better
than the delay modelled now, and only upward from the configured one. What is found is
kept when the excitation that showed it has been forgotten: it is a property of the robot,
and going back to a wrong one would bring back the ringing that showed it.
"""

import math

import numpy as np

GRID = np.geomspace(0.02, 0.5, 15)  # s
# Candidate delays (s): a sample or two at 50-100 Hz, then coarser up to 0.25 s.
DELAYS = np.array([0.0, 0.01, 0.02, 0.03, 0.045, 0.06, 0.08, 0.1, 0.125, 0.15, 0.175, 0.2,
                   0.25])
WARMUP = 2.0  # s of data before the fit moves anything (LagFit's warmup)


class LagFit:
    """
    Online fit of the servo time constant of v and of omega, and of the delay.

    Parameters
    ----------
    lag : array_like, shape (2,)
        The configured lags of v and omega (s): the start, and what is kept without
        enough evidence.
    delay : float
        The configured delay (s), likewise.
    fit_lag, fit_delay : bool
        Which of the two to fit (the other is kept as configured). The delay is fitted
        upward only: the configured delay is taken as the least the robot has.
    window : float
        Length of the compared windows (s).
    memory : float
        Time constant of the forgetting (s).
    contrast : float
        Least relative improvement over what is modelled that moves a lag.
    pace : float
        Largest change of ln(lag) per second.
    delay_every : float
        Least time between two steps of the delay (s).
    delay_contrast : float
        Least relative improvement that moves the delay: more than a lag needs, since a
        delay moves the whole prediction (a 300 ms servo under a push beyond its torque,
        which no first-order model explains, showed a 0.15 s delay 25 % better).
    warmup : float
        Seconds of data (after forgetting) before anything moves. Half the memory (5 s,
        reached after 7 s of driving) left a 250 ms PI servo's path to turn its first
        corner on the configured 50 ms, and it still rang when pushed on the last leg.

    """

    def __init__(self, lag, delay=0.0, fit_lag=True, fit_delay=False, window=0.2,
                 memory=10.0, contrast=0.25, pace=1.0, delay_every=0.5, delay_contrast=0.5,
                 warmup=WARMUP):
        self.configured = np.asarray(lag, dtype=float).reshape(2)
        self.configured_delay = float(delay)
        grid = np.concatenate([GRID, self.configured[self.configured > 0.0]])
        self.grid = np.unique(np.round(grid, 6))
        # Only longer than configured: a delay the model lacks sets the loop ringing, one
        # it has too much of costs little; and a lag-free robot is explained by a shorter
        # delay plus the grid's least lag, which moved a right delay down.
        delays = np.concatenate([DELAYS[DELAYS > delay], [delay]]) if fit_delay \
            else np.array([delay])
        self.delays = np.unique(np.round(delays, 6))
        self._delays_ns = np.round(self.delays * 1e9).astype(np.int64)
        self._i_configured = int(np.argmin(np.abs(self.delays - self.configured_delay)))
        self.fit_lag = bool(fit_lag)
        self.window, self.memory = float(window), float(memory)
        self.contrast, self.pace = float(contrast), float(pace)
        self.delay_every = float(delay_every)
        self.delay_contrast = float(delay_contrast)
        self.warmup = float(warmup)
        self.lag = self.configured.copy()
        self.i_delay = self._i_configured
        self.delay = self.configured_delay
        shape = (self.delays.size, 2, 6, self.grid.size)  # xx, xd, dd, xy, dy, yy
        self._acc = np.zeros(shape)
        self._new = np.empty_like(self._acc)
        self.weight = 0.0     # s of data in the sums (after forgetting)
        self.moving = np.zeros(2, dtype=bool)  # per channel: the last move stepped
        self.delay_moving = False              # the delay stepped and is still on its way
        self._delay_target = None              # the delay index it steps toward
        self.restart()

    def restart(self):
        """Start again from rest (nothing in flight, no window): the fit so far is kept."""
        self._x = np.zeros((self.delays.size, 2, self.grid.size))  # candidates' velocity
        self._sent = []    # (send stamp ns, (v, omega)): the commands that may still act
        self._base = np.zeros(2)  # what acts before the first of them, for every delay
        self._since = 0.0  # s since the lags were last moved
        self._since_delay = 0.0  # s since the delay last stepped
        self._new_window()

    def _new_window(self):
        self._ring = []  # (duration, measured (2, 1), predicted (D, 2, K)) per interval
        self._sums = [0.0, np.zeros((2, 1)), np.zeros((self.delays.size, 2, self.grid.size))]

    def reset(self):
        """Forget everything: back to the configured lags and delay."""
        self._acc[:] = 0.0
        self.weight = 0.0
        self.lag = self.configured.copy()
        self.i_delay = self._i_configured
        self.delay = self.configured_delay
        self.moving[:] = False
        self.delay_moving = False
        self._delay_target = None
        self.restart()

    def sent(self, t_ns, u):
        """Record a command that went out at t_ns (int ns): it acts each delay later."""
        self._sent.append((int(t_ns), np.array([float(u[0]), float(u[1])])))

    def hold(self, u):
        """Everything in flight overwritten by u, acting now (a stop), for every delay."""
        self._sent = []
        self._base = np.array([float(u[0]), float(u[1])])

    def _pieces(self, t0_ns, t1_ns):
        """
        Yield, per piece, (duration s (D,), command (D, 2), valid (D,)) over [t0, t1].

        For delay D_i the command acting at t is the last one sent at or before t - D_i;
        every delay's interval is cut where its commands start acting.
        """
        sent, d = self._sent, self._delays_ns
        # Drop what no delay can still need: superseded before t0 for the longest delay.
        keep = t0_ns - int(d[-1])
        while len(sent) > 1 and sent[1][0] <= keep:
            self._base = sent.pop(0)[1]
        if sent and sent[0][0] <= keep:
            self._base = sent.pop(0)[1]
        if not sent:
            yield (np.full(d.size, (t1_ns - t0_ns) * 1e-9),
                   np.broadcast_to(self._base, (d.size, 2)), np.ones(d.size, dtype=bool))
            return
        stamps = np.array([s for s, _ in sent], dtype=np.int64)
        cmds = np.vstack([self._base] + [u for _, u in sent])  # index j + 1: sent[j]
        c0 = np.searchsorted(stamps, t0_ns - d, side='right')  # acting by t0
        c1 = np.searchsorted(stamps, t1_ns - d, side='right')  # acting by t1
        n = c1 - c0 + 1
        last = stamps.size - 1
        start = np.full(d.size, t0_ns, dtype=np.int64)
        for k in range(int(n.max())):
            j = c0 + k  # the command starting this piece's end, if any
            inner = j < c1
            end = np.where(inner, stamps[np.minimum(j, last)] + d, t1_ns)
            valid = (k < n) & (end > start)
            yield (end - start) * 1e-9, cmds[np.minimum(j, last + 1)], valid
            start = np.where(k < n, end, start)

    def update(self, t0_ns, t1_ns, measured):
        """
        Take the odometry interval [t0, t1] (int ns); return the lags (v, omega) now, s.

        ``measured`` (2,) is the distance along the heading (m) and the heading change
        (rad) the odometry shows over it, or None when the interval is not to be compared
        (a pose jump): the window starts again. The delay to model is ``self.delay``.
        """
        grid = self.grid
        pred = np.zeros_like(self._x)
        total = 0.0
        if t1_ns > t0_ns:
            for dt, u, valid in self._pieces(t0_ns, t1_ns):
                if not valid.any():
                    continue
                dtc = dt[:, None, None]
                a = np.exp(-dtc / grid)
                g = grid * (1.0 - a)
                uc = u[:, :, None]
                dx = self._x - uc
                ok = valid[:, None, None]
                pred = np.where(ok, pred + (uc * dtc + dx * g), pred)
                self._x = np.where(ok, uc + dx * a, self._x)
                if valid[self.i_delay]:
                    total += float(dt[self.i_delay])
        if measured is None or total <= 0.0:
            self._new_window()
            return self.lag
        y = np.asarray(measured, dtype=float).reshape(2, 1)
        sums = self._sums
        self._ring.append((total, y, pred))
        sums[0] += total
        sums[1] = sums[1] + y
        sums[2] = sums[2] + pred
        while len(self._ring) > 1 and sums[0] - self._ring[0][0] >= self.window:
            old = self._ring.pop(0)
            sums[0] -= old[0]
            sums[1] = sums[1] - old[1]
            sums[2] = sums[2] - old[2]
        if sums[0] < self.window:
            return self.lag
        d, y, x = sums
        keep = math.exp(-total / self.memory)
        self.weight = self.weight * keep + total
        new = self._new
        np.multiply(x, x, out=new[:, :, 0])
        np.multiply(x, d, out=new[:, :, 1])
        new[:, :, 2] = d * d
        np.multiply(x, y, out=new[:, :, 3])
        new[:, :, 4] = d * y
        new[:, :, 5] = y * y
        self._acc *= keep
        self._acc += new
        self._since += total
        self._since_delay += total
        # Moved every 0.1 s: the residuals change slowly (a 10 s memory).
        if self.weight >= self.warmup and self._since >= 0.1:
            self._follow(self._since)
            self._since = 0.0
        return self.lag

    def residuals(self):
        """Return the least-squares residual of each candidate, shape (delays, 2, lags)."""
        xx, xd, dd, xy, dy, yy = np.moveaxis(self._acc, 2, 0)
        det = xx * dd - xd * xd
        ok = det > 1e-12 * np.maximum(xx * dd, 1e-300)
        safe = np.where(ok, det, 1.0)
        g = np.where(ok, (xy * dd - dy * xd) / safe, 0.0)
        b = np.where(ok, (dy * xx - xy * xd) / safe, 0.0)
        return np.where(ok, yy - g * xy - b * dy, yy)

    def _follow(self, dt):
        res = self.residuals()
        logs = np.log(self.grid)
        if self.delays.size > 1:
            self._follow_delay(res)
        for c in range(2):
            r = res[self.i_delay, c]
            j = int(np.argmin(r))
            now = math.log(max(self.lag[c], self.grid[0]))
            # The residual at the lag modelled now, interpolated in ln T on the grid.
            r_now = float(np.interp(now, logs, r))
            self.moving[c] = False
            if not self.fit_lag or not r[j] < (1.0 - self.contrast) * r_now:
                continue  # no clear evidence: keep what is modelled (a robot's property)
            target = self.grid[j]
            if 0 < j < r.size - 1:
                # Parabola through the three around the least, in ln T.
                x0, x1, x2 = logs[j - 1:j + 2]
                y0, y1, y2 = r[j - 1:j + 2]
                den = (x0 - x1) * (x0 - x2) * (x1 - x2)
                a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
                bq = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
                if a > 0.0:
                    target = math.exp(min(max(-bq / (2.0 * a), x0), x2))
            step = float(np.clip(math.log(target) - now, -self.pace * dt, self.pace * dt))
            self.moving[c] = abs(step) > 1e-3  # more than 0.1 %: not yet where it goes
            self.lag[c] = math.exp(now + step)

    def _follow_delay(self, res):
        """
        Step the delay toward the one whose best lags explain both channels best.

        Each delay is taken at its own best lags (the lags modelled now were fitted for
        the delay modelled now, and would favour it), and the two channels are compared
        by the product of their residual ratios: the likelihood ratio of the two fits
        with a noise level of their own per channel, so that a channel the motion does
        not excite (v on a circle) neither helps nor blocks the other.
        """
        if self._since_delay < self.delay_every:
            return
        i = self.i_delay
        best = res.min(axis=2)  # (delays, 2)
        self.delay_moving = False  # until a step: settled, or no clear evidence
        if not np.all(best[i] > 0.0):
            return
        score = (best / best[i]).prod(axis=1)
        j = int(np.argmin(score))
        if j != i and score[j] < 1.0 - self.delay_contrast:
            self._delay_target = j
        if self._delay_target is None or self._delay_target == i:
            self._delay_target = None
            return
        self.i_delay = i + (1 if self._delay_target > i else -1)
        self.delay = float(self.delays[self.i_delay])
        self._since_delay = 0.0
        self.delay_moving = True
