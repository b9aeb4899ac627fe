"""
A time-parameterised reference along a path of waypoints, within a robot's limits.

The polyline through the waypoints gets its corners rounded by circular arcs (radius
``corner_radius``, smaller where the segments are short), so the heading the robot must
follow is continuous. The speed along it is the largest that keeps
|v| <= speed, v^2 |kappa| <= lateral_accel (slower in turns) and |dv/dt| <= accel, starting
at ``start_speed`` and ending at rest on the last waypoint. ``sample(t)`` then gives
position, velocity and acceleration like every other reference; after ``duration`` the
reference rests at the goal.

Plain numpy; the geometry is sampled every ``ds`` metres.
"""

import math

import numpy as np

from .references import Reference


def _clean(points):
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(pts)):
        raise ValueError('path waypoints must be finite')
    keep = [0] if len(pts) else []
    for i in range(1, len(pts)):
        if np.hypot(*(pts[i] - pts[keep[-1]])) > 1e-6:
            keep.append(i)
    return pts[keep]


def rounded_polyline(points, corner_radius, ds):
    """Return points (M, 2) every ds (m) along the polyline with arcs at its corners."""
    pts = _clean(points)
    if len(pts) < 2:
        return pts
    pieces = [pts[0]]
    start = pts[0]
    for i in range(1, len(pts) - 1):
        a, b, c = pts[i - 1], pts[i], pts[i + 1]
        d1 = (b - a) / np.hypot(*(b - a))
        d2 = (c - b) / np.hypot(*(c - b))
        turn = math.atan2(d1[0] * d2[1] - d1[1] * d2[0], float(d1 @ d2))
        if abs(turn) < 1e-6:
            continue
        half = abs(turn) / 2.0
        room = 0.5 * min(np.hypot(*(b - a)), np.hypot(*(c - b)))
        tangent = min(corner_radius * math.tan(half), room)
        r = tangent / math.tan(half) if half < math.pi / 2 - 1e-9 else 0.0
        p_in, p_out = b - tangent * d1, b + tangent * d2
        pieces.append(_line(start, p_in, ds))
        if r > 1e-9:
            normal = np.array([-d1[1], d1[0]]) * math.copysign(1.0, turn)
            center = p_in + r * normal
            a0 = math.atan2(*(p_in - center)[::-1])
            n = max(2, int(math.ceil(r * abs(turn) / ds)) + 1)
            ang = a0 + np.linspace(0.0, turn, n)
            pieces.append(center + r * np.column_stack([np.cos(ang), np.sin(ang)]))
        start = p_out
    pieces.append(_line(start, pts[-1], ds))
    out = np.vstack(pieces)
    step = np.hypot(*np.diff(out, axis=0).T)
    return out[np.concatenate([[True], step > 1e-9])]


