"""
Offline closed-loop simulation: a simulated robot and the tracking loop.

Per control sample k at t_k = k tau:
    measure q_k (plus noise) -> loop.step(t_k, q_k) (observer, prediction, law, limits)
    -> the robot receives u_k (and applies it after its own delay) over tau.
This is the order the ROS node set runs in lockstep, so both give the same figures.
The robot is integrated at sim.max_step; robot.model picks the paper's unicycle or the
wheel-level differential drive (robots.py).
"""

from dataclasses import dataclass, field

import numpy as np

from . import factory
from .metrics import compute_metrics
from .model import wrap_angle
from .run_settings import RunSettings
from .tracking import Step

DIVERGED_ERROR = 1e3  # m or rad: a run past this is reported as diverged and stopped


@dataclass
class SimResult:
    """Time series (length N) of one closed-loop run, and its event counts."""

    t: np.ndarray
    q: np.ndarray          # (N, 3) true state
    q_meas: np.ndarray     # (N, 3) measured (odometry) state
    ref: np.ndarray        # (N, 2) desired position
    theta_d: np.ndarray    # (N,) controller's desired heading
    path_heading: np.ndarray  # (N,) atan2(yd_dot, xd_dot)
    f: np.ndarray          # (N, 3) true disturbance
    f_hat: np.ndarray      # (N, 3) estimate
    v: np.ndarray
    omega: np.ndarray
    K: np.ndarray          # (N, 3) gains
    phase: np.ndarray      # (N, 3) 0 reaching, 1 barrier
    diverged: bool = False
    gain_caps: int = 0
    barrier_exits: int = 0
    clips: int = 0
    params: dict = field(default_factory=dict)
    limited: np.ndarray = None  # (N,) bool, the command was limited
    health: np.ndarray = None   # (N,) level 0 OK, 1 WARN, 2 ERROR (the loop status)
    ref_time: np.ndarray = None  # (N,) the reference's own time (progress control; else t)
    ref_rate: np.ndarray = None  # (N,) its rate (1 on the clock)
    settings: RunSettings = None
    releases: int = 0  # times progress control let the reference go (progress.release)

    @property
    def errors(self):
        """Return x - x_d, y - y_d, wrap(theta - theta_d) per sample, shape (N, 3)."""
        th = wrap_angle(self.q[:, 2] - self.theta_d)
        return np.column_stack([self.q[:, 0] - self.ref[:, 0], self.q[:, 1] - self.ref[:, 1],
                                th])

    @property
    def path_errors(self):
        """Return the tracking errors against the path heading, shape (N, 3) (Kanayama)."""
        th = wrap_angle(self.q[:, 2] - self.path_heading)
        return np.column_stack([self.q[:, 0] - self.ref[:, 0], self.q[:, 1] - self.ref[:, 1],
                                th])

    def contour_error(self, mask=None, resolution=0.002, margin=5.0):
        """
        Return the distance of the true pose from the reference's curve, m.

        For the samples in ``mask`` (bool (N,); None: all). The curve is the reference
        sampled every ``resolution`` s of its own time, from ``margin`` s before the
        reference time of the first of them to as far after the last: what matters when
        the trajectory is followed late, on purpose (progress control).
        """
        mask = np.ones(self.t.size, dtype=bool) if mask is None else np.asarray(mask)
        q = self.q[mask, :2]
        if not q.shape[0]:
            return np.zeros(0)
        ref = factory.make_reference(self.params)
        s = self.ref_time[mask]
        times = np.arange(max(0.0, float(s.min()) - margin), float(s.max()) + margin,
                          resolution)
        curve = np.array([ref.sample(x).pos for x in times])
        out = np.empty(q.shape[0])
        for i in range(0, q.shape[0], 256):
            p = q[i:i + 256]
            d = np.hypot(p[:, None, 0] - curve[None, :, 0], p[:, None, 1] - curve[None, :, 1])
            out[i:i + 256] = d.min(axis=1)
        return out

    @property
    def position_error(self):
        """Return |p - p_d| of the true pose against the reference at the same time (N,)."""
        return np.hypot(self.q[:, 0] - self.ref[:, 0], self.q[:, 1] - self.ref[:, 1])

    def metrics(self, onset=None, eps=None):
        """Section-6 metrics of this run, plus the event counts and divergence flag."""
        cfg = self.settings
        onset = cfg.onset if onset is None else onset
        eps = cfg.eps if eps is None else eps
        e = self.path_errors if cfg.path_errors else self.errors
        end = cfg.duration
        m = compute_metrics(self.t, e, self.v, self.omega, self.f, self.f_hat, onset=onset,
                            eps=eps, f_window=(onset + 1.0, end), end=end)
        m.update(gain_caps=self.gain_caps, barrier_exits=self.barrier_exits,
                 velocity_clips=self.clips, diverged=self.diverged,
                 diverged_at_s=float(self.t[-1]) if self.diverged else None)
        return m


def measured(q, rng, noise_std):
    """Return the odometry pose q plus white noise (none drawn when zero)."""
    if not np.any(noise_std > 0.0):
        return q
    qm = q + rng.normal(0.0, noise_std)
    qm[2] = wrap_angle(qm[2])
    return qm


