"""
The tracking loop: one odometry sample in, one command out. No ROS.

Everything the controller node and the offline simulation do per sample lives here, so
both behave alike and the safety behaviour is tested without DDS:

- validity, as odometry_watch.py decides it: a non-finite pose stops the robot; a stamp
  that does not advance is refused (stop); one older than the newest (late, reordered) is
  dropped and the last command stands; far back (more than ``odom_timeout``) is a time
  jump, a clean start (gains, observer, command model reset); odometry back after a
  time-out resumes from rest, keeping what was learned;
- coasting (:meth:`TrackingLoop.tick`): while a sample is overdue, up to ``odom_timeout``,
  the law runs once a period on the pose predicted from the last sample and the
  commands sent since, instead of the last command standing;
- pose jumps (a reset of the odometry frame, pose_jump.py): re-anchored or a stop;
- tau from the stamps (the first sample uses 1 / expected_rate); the observer restarts
  its pose estimate over an interval longer than ``observer.max_tau``;
- f_hat from the loop's own learning observer, driven by the velocity that acted over
  the interval (actuation.py), or from outside (an observer node);
- the reference from outside, or from reference.* with time starting at the first
  sample; both sampled ``compensation.delay`` s ahead, where the command will act, and
  the pose (or only its heading: ``compensation.predict``, :meth:`TrackingLoop._aim`)
  predicted as far;
- the control law (controller.py or a baseline) and its limits;
- enable/disable: while disabled (and on every refused sample) zero is sent, and the
  command model, the rate limits and the observer are told so, so that nothing learned
  from a command that never acted is fed forward on re-enable;
- health (health.py) and per-reason counters.
"""

from dataclasses import dataclass
import math

import numpy as np

from .actuation import CommandModel
from .goal import ALIGNING, GOAL, GoalKeeper, GoalSettings, TURNING
from .heading_drift import HeadingDrift
from .health import ERROR, Health, OK, WARN
from .horizon_share import HorizonShare
from .identification import travelled
from .law import TrackingLaw
from .observer import to_body
from .odometry_watch import OdometryWatch
from .pose_jump import Anchor, moved, RecentSpeeds
from .progress import curve_distance
from .references import ReferenceSample

LATE = 'late sample dropped'
COUNTERS = ('pose_jumps', 'nonfinite_cmd', 'observer_restarts', 'disabled_steps', 'steps',
            'coasted_steps')
COAST_AFTER = 1.5  # sample periods of silence before the law runs on the prediction
COAST_WARN = 0.1   # s of coasting before the status says so
# compensation.predict 'auto': the whole pose predicted up to this delay (s); beyond, the
# share of it the position takes is learned (horizon_share.py), from the feedforward form.
# Over one 50 Hz sample the two forms were within a few per cent of each other on both
# plants (method.md 6.8).
POSE_PREDICTION_MAX = 0.03


def load_speed(f_hat, heading):
    """Return the speed (m/s) along heading (rad) that cancels the learned drift f_hat (3,)."""
    return -float(to_body(f_hat, heading)[0])


@dataclass
class Step:
    """What the loop did with one sample."""

    v: float
    omega: float
    status: str                 # 'ok', 'disabled', or why the sample was refused
    out: object = None          # ControlOutput when the law ran
    f_hat: np.ndarray = None
    ref: ReferenceSample = None  # the reference the law tracked (at the predicted time)
    now: ReferenceSample = None  # the reference at the sample's own time

    @property
    def ok(self):
        """Tell whether this command is to be sent (the law's, or a turn at the goal)."""
        return self.status in ('ok', TURNING, ALIGNING, GOAL)


@dataclass(frozen=True)
class LoopSettings:
    """The loop's own settings (factory.make_loop_settings builds them from parameters)."""

    expected_rate: float  # Hz: tau of the first sample
    observer_max_tau: float  # s: a longer interval restarts the pose estimate
    state: str  # measured | estimate | filtered: the pose the law acts on
    blend: float  # ... how much of it, position
    heading_blend: float  # ... and heading
    jump_action: str  # reanchor | stop
    eps: float  # m: the band /diagnostics reports |s| against
    warn_lag: float  # s behind schedule that gives a WARN
    coast: bool  # run the law on the predicted pose while a sample is overdue
    predict: str  # compensation.predict: auto | pose | feedforward (prediction_share)
    i_state: str = 'measured'  # measured | filtered: the pose the position integral sees
    i_state_path: str = 'same'  # ... on a path; same = i_state