def _line(a, b, ds):
    n = max(2, int(math.ceil(np.hypot(*(b - a)) / ds)) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


class PathReference(Reference):
    """
    Follow waypoints at a speed profile within the limits, then rest at the last one.

    Parameters
    ----------
    waypoints : array_like, shape (N, 2)
        Positions (m) in the odom frame; the first is where the reference starts.
    speed : float
        Cruise speed (m/s, > 0).
    accel : float
        Longitudinal acceleration and deceleration limit (m/s^2, > 0).
    lateral_accel : float
        Lateral acceleration limit v^2 kappa (m/s^2, > 0).
    corner_radius : float
        Radius of the arcs that round the corners (m, >= 0).
    start_speed : float
        Speed at the first waypoint (m/s), e.g. the robot's when a new path replaces the old.
    goal_heading : float or None
        Heading (rad) to turn to in place at the goal; None: any heading.
    t0 : float
        Time the path starts (s).
    ds : float
        Geometry sampling step (m).

    """

    def __init__(self, waypoints, speed=0.3, accel=0.5, lateral_accel=0.5, corner_radius=0.3,
                 start_speed=0.0, goal_heading=None, t0=0.0, ds=0.01):
        super().__init__(t0)
        self.goal_heading = None if goal_heading is None else float(goal_heading)
        for name, v in (('speed', speed), ('accel', accel), ('lateral_accel', lateral_accel)):
            if not v > 0.0:
                raise ValueError(f'path {name} must be > 0, got {v}')
        pts = rounded_polyline(waypoints, max(0.0, float(corner_radius)), float(ds))
        self.empty = len(pts) == 0  # no path (yet): the loop holds the robot at rest
        if self.empty:
            pts = np.zeros((1, 2))
        self.points = pts
        self.goal = None if self.empty else pts[-1].copy()
        self.length = 0.0
        self.start_heading = None  # no first segment: nothing to turn to
        if len(pts) == 1:
            self.s = np.zeros(1)
            self.v = np.zeros(1)
            self.times = np.zeros(1)
            self.tangent = np.zeros((1, 2))
            self.kappa = np.zeros(1)
            self.duration = 0.0
            return
        seg = np.diff(pts, axis=0)
        step = np.hypot(*seg.T)
        self.s = np.concatenate([[0.0], np.cumsum(step)])
        tan_seg = seg / step[:, None]
        heading = np.unwrap(np.arctan2(tan_seg[:, 1], tan_seg[:, 0]))
        # Curvature at the points: heading change over the mean of the adjacent steps.
        kappa = np.zeros(len(pts))
        kappa[1:-1] = np.diff(heading) / (0.5 * (step[1:] + step[:-1]))
        self.kappa = kappa
        # Tangent at each point: the mean of its two segments' directions (ends: their own).
        mid = tan_seg[:-1] + tan_seg[1:]
        mid = mid / np.maximum(np.hypot(*mid.T), 1e-12)[:, None]
        self.tangent = np.vstack([tan_seg[:1], mid, tan_seg[-1:]])
        # The speed limit of a point takes the largest curvature around it: where an arc
        # meets a line the sampled curvature is half the arc's.
        k_abs = np.abs(kappa)
        k_lim = np.maximum.reduce([k_abs, np.roll(k_abs, 1), np.roll(k_abs, -1),
                                   np.roll(k_abs, 2), np.roll(k_abs, -2)])
        vmax = np.minimum(speed, np.sqrt(lateral_accel / np.maximum(k_lim, 1e-12)))
        v = vmax.copy()
        v[0] = min(max(0.0, float(start_speed)), v[0])
        for i in range(1, len(v)):
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * accel * step[i - 1]))
        v[-1] = 0.0
        for i in range(len(v) - 2, -1, -1):
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * accel * step[i]))
        self.v = v
        dt = 2.0 * step / np.maximum(v[1:] + v[:-1], 1e-9)
        self.times = np.concatenate([[0.0], np.cumsum(dt)])
        self.duration = float(self.times[-1])
        self.length = float(self.s[-1])
        self.start_heading = math.atan2(self.tangent[0][1], self.tangent[0][0])
        self.end_heading = math.atan2(self.tangent[-1][1], self.tangent[-1][0])

    def _eval(self, t):
        if t >= self.duration or len(self.points) == 1:
            return tuple(self.points[-1]), (0.0, 0.0), (0.0, 0.0)
        t = max(0.0, t)
        i = int(np.searchsorted(self.times, t, side='right')) - 1
        i = min(max(i, 0), len(self.times) - 2)
        span = self.times[i + 1] - self.times[i]
        tau = t - self.times[i]
        u = tau / span if span > 0 else 0.0
        v0, v1 = self.v[i], self.v[i + 1]
        dvdt = (v1 - v0) / span if span > 0 else 0.0
        v = v0 + dvdt * tau
        # The distance the speed gives (constant acceleration over the segment), not a
        # share of the segment linear in time: from rest a 1 cm segment takes 0.14 s, and
        # a position that ran ahead of its velocity let the law chase a jump.
        if span > 0 and v0 + v1 > 1e-9:
            along = (v0 * tau + 0.5 * dvdt * tau * tau) * 2.0 / ((v0 + v1) * span)
        else:
            along = u
        pos = self.points[i] + along * (self.points[i + 1] - self.points[i])
        # The direction turns smoothly between points, so the velocity has no steps.
        tang = (1.0 - u) * self.tangent[i] + u * self.tangent[i + 1]
        tang = tang / max(np.hypot(*tang), 1e-12)
        normal = np.array([-tang[1], tang[0]])
        k = self.kappa[i] + u * (self.kappa[i + 1] - self.kappa[i])
        return tuple(pos), tuple(v * tang), tuple(dvdt * tang + v * v * k * normal)

    def progress(self, t):
        """Return (distance along the path, distance to go) in m at time t (s)."""
        if len(self.points) == 1:
            return 0.0, 0.0
        t = min(max(0.0, t - self.t0), self.duration)
        along = float(np.interp(t, self.times, self.s))
        return along, self.length - along

    def cross_track(self, p):
        """Return the distance (m) from position p (2,) to the path's points."""
        return float(np.min(np.hypot(*(self.points - np.asarray(p)[None, :2]).T)))