def simulate(params, progress=None, robot=None):
    """
    Run the scenario described by the flat parameter dict ``params`` (params.py).

    ``robot`` replaces the simulated robot ``params`` describe with another plant of the
    same interface (``q``, ``disturbance.values(ts)``, ``step(t, u, dt)``; robots.py), for
    example one in a physics engine (bench/mujoco_robot.py).

    Returns a SimResult; a diverging run stops early with ``diverged=True`` and keeps
    its samples up to that point. The reference recorded per sample is the one at the
    sample's own time (what the robot is judged against), not the predicted one.
    """
    cfg = factory.make_run_settings(params)
    p = factory.at_rate(params, cfg.rate)  # the loop runs at the odometry rate
    tau = 1.0 / cfg.rate
    n = int(round(cfg.duration * cfg.rate)) + 1
    robot = factory.make_robot(p) if robot is None else robot
    loop = factory.make_tracking_loop(p)
    odometer = factory.make_odometer(p, robot)
    noise_std = np.asarray(cfg.noise_std, dtype=float)
    rng = np.random.default_rng(cfg.seed)
    ts = np.arange(n) * tau
    f_all = robot.disturbance.values(ts)

    cols = {k: np.zeros((n, 3)) for k in ('q', 'q_meas', 'f_hat', 'K', 'phase')}
    refp = np.zeros((n, 2))
    theta_d, heading, v_arr, w_arr = (np.zeros(n) for _ in range(4))
    limited = np.zeros(n, dtype=bool)
    health = np.zeros(n, dtype=np.int8)
    ref_time, ref_rate = np.zeros(n), np.ones(n)
    q = robot.q.copy()
    diverged = False
    k = 0
    link = factory.make_odometry_link(p, np.random.default_rng([cfg.seed, 1]))
    u = (0.0, 0.0)  # the command the robot holds
    st = None
    f_hat = np.zeros(3)
    for k in range(n):
        t = ts[k]
        now = int(round(t * 1e9))
        qm = measured(odometer(), rng, noise_std)
        if link.active:
            link.send(now, qm)
            arrivals = link.deliver(now)
        else:
            arrivals = [(now, qm)]
        stepped = None
        for stamp, qa in arrivals:
            a = loop.arrive(stamp, qa, now_ns=now)
            if a.action == 'refuse':
                stepped = Step(0.0, 0.0, a.why)
            elif a.action == 'step':
                stepped = loop.step_ns(stamp, qa)
            # 'drop': the last command stands; 'same': answered as before
        if stepped is not None:
            st = stepped
            u = (st.v, st.omega)
            f_hat = st.f_hat if st.f_hat is not None else f_hat
        elif loop.overdue(now) is not None:
            u = (0.0, 0.0)
        else:
            coasted = loop.tick(now)  # a sample overdue: the law on the prediction
            if coasted is not None:
                st = coasted[1]
                u = (st.v, st.omega)
        out = st.out if st is not None else None
        # On the loop's time base: a path's time starts once the robot faces it.
        r = loop.ref.sample(t - (loop.origin or 0.0))
        cols['q'][k], cols['q_meas'][k], cols['f_hat'][k] = q, qm, f_hat
        refp[k], heading[k] = r.pos, r.heading
        v_arr[k], w_arr[k] = u
        if out is not None:
            cols['K'][k], cols['phase'][k], theta_d[k] = out.K, out.phase, out.theta_d
            limited[k] = out.clipped
        health[k] = loop.status()[0]  # what /diagnostics says
        if loop.progress is not None:
            ref_time[k], ref_rate[k] = loop.progress.s, loop.progress.r
        else:
            ref_time[k] = t - (loop.origin or 0.0)
        if (stepped is not None and not st.ok) or np.any(
                np.abs(q[:2] - r.pos) > DIVERGED_ERROR):
            diverged = True
            break
        q = robot.step(t, u, tau)
        if progress is not None and k % 1000 == 0:
            progress(k / n)
    m = k + 1
    ctl = loop.ctl
    return SimResult(ts[:m], cols['q'][:m], cols['q_meas'][:m], refp[:m], theta_d[:m],
                     heading[:m], f_all[:m], cols['f_hat'][:m], v_arr[:m], w_arr[:m],
                     cols['K'][:m], cols['phase'][:m], diverged, ctl.gain_caps,
                     ctl.barrier_exits, ctl.clips, dict(p), limited[:m], health[:m],
                     ref_time[:m], ref_rate[:m], cfg,
                     0 if loop.progress is None else loop.progress.releases)


def simulate_excitation(params, excitation, robot=None):
    """
    Drive the simulated robot open loop with an excitation (excitation.py); no controller.

    The robot, its delay, the odometry rate and noise come from ``params`` as in
    simulate() (``robot``: a plant to drive instead, as there); each sample's command is
    the excitation's through the limits, sent at that sample's stamp (as the identify node
    sends it). Runs for the excitation and one second at rest after it. Returns an
    identification.Recording.
    """
    from .identification import Recording
    cfg = factory.make_run_settings(params)
    tau = 1.0 / cfg.rate
    n = int(round((excitation.duration + 1.0) / tau)) + 1
    robot = factory.make_robot(params) if robot is None else robot
    limits = factory.make_limits(params)
    odometer = factory.make_odometer(params, robot)
    noise_std = np.asarray(cfg.noise_std, dtype=float)
    rng = np.random.default_rng(cfg.seed)
    t_ns = np.round(np.arange(n) * tau * 1e9).astype(np.int64)
    q_meas, u_all = np.zeros((n, 3)), np.zeros((n, 2))
    u = (0.0, 0.0)
    for k in range(n):
        t = k * tau
        q_meas[k] = measured(odometer(), rng, noise_std)
        v, w = excitation.command(t)
        v, w, _ = limits.apply(v, w, u[0], u[1], tau)
        u = (v, w)
        u_all[k] = u
        robot.step(t, u, tau)
    return Recording(t_odom=t_ns, q=q_meas, t_cmd=t_ns.copy(), u=u_all)
