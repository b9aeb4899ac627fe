"""
The wheel servos' lag, fitted online from the commands sent and the odometry.

The command model (actuation.py) needs the robot's servo time constant, per channel (v,
omega). A robot nobody measured may be several times slower than ``compensation.lag``
says, and the tracking loop then closes through a lag it does not model: the learning
observer takes the lag for a disturbance and feeds it forward, which adds about as much
lag again (on a 300 ms servo with the 50 ms default, a heading oscillation of 0.6 rad
that never dies out). This fit finds the lag while the robot drives.

It is the output-error fit of identification.py, made recursive. For each candidate lag
T_j of a fixed grid (log-spaced, 0.02-0.5 s, plus the configured lag) the command that
acted (after the model's delay) is passed through a first-order lag, exactly over each
piece of held command, giving the distance x_j it predicts over each odometry interval.
Over windows of ``window`` s, the measured distance along the heading (or the heading
change) y is regressed on x_j and the window's length (a gain for calibration error, a
rate for a load) by least squares with exponential forgetting (``memory`` s); the lag
with the least residual wins, refined by a parabola in log T. Window sums telescope, so
odometry noise enters only at the window's two ends, and a lost sample only lengthens
one interval (both sides are integrated over the same time).

With too little excitation every candidate explains the motion about equally well; the
fit then keeps the lag it models (at first the configured one). It moves only where the
best candidate's residual is below ``1 - contrast`` times that of the lag modelled now,
and then towards the best at a bounded pace (ln T moves at most ``pace`` per second).
A lag once found is kept when the excitation that showed it has been forgotten: it is a
property of the robot, and going back to a wrong one would bring back the ringing that
showed it.
"""

import math

import numpy as np

GRID = np.geomspace(0.02, 0.5, 15)  # s


class LagFit:
    """
    Online fit of the servo time constant of v and of omega.

    Parameters
    ----------
    lag : array_like, shape (2,)
        The configured lags of v and omega (s): the start, and what is kept without
        enough evidence.
    window : float
        Length of the compared windows (s).
    memory : float
        Time constant of the forgetting (s).
    contrast : float
        Least relative improvement over the configured lag that moves the estimate.
    pace : float
        Largest change of ln(lag) per second.

    """

    def __init__(self, lag, window=0.2, memory=10.0, contrast=0.25, pace=1.0):
        self.configured = np.asarray(lag, dtype=float).reshape(2)
        grid = np.concatenate([GRID, self.configured[self.configured > 0.0]])
        self.grid = np.unique(np.round(grid, 6))
        self.window, self.memory = float(window), float(memory)
        self.contrast, self.pace = float(contrast), float(pace)
        self.lag = self.configured.copy()
        self._acc = np.zeros((2, 6, self.grid.size))  # xx, xd, dd, xy, dy, yy per lag
        self._new = np.empty_like(self._acc)
        self._decays = {}  # interval (ns) -> (e^(-dt/T), T (1 - e^(-dt/T))) on the grid
        self.weight = 0.0     # s of data in the sums (after forgetting)
        self.moving = np.zeros(2, dtype=bool)  # per channel: the last move stepped
        self.restart()

    def restart(self):
        """Start again from rest (nothing in flight, no window): the fit so far is kept."""
        self._x = np.zeros((2, self.grid.size))  # each candidate's velocity now
        self._since = 0.0  # s since the lags were last moved
        self._new_window()

    def _new_window(self):
        self._ring = []  # (duration, measured (2, 1), predicted (2, K)) per interval
        self._sums = [0.0, np.zeros((2, 1)), np.zeros((2, self.grid.size))]

    def reset(self):
        """Forget everything: back to the configured lags."""
        self._acc[:] = 0.0
        self.weight = 0.0
        self.lag = self.configured.copy()
        self.moving[:] = False
        self.restart()

    def update(self, pieces, measured):
        """
        Take one odometry interval; return the lags (v, omega) to model now, s.

        ``pieces`` is [(duration s, (v, omega) acting), ...] over the interval, as the
        command model integrated it; ``measured`` (2,) the distance along the heading (m)
        and the heading change (rad) the odometry shows over it, or None when the
        interval is not to be compared (a pose jump): the window starts again.
        """
        grid = self.grid
        pred = np.zeros((2, grid.size))
        total = 0.0
        for dt, u in pieces:
            if dt <= 0.0:
                continue
            u = np.asarray(u, dtype=float)[:, None]
            a, g = self._decay(dt)
            dx = self._x - u
            pred += u * dt + dx * g
            self._x = u + dx * a
            total += dt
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
        np.multiply(x, x, out=new[:, 0])
        np.multiply(x, d, out=new[:, 1])
        new[:, 2] = d * d
        np.multiply(x, y, out=new[:, 3])
        new[:, 4] = d * y
        new[:, 5] = y * y
        self._acc *= keep
        self._acc += new
        self._since += total
        # Moved every 0.1 s: the residuals change slowly (a 10 s memory).
        if self.weight >= 0.5 * self.memory and self._since >= 0.1:
            self._follow(self._since)
            self._since = 0.0
        return self.lag

    def _decay(self, dt):
        key = int(round(dt * 1e9))
        got = self._decays.get(key)
        if got is None:
            a = np.exp(-dt / self.grid)
            got = (a, self.grid * (1.0 - a))
            if len(self._decays) < 64:  # the few intervals a steady rate gives
                self._decays[key] = got
        return got

    def residuals(self):
        """Return the least-squares residual of each candidate lag, shape (2, K)."""
        xx, xd, dd, xy, dy, yy = self._acc.transpose(1, 0, 2)
        det = xx * dd - xd * xd
        ok = det > 1e-12 * np.maximum(xx * dd, 1e-300)
        safe = np.where(ok, det, 1.0)
        g = np.where(ok, (xy * dd - dy * xd) / safe, 0.0)
        b = np.where(ok, (dy * xx - xy * xd) / safe, 0.0)
        return np.where(ok, yy - g * xy - b * dy, yy)

    def _follow(self, dt):
        res = self.residuals()
        logs = np.log(self.grid)
        for c in range(2):
            r = res[c]
            j = int(np.argmin(r))
            now = math.log(max(self.lag[c], self.grid[0]))
            # The residual at the lag modelled now, interpolated in ln T on the grid.
            r_now = float(np.interp(now, logs, r))
            self.moving[c] = False
            if not r[j] < (1.0 - self.contrast) * r_now:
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