class TimedPathReference(Reference):
    """
    Pass through poses at given times: a trajectory, not only a path.

    A cubic Hermite curve through the positions, with the velocity at each interior pose
    from its neighbours (Catmull-Rom), ``start_velocity`` at the first and rest at the
    last, so position and velocity are continuous. After the last time it rests at the
    last pose. The times are taken as given: a trajectory the robot cannot follow within
    its limits is followed as closely as the limits let it.

    Parameters
    ----------
    times : array_like, shape (N,)
        Strictly increasing times (s), the first 0 (where the reference starts).
    waypoints : array_like, shape (N, 2)
        Positions (m) in the odom frame.
    start_velocity : array_like, shape (2,)
        Velocity (m/s) at the first pose, e.g. the robot's.
    goal_heading : float or None
        Heading (rad) to turn to in place at the goal; None: any heading.
    t0 : float
        Time the trajectory starts (s).

    """

    empty = False

    def __init__(self, times, waypoints, start_velocity=(0.0, 0.0), goal_heading=None,
                 t0=0.0):
        super().__init__(t0)
        ts = np.asarray(times, dtype=float)
        pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        if len(ts) != len(pts) or len(ts) < 2 or not np.all(np.diff(ts) > 0.0) or \
                not (np.all(np.isfinite(ts)) and np.all(np.isfinite(pts))):
            raise ValueError('a timed path needs two or more finite poses at strictly '
                             'increasing times')
        self.knot_t, self.knot_p = ts - ts[0], pts
        m = np.zeros_like(pts)
        m[0] = np.asarray(start_velocity, dtype=float)
        m[1:-1] = (pts[2:] - pts[:-2]) / (ts[2:] - ts[:-2])[:, None]
        self.knot_v = m
        self.goal = pts[-1].copy()
        self.goal_heading = None if goal_heading is None else float(goal_heading)
        self.duration = float(self.knot_t[-1])
        # Dense samples for the progress and the cross-track error.
        tt = np.linspace(0.0, self.duration, max(2, int(self.duration / 0.01) + 1))
        self.points = np.array([self._eval(t)[0] for t in tt])
        self.times = tt
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.points, axis=0).T))])
        self.length = float(self.s[-1])
        # The last pose is at rest: its direction is the curve's last chord.
        last = self.points[-1] - self.points[-2]
        if np.hypot(*last) > 0.0:
            self.end_heading = math.atan2(last[1], last[0])

    def _eval(self, t):
        if t >= self.duration:
            return tuple(self.knot_p[-1]), (0.0, 0.0), (0.0, 0.0)
        t = max(0.0, t)
        i = min(int(np.searchsorted(self.knot_t, t, side='right')) - 1, len(self.knot_t) - 2)
        h = self.knot_t[i + 1] - self.knot_t[i]
        u = (t - self.knot_t[i]) / h
        p0, p1 = self.knot_p[i], self.knot_p[i + 1]
        m0, m1 = h * self.knot_v[i], h * self.knot_v[i + 1]
        pos = ((2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * m0
               + (-2 * u**3 + 3 * u**2) * p1 + (u**3 - u**2) * m1)
        vel = ((6 * u**2 - 6 * u) * p0 + (3 * u**2 - 4 * u + 1) * m0
               + (-6 * u**2 + 6 * u) * p1 + (3 * u**2 - 2 * u) * m1) / h
        acc = ((12 * u - 6) * p0 + (6 * u - 4) * m0 + (-12 * u + 6) * p1
               + (6 * u - 2) * m1) / (h * h)
        return tuple(pos), tuple(vel), tuple(acc)

    progress = PathReference.progress
    cross_track = PathReference.cross_track


def load_waypoints(path):
    """
    Read waypoints from a YAML file (a list of [x, y], or {waypoints: [...]}) or a CSV of x, y.

    Raises ValueError naming the file and the problem.
    """
    import yaml
    text = open(path).read()
    try:
        if str(path).endswith('.csv'):
            rows = [ln.split(',') for ln in text.splitlines() if ln.strip()
                    and not ln.lstrip().startswith('#')]
            if rows and not _is_number(rows[0][0]):
                rows = rows[1:]  # a header line
            pts = [[float(r[0]), float(r[1])] for r in rows]
        else:
            doc = yaml.safe_load(text)
            if isinstance(doc, dict):
                doc = doc.get('waypoints')
            pts = [[float(p[0]), float(p[1])] for p in doc]
    except (ValueError, TypeError, IndexError, yaml.YAMLError) as exc:
        raise ValueError(f'{path}: not a list of x, y waypoints ({exc})') from None
    if not pts:
        raise ValueError(f'{path}: no waypoints')
    return np.array(pts)


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False