def prediction_share(setting, delay, learned):
    """
    Return the share (0-1) of the pose's prediction in the position the law acts on.

    ``setting`` compensation.predict, ``delay`` the modelled delay (s), ``learned`` a
    HorizonShare (its share, from 0: the feedforward form, until it has seen enough).
    """
    if setting == 'pose' or (setting == 'auto' and delay <= POSE_PREDICTION_MAX):
        return 1.0
    if setting == 'feedforward':
        return 0.0
    return learned.share(0.0)


def shifted(ref, h):
    """Extrapolate a ReferenceSample h seconds ahead (second order)."""
    if h == 0.0:
        return ref
    return ReferenceSample(ref.t + h, ref.pos + h * ref.vel + 0.5 * h * h * ref.acc,
                           ref.vel + h * ref.acc, ref.acc)


@dataclass
class LoopParts:
    """What a TrackingLoop is made of (factory.make_tracking_loop builds them)."""

    cfg: LoopSettings
    law: TrackingLaw
    observer: object    # LearningObserver, or NullObserver: f_hat from outside or none
    reference: object   # a references.Reference: trajectory, path or timed path
    model: CommandModel
    watch: OdometryWatch
    anchor: Anchor
    progress: object    # progress.Progress, or None: on the clock
    health: Health
    goal: GoalSettings


