"""
Offline closed-loop simulation of plant, observer and controller.

The control rate is separate from the plant's integration step; odometry noise optional.

Per control sample k at t_k = k tau:
    measure q_k (plus noise) -> f_hat_k = observer.update(q_k, u_{k-1}, tau)
    -> u_k = controller.compute(q_k, ref(t_k), f_hat_k, tau) -> plant holds u_k for tau.
This is the order the ROS node set runs in lockstep, so both give the same figures.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from . import factory
from .metrics import compute_metrics
from .model import Plant, wrap_angle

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

    def metrics(self, onset=None, eps=None):
        """Section-6 metrics of this run, plus the event counts and divergence flag."""
        p = self.params
        onset = p.get('disturbance.start', 30.0) if onset is None else onset
        eps = p.get('gain.eps', 0.05) if eps is None else eps
        e = self.path_errors if p.get('controller.type') == 'kanayama' else self.errors
        end = p.get('sim.duration', float(self.t[-1]) if self.t.size else 0.0)
        m = compute_metrics(self.t, e, self.v, self.omega, self.f, self.f_hat, onset=onset,
                            eps=eps, f_window=(onset + 1.0, end), end=end)
        m.update(gain_caps=self.gain_caps, barrier_exits=self.barrier_exits,
                 velocity_clips=self.clips, diverged=self.diverged,
                 diverged_at_s=float(self.t[-1]) if self.diverged else None)
        return m


def simulate(params, progress=None):
    """
    Run the scenario described by the flat parameter dict ``params`` (params.py).

    Returns a SimResult; a diverging run stops early with ``diverged=True`` and keeps
    its samples up to that point.
    """
    p = params
    rate = p['sim.rate']
    tau = 1.0 / rate
    n = int(round(p['sim.duration'] * rate)) + 1
    dist = factory.make_disturbance(p)
    ref = factory.make_reference(p)
    obs = factory.make_observer(p)
    ctl = factory.make_controller(p)
    plant = Plant(p['sim.initial_pose'], dist, p['sim.max_step'])
    noise_std = np.asarray(p['sim.odom_noise_std'], dtype=float)
    rng = np.random.default_rng(p['sim.seed'])
    use_noise = bool(np.any(noise_std > 0.0))
    ts = np.arange(n) * tau
    f_all = dist.values(ts)

    cols = {k: np.zeros((n, 3)) for k in ('q', 'q_meas', 'f_hat', 'K', 'phase')}
    refp = np.zeros((n, 2))
    theta_d, heading, v_arr, w_arr = (np.zeros(n) for _ in range(4))
    u_prev = (0.0, 0.0)
    q = plant.q.copy()
    diverged = False
    k = 0
    for k in range(n):
        t = ts[k]
        qm = q + rng.normal(0.0, noise_std) if use_noise else q
        if use_noise:
            qm[2] = wrap_angle(qm[2])
        f_hat = obs.update(qm, u_prev, tau)
        r = ref.sample(t)
        out = ctl.compute(qm, r, f_hat, tau)
        cols['q'][k], cols['q_meas'][k], cols['f_hat'][k] = q, qm, f_hat
        cols['K'][k], cols['phase'][k] = out.K, out.phase
        refp[k], theta_d[k], heading[k] = r.pos, out.theta_d, r.heading
        v_arr[k], w_arr[k] = out.v, out.omega
        if not (math.isfinite(out.v) and math.isfinite(out.omega)) or np.any(
                np.abs(out.s[:2]) > DIVERGED_ERROR):
            diverged = True
            break
        u_prev = (out.v, out.omega)
        q = plant.advance(t, u_prev, tau)
        if progress is not None and k % 1000 == 0:
            progress(k / n)
    m = k + 1
    return SimResult(ts[:m], cols['q'][:m], cols['q_meas'][:m], refp[:m], theta_d[:m],
                     heading[:m], f_all[:m], cols['f_hat'][:m], v_arr[:m], w_arr[:m],
                     cols['K'][:m], cols['phase'][:m], diverged, ctl.gain_caps,
                     ctl.barrier_exits, ctl.clips, dict(p))