class TrackingLoop:
    """
    The controller's per-sample loop.

    Parameters
    ----------
    parts : LoopParts
        Its settings, law, observer, reference, command model, odometry watch, pose-jump
        anchor, progress control, health and goal settings
        (factory.make_tracking_loop builds them from parameters).

    """

    def __init__(self, parts):
        self.cfg = parts.cfg
        self.ctl: TrackingLaw = parts.law
        self.obs = parts.observer
        self.ref = parts.reference
        self.model = parts.model
        self.watch = parts.watch
        self.anchor = parts.anchor
        self.q_prev = None         # the last pose stepped, in the loop's frame
        self.recent = RecentSpeeds()  # modelled or sent: the jump check's margin
        self.f_last = np.zeros(3)  # the f_hat of that step
        self.jump_stopped = None   # why, while stopped after a pose jump
        self.last_step = None
        self.progress = parts.progress
        self.health = parts.health
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.enabled = True
        self.origin = None
        self.last_t = None
        self.drift_by_heading = HeadingDrift()  # the drift carried over a gap
        self.horizon_share = HorizonShare()  # compensation.predict auto's learned share
        self._forget_coast()
        # Constant for the loop's life: the cap health compares each gain with.
        self.gain_cap = min((g.K_max for g in self.ctl.gains), default=math.inf)
        self.events = []  # (health level, text) to log, since the caller last looked
        self.goal = GoalKeeper(parts.goal, self.ctl.limits)
        self.goal.follow(self.ref)
        self.lag_said = np.maximum(self.model.lag.copy(), 1e-3)  # the lags last logged
        self.delay_said = self.model.delay  # the delay last logged (None: moving)
        self.slowest_response = None  # s: delay + speed lag, the most the fit settled on

    # -- state -----------------------------------------------------------------------------
    def _forget_coast(self):
        self.last_law_t = None     # stamp time (s) the law last ran: a sample or a coast
        self.law_rx = None         # node-clock time (ns) it did
        # (q the law saw, f_hat, drift, the drift by heading once a gap asked) at the last
        # sample stepped
        self.coast_from = None
        self.coasting = 0.0        # s since that sample, while coasting (0: not)
        self.horizon_share.forget()  # its predictions were made on the old time or frame

    def clean_start(self, why, restart_reference=False):
        """
        Reset gains, observer, command model and health; optionally restart time.

        With time restarted (a replay that loops, a /clock reset) the odometry frame is
        taken as it comes again (no anchor, no pose to check a jump against).
        """
        self.ctl.reset()
        self.obs.reset()
        self.model.reset()
        self.health.reset()
        self.last_t = None
        self._forget_coast()
        self.drift_by_heading.reset()
        if restart_reference:
            self.origin = None
            self.anchor.reset()
            self.q_prev = None
            if self.progress is not None:
                self.progress.reset()
        self.events.append((OK, f'{why}: resuming from a clean state (gains, observer reset)'))

    def resume(self, why):
        """
        Go on after a gap in the odometry (or a time-out): from rest, learning kept.

        The command model starts from rest (zero went out), the observer's pose estimate
        and the law's rate limits and filters start again; f_hat, the adapted gains and
        an integral are kept: the disturbance is usually still there.
        """
        self.ctl.restart()
        self.obs.restart()
        self.model.reset()
        self.health.reset()
        self.last_t = None
        self._forget_coast()
        self.events.append((OK, f'{why}: resuming from rest (learned disturbance kept)'))

    def reset(self, why='reset requested'):
        """Start clean on the operator's request (~/reset), ending a stop after a jump."""
        self.clean_start(why)
        self.jump_stopped = None
        self.anchor.reset()
        self.q_prev = None

    def set_enabled(self, enabled):
        """Enable or disable; disabling sends zero from the next sample on."""
        enabled = bool(enabled)
        if enabled and not self.enabled:
            # The robot was held at zero: start from rest and learn afresh.
            self.ctl.reset()
            self.obs.reset()
            self.model.reset()
            self.health.reset()
        self.enabled = enabled

    def stopped(self):
        """Tell the loop that zero was sent outside step() (a time-out): nothing in flight."""
        self.model.hold((0.0, 0.0))
        self.ctl.hold(0.0, 0.0)
        self.coast_from = None

    def _refuse(self, status, counter):
        if counter:
            self.counts[counter] += 1
        self.stopped()
        return Step(0.0, 0.0, status)

    # -- the step ----------------------------------------------------------------------------
    def arrive(self, t_ns, q, frame_id=None, now_ns=None, answered=True):
        """
        Classify an odometry sample as it arrives (odometry_watch.py); return the Arrival.

        ``t_ns`` the stamp (int ns), ``q`` = [x, y, theta], ``frame_id`` its frame (None:
        the expected one), ``now_ns`` the clock at arrival (None: the stamp). A 'step'
        that asks for a clean start has had it here (see :attr:`events`).
        """
        a = self.watch.arrive(t_ns, q, self.watch.frame_id if frame_id is None else frame_id,
                              t_ns if now_ns is None else now_ns, answered)
        if a.action == 'refuse':
            self.stopped()
        elif a.restart:
            self.clean_start(a.clean, restart_reference=True)
        elif a.clean:
            self.resume(a.clean)
        elif a.why:
            self.events.append((WARN, a.why))
        return a

    def overdue(self, now_ns):
        """
        Check for silence past odom_timeout at now_ns; return (age s, first) or None.

        When overdue the robot is to be stopped: the loop takes it that zero went out.
        """
        late = self.watch.overdue(now_ns)
        if late is not None:
            self.stopped()
        return late

    def step(self, t, q, f_hat=None, ref=None):
        """
        Check and process the odometry sample q = [x, y, theta] (m, m, rad) stamped t (s).

        The offline form of :meth:`arrive` then :meth:`step_ns` (clock = the stamp).
        ``f_hat`` (3,) from an observer node, when there is one; ``ref`` a ReferenceSample
        at time t from a reference node, when there is one. Returns a Step: a refused
        sample gives zero, a late one the last command (status LATE), a resend the last
        answer.
        """
        if not math.isfinite(t):
            return self._refuse('non-finite odometry stamp', None)
        t_ns = int(round(t * 1e9))
        a = self.arrive(t_ns, q, answered=self.last_step is not None)
        if a.action == 'refuse':
            return Step(0.0, 0.0, a.why)
        if a.action == 'drop':
            return Step(self.ctl.v_prev, self.ctl.omega_prev, LATE)
        if a.action == 'same':
            return self.last_step
        return self.step_ns(t_ns, q, f_hat, ref)

    def step_ns(self, t_ns, q, f_hat=None, ref=None):
        """
        Process an odometry sample that :meth:`arrive` said to step; return a Step.

        ``t_ns`` its stamp (int ns), the rest as :meth:`step`.
        """
        st = self._step(t_ns, np.asarray(q, dtype=float), f_hat, ref)
        self.last_step = st
        return st

    def _step(self, t_ns, q_odom, f_hat, ref):
        cfg = self.cfg
        self.watch.stepped(t_ns)
        t = t_ns * 1e-9
        if self.origin is None:
            self.origin = t
        tau = 1.0 / cfg.expected_rate if self.last_t is None else t - self.last_t
        self.last_t = t
        coasted, self.coasting = self.coasting > 0.0, 0.0
        if self.jump_stopped is not None:
            return self._refuse(self.jump_stopped, None)
        acted = self.model.advance(t_ns)
        if self.anchor.refining:
            self.anchor.refine(q_odom, acted, tau)
        q = self.anchor.into(q_odom)
        jumped = False
        # Acted or sent last: a robot quicker than the model already runs the latter.
        speeds = np.maximum(np.abs(acted), np.abs([self.ctl.v_prev, self.ctl.omega_prev]))
        if self.q_prev is not None:
            # Beyond the model the robot may have moved as far as its limits or the
            # command allow (a gap after a time-out, a command it did not follow).
            expected = moved(self.q_prev, acted, tau, self.f_last)
            lim = self.ctl.limits
            near = self.recent.margin(speeds)
            jump = self.anchor.jump(q, expected, max(lim.v_max, near[0]) * tau,
                                    max(lim.omega_max, near[1]) * tau)
            if jump[0] or jump[1]:
                # Anchored on the observer's prediction where there is one: a filtered
                # pose, so that the odometry noise of two samples does not turn the frame.
                filtered = self._filtered(acted, tau)
                if filtered is not None:
                    expected = filtered
                turned = self._jumped(jump, q_odom, expected, ref is not None)
                if turned is not None:
                    return turned
                q = expected
                jumped = True
                self.horizon_share.forget()
        self._learn_lag(None if self.q_prev is None or jumped else travelled(self.q_prev, q))
        self.q_prev = q
        self.recent.add(speeds)
        if tau > cfg.observer_max_tau and self.obs.samples:
            self.counts['observer_restarts'] += 1
            self.obs.restart(*self._carried(q[2]))
        self.obs.resting = self.goal.reached  # held since the last check (goal.py)
        self.obs.on_path = self.on_path  # load_hold_paths decides the hold there
        # The response the learning rate is scheduled by (observer.fast_gain): none while
        # the fit is unsure, then the slowest it has settled on. On a PI servo the fit's
        # first-order equivalent wanders (a 250 ms one read 0.29 s, later 0.16 s), and
        # learning faster behind it rang.
        settled = self.model.settled_response()
        if settled is not None:
            self.slowest_response = max(self.slowest_response or 0.0, settled)
        self.obs.response = None if self.slowest_response is None else \
            self.slowest_response * cfg.expected_rate  # in odometry periods
        own = self.obs.update(q, acted, tau)
        f_hat = own if f_hat is None else np.asarray(f_hat, dtype=float)
        self.f_last = f_hat
        if not self.enabled:
            self.counts['disabled_steps'] += 1
            self.stopped()
            return Step(0.0, 0.0, 'disabled', f_hat=f_hat)
        if ref is None and self.ref.empty:
            self.stopped()
            return Step(0.0, 0.0, 'waiting for a path', f_hat=f_hat)
        if ref is None:
            turn = self.goal.alignment(q[2], tau, (self.ctl.v_prev, self.ctl.omega_prev))
            if turn is not None:
                # Turning in place to a new path's first heading: its time stands still.
                self.ctl.hold(*turn)
                self.model.send(turn)
                self.origin = t
                if self.progress is not None:
                    self.progress.reset()
                return Step(*turn, ALIGNING, None, f_hat, self.ref.sample(0.0))
        horizon = self.model.delay
        q_ctl = q
        if cfg.state != 'measured' and self.obs.samples > 1:
            q_ctl = self.obs.estimate(cfg.blend, cfg.heading_blend, cfg.state == 'filtered')
        q_pred = self.model.predict(q_ctl, f_hat)
        if ref is None:
            r, now = self._reference(t, q, tau, horizon)
        else:
            r, now = shifted(ref, horizon), ref
        sent = (self.ctl.v_prev, self.ctl.omega_prev)  # the law's own is sent only if used
        if hasattr(self.ctl, 'to_rest'):
            self.ctl.to_rest = self.on_path  # a path: it ends at rest
            # The turn's response time as modelled: what k_lat_lag scales k_lat down by.
            self.ctl.turn_lag = float(self.model.delay + self.model.lag[1])
        if cfg.predict == 'auto':  # the only setting that reads the learned share
            # Both predictions of the position a delay ahead, checked when that time comes.
            self.horizon_share.check(t, q)
            self.horizon_share.add(t, horizon, q_pred, q_ctl[:2] + (r.pos - now.pos))
        if hasattr(self.ctl, 'i_noise'):
            self.ctl.i_noise = self._integral_noise(q)
        out = self.ctl.compute(*self._aim(q_ctl, q_pred, r, now), f_hat,
                               self._law_tau(t, tau, coasted))
        self.last_law_t, self.law_rx = t, self.watch.last_rx
        # An external reference has no sample for a time the node did not send.
        # Carried over a gap with the drift the observer's prediction has in steady state
        # (f_hat alone lags a push that turns in the robot's frame round a circle).
        drift = self.obs.steady_drift(f_hat)
        self.coast_from = (self._coast_pose(q_ctl), f_hat, drift, None) if ref is None else None
        if ref is None:  # only the loop's own reference is coasted over
            self.drift_by_heading.add(t, q_ctl[2], drift)
        # The goal from the loop's own path, also when a reference node publishes the same
        # path's samples (both follow plan).
        goal = self.goal.check(self.ref, self.elapsed(t), q, tau, sent[1])
        if self.goal.left:
            self.ctl.reset()  # driven back from rest, with fresh gains
        if goal == 'reached':
            if self.goal.holds_moving and math.isfinite(out.v):
                # Hold along the heading with the law's own speed (its integral and the
                # learned load included); 'along' does not turn at all, 'heading' also
                # holds the goal's heading, aimed back onto the last leg while the robot
                # moves along it (goal.GoalKeeper.hold_turn), the learned yaw load answered
                # as the law answers it. The speed it moves at: the law's less the part
                # that only holds the learned load (that part steers at rest).
                load = load_speed(f_hat, q[2])
                w = self.goal.hold_turn(q[2], tau, self.goal.lateral_offset(self.ref.goal, q),
                                        out.v - load, yaw_load=float(f_hat[2]),
                                        heading_sd=self.obs.noise_sd(2), load_speed=load)
                v, omega, _ = self.ctl.limits.apply(out.v, w, *sent, tau)
                self.ctl.hold(v, omega)
                self.model.send((v, omega))
                return Step(v, omega, GOAL, out, f_hat, r, now)
            self.stopped()
            return Step(0.0, 0.0, GOAL, out, f_hat, r, now)
        if goal == 'turning':
            v, omega = self.goal.turn(self.ref.goal_heading - q[2], tau, sent)
            self.ctl.hold(v, omega)
            self.model.send((v, omega))
            return Step(v, omega, TURNING, out, f_hat, r, now)
        if not (math.isfinite(out.v) and math.isfinite(out.omega)):
            self.counts['nonfinite_cmd'] += 1
            self.clean_start('non-finite command')
            self.stopped()
            return Step(0.0, 0.0, 'non-finite command', out, f_hat, r, now)
        self.model.send((out.v, out.omega))
        self.counts['steps'] += 1
        self.health.update(t, out.s, out.held_back, out.K, self.gain_cap)
        # A robot half the band off is not at the noise floor: learn at the full rate.
        self.obs.urgent = math.hypot(out.s[0], out.s[1]) > 0.5 * cfg.eps
        return Step(out.v, out.omega, 'ok', out, f_hat, r, now)

    @property
    def on_path(self):
        """Return whether this is a path run (the reference ends at a goal held at rest)."""
        return self.ref.goal is not None

    @property
    def predict_share(self):
        """Return the pose prediction's share (0-1): compensation.predict at the delay now."""
        return prediction_share(self.cfg.predict, self.model.delay, self.horizon_share)

    @property
    def predict_form(self):
        """'pose', 'feedforward' or 'mixed' (a share between): what the law acts on now."""
        w = self.predict_share
        return 'pose' if w == 1.0 else 'feedforward' if w == 0.0 else 'mixed'

    def _aim(self, q_now, q_pred, r, now):
        """
        Return the (pose, reference) the law acts on, by ``compensation.predict``.

        pose (share 1): the pose predicted over the delay against the reference there.
        feedforward (share 0): the position now against the reference now, with the
        predicted heading and the reference's velocity and acceleration from the time the
        command acts. The second does not extrapolate the disturbance estimate over the
        delay: under a load that estimate lags, and the error it makes over the horizon
        is one the law cannot see (docs/method.md 6.8). Between: both positions, the
        pose's and the reference's, that share of the way from now to the prediction.
        """
        w = self.predict_share
        if w == 1.0:
            return q_pred, r
        pos = q_now[:2] + w * (q_pred[:2] - q_now[:2])
        return (np.array([pos[0], pos[1], q_pred[2]]),
                ReferenceSample(r.t, now.pos + w * (r.pos - now.pos), r.vel, r.acc))

    def _coast_pose(self, q_ctl):
        """
        Return the pose (3,) a coast over a gap starts from: q_ctl, its position less the noise.

        Stepped, a sample's noise moves the law for one sample; coasted on, it stays in the
        carried pose for the whole gap and the law steers to it throughout (2 mm of it on the
        zoo's 0.5 s blackout). The position is the observer's less the innovation's short
        mean (LearningObserver.position); the heading is the law's.
        """
        if self.obs.samples <= 1:
            return q_ctl
        p = self.obs.position()
        return np.array([p[0], p[1], q_ctl[2]])

    def _integral_noise(self, q):
        """
        Return the odometry noise in q's position for the position integral (m, shape (2,)).

        control.i_state filtered: the innovation's sample-to-sample part, e - e_mean (the
        observer's unbiased estimate's distance from q); it is white and an integral of it
        wanders, while its recent mean (a load the observer is still learning) is kept.
        Zero while measured or before the observer has a prediction.
        """
        mode = self.cfg.i_state
        if self.on_path and self.cfg.i_state_path != 'same':
            mode = self.cfg.i_state_path
        if mode != 'filtered' or self.obs.samples <= 1:
            return np.zeros(2)
        return np.asarray(q[:2], dtype=float) - self.obs.estimate(0.0, 1.0, True)[:2]

    def _law_tau(self, t, tau, coasted):
        """
        Return the law's own interval (s): since it last ran, which a coasted step shortens.

        A late sample may carry a stamp older than the coasted step it follows (the
        coast's stamp is the last one plus the clock's age): then the clock's interval.
        """
        if self.last_law_t is None or not coasted:
            return tau
        if t > self.last_law_t:
            return t - self.last_law_t
        return max((self.watch.last_rx - self.law_rx) * 1e-9, 1e-3 * tau)

    def tick(self, now_ns):
        """
        Between samples, at node-clock time now_ns (int ns): coast when one is overdue.

        When no sample has come for ``COAST_AFTER`` odometry periods (the expected one,
        or the measured one where longer) and the law has not run for a period, the law
        runs on the pose predicted from the last sample (:meth:`coast`), stamped as a
        sample arriving now would be. Returns (that stamp, int ns; the Step), or None
        (nothing to send: the last command stands). Past ``odom_timeout``
        :meth:`overdue` stops the robot.
        """
        w = self.watch
        # A stamp that comes again and again is no gap: nothing to predict over. (Once
        # again is a resend or a doubling link, and a sample lost after it is still one.)
        if (not self.cfg.coast or w.last_rx is None or self.law_rx is None or w.stale
                or w.repeats >= 2):
            return None
        period = max(1e9 / self.cfg.expected_rate, w.interval_ns or 0.0)
        if (w.age(now_ns) < COAST_AFTER * period
                or now_ns - self.law_rx < 0.999 * period
                or now_ns - self.last_law_t * 1e9 < 0.999 * period):
            return None
        t_ns = w.coast_stamp(now_ns)
        st = self.coast(t_ns)
        if st is None:
            return None
        self.law_rx = now_ns
        return t_ns, st

    def coast(self, t_ns):
        """
        Run the law at stamp time t_ns (int ns) on the predicted pose; the Step, or None.

        The pose the law saw at the last sample is carried over the commands sent since
        (the command model, with f_hat + L e_mean: CommandModel.predict), and the delay
        ahead as usual. Only after a step of the law itself or at a held goal (not turning,
        disabled, or with an external reference); the observer learns nothing (nothing was
        measured).
        """
        st = self.last_step
        if (st is None or st.status not in ('ok', GOAL) or self.coast_from is None
                or not self.enabled or self.jump_stopped is not None or self.last_law_t is None
                or t_ns <= self.watch.last_ns or t_ns * 1e-9 <= self.last_law_t):
            return None
        t = t_ns * 1e-9
        tau = t - self.last_law_t
        if st.status == GOAL:
            return self._coast_goal(st, t_ns, tau)
        q_ctl, f_hat, drift, drift_at = self.coast_from
        if drift_at is None:  # once a gap: the drift as the heading turns, if known
            drift_at = self.drift_by_heading.model() or drift
            self.coast_from = (q_ctl, f_hat, drift, drift_at)
        gap = t_ns - self.model.t_ns
        q_pred = self.model.predict(q_ctl, drift_at, gap)
        r, now = self._reference(t, q_pred, tau, self.model.delay)
        turned = callable(drift_at)
        q_here = self.model.predict(q_ctl, drift_at, gap, ahead=False) \
            if turned or self.predict_share < 1.0 else None
        if turned:
            # The feed-forward follows the drift to the heading the robot has turned to.
            f_hat = self._carried(q_here[2])[0]
        q_now = q_pred if q_here is None else q_here
        if hasattr(self.ctl, 'i_noise'):
            self.ctl.i_noise = np.zeros(2)  # a prediction: no sample's noise in it
        out = self.ctl.compute(*self._aim(q_now, q_pred, r, now), f_hat, tau)
        self.last_law_t = t
        if not (math.isfinite(out.v) and math.isfinite(out.omega)):
            return None  # the next sample (or the time-out) decides
        self.model.send_at((out.v, out.omega), t_ns)
        self._coasted(t)
        st = Step(out.v, out.omega, 'ok', out, f_hat, r, now)
        self.last_step = st
        return st

    def _coast_goal(self, st, t_ns, tau):
        """
        Send only what holds the learned load at a held goal over a gap; the Step, or None.

        The last command at the goal answers the last sample's noise as well as the load,
        and left standing over a gap it drives the robot off the goal at that noise's
        speed (the zoo's 0.5 s blackout: 7 mm/s backwards, 3.1 mm). With no pose there is
        nothing to correct, only the load to hold: the speed along the heading that the
        learned f_hat takes (`load_speed`, which `step` leaves out of the hold's speed) and the
        heading hold's turn with no error (GoalKeeper.held_load).
        """
        if not self.goal.holds_moving or self.q_prev is None:
            return None  # a goal held with zero: zero stands
        f_hat = st.f_hat
        v = load_speed(f_hat, self.q_prev[2])
        w = self.goal.held_load(float(f_hat[2]))
        v, omega, _ = self.ctl.limits.apply(v, w, self.ctl.v_prev, self.ctl.omega_prev, tau)
        if not (math.isfinite(v) and math.isfinite(omega)):
            return None  # the next sample (or the time-out) decides
        self.ctl.hold(v, omega)
        self.model.send_at((v, omega), t_ns)
        self.last_law_t = t_ns * 1e-9
        self._coasted(self.last_law_t)
        st = Step(v, omega, GOAL, st.out, f_hat, st.ref, st.now)
        self.last_step = st
        return st

    def _coasted(self, t):
        """Count a coasted step at t (s); warn once a gap when it has lasted COAST_WARN."""
        self.counts['coasted_steps'] += 1
        said = self.coasting >= COAST_WARN
        self.coasting = t - self.last_t
        if self.coasting >= COAST_WARN and not said:  # once a gap
            self.events.append((WARN, self._coast_message()))

    def _carried(self, theta):
        """
        Return (f_hat, theta): the drift the coast carried to heading theta (rad), or ().

        Only when the coast fitted the drift by heading (HeadingDrift): the law's
        feed-forward over the gap, and what the observer goes on from after it. Kept as
        it was before the gap, f_hat would be off by what the turn changed, and relearning
        that overshoots (docs/method.md 6.4).
        """
        c = self.coast_from
        if c is None or not callable(c[3]):
            return ()
        _, f_hat, drift, drift_at = c
        return f_hat + (drift_at(theta) - drift), theta

    def _coast_message(self):
        doing = ('holding the goal on the learned load' if self.last_step.status == GOAL
                 else 'driving on the predicted pose')
        return (f'no odometry for {self.coasting:.2f} s: {doing} until '
                f'odom_timeout ({self.watch.timeout_ns * 1e-9:g} s)')

    @property
    def goal_reached(self):
        """Tell whether a path's goal is reached (and held)."""
        return self.goal.reached

    def elapsed(self, t):
        """Return the trajectory's own time at clock time t (s): progress's, or the clock's."""
        if self.progress is not None:
            return self.progress.s
        return t - self.origin

    def _reference(self, t, q, tau, horizon):
        """
        Return (the reference the law tracks, horizon ahead; the reference now).

        On the clock, the trajectory at t - origin; with progress control, at its own time
        s, advanced at the rate progress.py sets, the velocity and acceleration scaled by
        that rate (the reference the robot is asked to follow is the slowed one).
        """
        if self.progress is None:
            r = self.ref.sample(t - self.origin + horizon)
            return r, (r if horizon == 0.0 else self.ref.sample(t - self.origin))
        pg = self.progress
        here = self.ref.sample(pg.s)
        # How far the robot is behind the point along the path: what slowing down helps.
        # (Sideways it does not: a unicycle pushed off the path holds it by moving on.)
        sp = here.speed
        behind = 0.0 if sp < 1e-9 else -((q[0] - here.pos[0]) * here.vel[0]
                                         + (q[1] - here.pos[1]) * here.vel[1]) / sp
        apart = None
        if pg.watching and sp > 1e-9:
            # Off the curve behind the waiting point: searched as far back as the point
            # takes to cover twice the robot's distance from it, and a second more (the
            # curve may bend back towards the robot).
            gap = math.hypot(q[0] - here.pos[0], q[1] - here.pos[1])
            back = 2.0 * gap / sp + 1.0
            apart = (gap, curve_distance(self.ref, q, pg.s, back, 0.25 * pg.eps / sp))
        releases = pg.releases
        pg.advance(t - self.origin, max(behind, 0.0), here, self.ctl.limits, self.f_last,
                   apart)
        if pg.releases > releases:
            self.events.append((WARN, f'{apart[1]:.2f} m off the curve after {pg.release:g} s '
                                'of waiting (a disturbance beyond the limits?): the '
                                'reference runs on the clock until the robot is back'))
        k = pg.r

        def scaled(s):
            x = self.ref.sample(s)
            return ReferenceSample(x.t, x.pos, k * x.vel, k * k * x.acc)
        now = scaled(pg.s)
        return (now if horizon == 0.0 else scaled(pg.s + k * horizon)), now

    def _learn_lag(self, measured):
        """Fit the servos' lag (compensation.fit_lag); say so where it settles far off."""
        m = self.model
        if m.fit is None:
            return
        m.learn(measured)
        if m.fit.delay_moving:
            self.delay_said = None  # on its way: say where it settles
        elif self.delay_said is None:
            self.delay_said = m.delay
            self.events.append((OK, f'command delay fitted at {m.delay:.3f} s '
                                f'(compensation.delay says {m.fit.configured_delay:.3f} s): '
                                'modelled from now on; btsmc-identify measures it for a '
                                'params file'))
        for i, name in enumerate(('v', 'omega')):
            if m.fit.moving[i]:
                continue  # on its way: say where it settles
            if abs(math.log(max(m.lag[i], 1e-3) / self.lag_said[i])) > math.log(1.5):
                self.lag_said[i] = m.lag[i]
                self.events.append((OK, f'servo lag of {name} fitted at {m.lag[i]:.3f} s '
                                    f'(compensation.lag{"_omega" if i else ""} says '
                                    f'{m.fit.configured[i]:.3f} s): modelled from now on; '
                                    'btsmc-identify measures it for a params file'))

    def _filtered(self, acted, tau):
        """Return the observer's bias-corrected prediction of this sample (None: none yet)."""
        return self.obs.predict_unbiased(acted, tau) if self.obs.samples > 1 else None

    def refuse_ns(self, t_ns, why):
        """Answer the sample stamped t_ns with zero for a reason of the caller's; a Step."""
        self.watch.stepped(t_ns)
        st = self._refuse(why, None)
        self.last_step = st
        return st

    def _jumped(self, jump, q_odom, expected, external):
        """
        Take up a pose jump of (m, rad): re-anchor (None: go on) or stop (the Step).

        An external reference is in the odometry frame as published: nothing to re-anchor.
        """
        self.counts['pose_jumps'] += 1
        size = f'odometry jumped {jump[0]:.3f} m, {jump[1]:.3f} rad'
        action = self.cfg.jump_action
        # A second jump while the first is still being taken up is not a reset but
        # odometry (or a model) gone wrong: re-anchoring again could run away.
        again = self.anchor.refining
        if action == 'reanchor' and not external and not again:
            self.anchor.take_up(q_odom, expected, self.obs.steady_drift(self.f_last))
            self.events.append((WARN, f'{size} (an odometry reset?): trajectory '
                                're-anchored, the same physical path'))
            return None
        if again:
            size += ' again, right after a re-anchor'
        self.jump_stopped = f'{size}: stopped until ~/reset'
        context = f'odom_jump.action {action}' + (
            ', reference from a topic' if external and not again else '')
        self.events.append((ERROR, f'{self.jump_stopped} ({context})'))
        return self._refuse(self.jump_stopped, None)

    def set_reference(self, reference, t=None):
        """
        Follow a new reference (a path) from time t (s; None: the next sample).

        A path comes in the odometry frame as it is now: an anchor taken up before is
        dropped (the loop's frame becomes the odometry frame again).
        """
        if not self.anchor.identity:
            self.anchor.reset()
            self.q_prev = None
            self.obs.reset()
        self.ref = reference
        self.origin = t
        if self.progress is not None:
            self.progress.reset()
        self.goal.follow(reference)

    # -- what an operator reads (formatted for /diagnostics in nodes/loop_report.py) -----
    def status(self):
        """Return (level, message) of a running loop: health.OK/WARN/ERROR and why."""
        if self.jump_stopped is not None:
            return ERROR, self.jump_stopped
        if not self.enabled:
            return WARN, 'disabled'
        if self.ref.empty:
            return OK, 'waiting for a path on plan'
        if self.goal_reached:
            if self.coasting >= COAST_WARN:
                return WARN, f'goal reached; {self._coast_message()}'
            return OK, 'goal reached'
        level, message = self.health.level, self.health.message
        if self.coasting >= COAST_WARN:
            gap = self._coast_message()
            return max(level, WARN), gap if level == OK else f'{message}; {gap}'
        pg = self.progress
        if pg is not None and pg.released:
            off = 'carried off the curve while the reference waited: on the clock until back'
            return max(level, WARN), off if level == OK else f'{message}; {off}'
        if pg is not None and pg.lag > self.cfg.warn_lag and (
                pg.why or pg.r < 1.0):
            why = {'limits': 'the trajectory asks for more than the limits',
                   'error': 'the error is near eps (a disturbance beyond the limits?)'}.get(
                       pg.why, 'catching up')
            lag = f'{pg.lag:.1f} s behind schedule at rate {pg.r:.2f}: {why}'
            return max(level, WARN), lag if level == OK else f'{message}; {lag}'
        return level, message
