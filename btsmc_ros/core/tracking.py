"""
The tracking loop: one odometry sample in, one command out. No ROS.

Everything the controller node and the offline simulation do per sample lives here, so
both behave alike and the safety behaviour is tested without DDS:

- validity, as odometry_watch.py decides it: a non-finite pose stops the robot; a stamp
  that does not advance is refused (stop); one older than the newest (late, reordered) is
  dropped and the last command stands; far back (more than ``odom_timeout``) is a time
  jump, a clean start (gains, observer, command model reset); odometry back after a
  time-out resumes from rest, keeping what was learned;
- pose jumps (a reset of the odometry frame, pose_jump.py): re-anchored or a stop;
- tau from the stamps (the first sample uses 1 / expected_rate); the observer restarts
  its pose estimate over an interval longer than ``observer.max_tau``;
- f_hat from the loop's own learning observer, driven by the velocity that acted over
  the interval (actuation.py), or from outside (an observer node);
- the reference from outside, or from reference.* with time starting at the first
  sample; both sampled ``compensation.delay`` samples ahead, where the pose is predicted;
- the control law (controller.py or a baseline) and its limits;
- enable/disable: while disabled (and on every refused sample) zero is sent, and the
  command model, the rate limits and the observer are told so, so that nothing learned
  from a command that never acted is fed forward on re-enable;
- health (health.py) and per-reason counters.
"""

from dataclasses import dataclass
import math

import numpy as np

from . import factory
from .barrier_gain import PHASE_NAMES
from .health import ERROR, OK, WARN
from .law import TrackingLaw
from .model import wrap
from .observer import NullObserver
from .pose_jump import moved
from .references import ReferenceSample

TURNING = 'turning to the goal heading'
ALIGNING = 'turning to the path'
TURN_GAIN = 2.0  # 1/s: heading error to turn rate at the goal
HOLD_GAIN = 2.0  # 1/s: heading drift to turn rate while a goal is held with its heading
HOLD_GAIN_I = 2.0  # 1/s^2: ... and its integral (zeta 0.71, w_n 1.4 rad/s)
HOLD_DEADBAND = 0.005  # rad of drift left alone there (2.5x the odometry's 2 mrad noise)
LATE = 'late sample dropped'
GOAL = 'goal reached'  # zero sent, or with reference.goal_hold along, the law's speed
COUNTERS = ('pose_jumps', 'nonfinite_cmd', 'observer_restarts', 'disabled_steps', 'steps')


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
    use_estimate: bool  # the law on the observer's estimate, not the pose
    blend: float  # ... how much of it, position
    heading_blend: float  # ... and heading
    goal_hold: str  # stop | along | heading
    goal_tolerance: float  # m
    goal_heading_tolerance: float  # rad
    align_angle: float  # rad: turn in place to a path's first heading past it
    jump_action: str  # reanchor | stop
    eps: float  # m: the band /diagnostics reports |s| against
    warn_lag: float  # s behind schedule that gives a WARN


def shifted(ref, h):
    """Extrapolate a ReferenceSample h seconds ahead (second order)."""
    if h == 0.0:
        return ref
    return ReferenceSample(ref.t + h, ref.pos + h * ref.vel + 0.5 * h * h * ref.acc,
                           ref.vel + h * ref.acc, ref.acc)


class TrackingLoop:
    """
    The controller's per-sample loop, built from a flat validated parameter dict.

    Parameters
    ----------
    params : dict
        As params.load_preset returns (observer.*, gain.*, switching.*, control.*,
        compensation.*, limits.*, controller.type, reference.*, diagnostics.*,
        odom_timeout, expected_rate, observer.max_tau).
    observer : bool
        Run the loop's own learning observer (False: f_hat comes with each sample, or
        is zero when none is given).

    """

    def __init__(self, params, observer=True):
        p = dict(params)
        self.cfg = factory.make_loop_settings(p)
        self.ctl: TrackingLaw = factory.make_controller(p)
        self.obs = factory.make_observer(p) if observer else NullObserver()
        self.ref = factory.make_reference(p)
        self.model = factory.make_command_model(p)
        self.watch = factory.make_odometry_watch(p)
        self.anchor = factory.make_anchor(p)
        self.q_prev = None         # the last pose stepped, in the loop's frame
        self.acted_prev = np.zeros(2)  # the velocity modelled over the interval before
        self.f_last = np.zeros(3)  # the f_hat of that step
        self.jump_stopped = None   # why, while stopped after a pose jump
        self.last_step = None
        self.progress = factory.make_progress(p)
        self.health = factory.make_health(p)
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.enabled = True
        self.origin = None
        self.last_t = None
        self.use_estimate = self.cfg.use_estimate
        # Constant for the loop's life: the cap health compares each gain with.
        self.gain_cap = min((g.K_max for g in self.ctl.gains), default=math.inf)
        self.events = []  # (health level, text) to log, since the caller last looked
        self.goal_reached = False
        self.hold_heading = 0.0
        self.hold_integral = 0.0  # rad s
        # A path's first heading, until turned to (or not needed): see _aligning.
        self.align = self.ref.start_heading
        self.aligning = False

    # -- state -----------------------------------------------------------------------------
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
        self.watch.last_ns = t_ns
        t = t_ns * 1e-9
        if self.origin is None:
            self.origin = t
        tau = 1.0 / cfg.expected_rate if self.last_t is None else t - self.last_t
        self.last_t = t
        if self.jump_stopped is not None:
            return self._refuse(self.jump_stopped, None)
        acted = self.model.advance(t_ns)
        if self.anchor.refining:
            pred = self._filtered(acted, tau)
            if pred is not None:
                self.anchor.refine(q_odom, pred)
        q = self.anchor.into(q_odom)
        if self.q_prev is not None:
            # Beyond the model the robot may have moved as far as its limits or the
            # command allow (a gap after a time-out, a command it did not follow).
            expected = moved(self.q_prev, acted, tau, self.f_last)
            lim = self.ctl.limits
            # A command acting a sample early or late (a robot on another clock) moves the
            # robot by a neighbouring command instead, |a - b| <= |a| + |b| off the model:
            # without limits that can be metres a second.
            near = np.abs(acted) + np.maximum(np.abs(self.acted_prev),
                                              np.abs([self.ctl.v_prev, self.ctl.omega_prev]))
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
        self.q_prev, self.acted_prev = q, np.asarray(acted, dtype=float)
        if tau > cfg.observer_max_tau and self.obs.samples:
            self.counts['observer_restarts'] += 1
            self.obs.restart()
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
        if ref is None and self.align is not None:
            turn = self._aligning(t, q, tau, f_hat)
            if turn is not None:
                return turn
        horizon = self.model.delay
        q_ctl = q
        if self.use_estimate and self.obs.samples > 1:
            q_ctl = self.obs.estimate(cfg.blend, cfg.heading_blend)
        q_pred = self.model.predict(q_ctl, f_hat)
        if ref is None:
            r, now = self._reference(t, q, tau, horizon)
        else:
            r, now = shifted(ref, horizon), ref
        sent = (self.ctl.v_prev, self.ctl.omega_prev)  # the law's own is sent only if used
        out = self.ctl.compute(q_pred, r, f_hat, tau)
        # The goal from the loop's own path, also when a reference node publishes the same
        # path's samples (both follow plan).
        goal = self._at_goal(t, q, tau, sent[1])
        if goal == 'reached':
            if cfg.goal_hold in ('along', 'heading') and math.isfinite(out.v):
                # Hold along the heading with the law's own speed (its integral and the
                # learned load included); 'along' does not turn at all, 'heading' also
                # holds the goal's heading (see _hold_turn).
                w = self._hold_turn(q[2], tau) if cfg.goal_hold == 'heading' else 0.0
                v, omega, _ = self.ctl.limits.apply(out.v, w, *sent, tau)
                self.ctl.hold(v, omega)
                self.model.send((v, omega))
                return Step(v, omega, GOAL, out, f_hat, r, now)
            self.stopped()
            return Step(0.0, 0.0, GOAL, out, f_hat, r, now)
        if goal == 'turning':
            v, omega = self._turn(self.ref.goal_heading - q[2], tau, sent)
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
        return Step(out.v, out.omega, 'ok', out, f_hat, r, now)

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
        pg.advance(t - self.origin, max(behind, 0.0), here, self.ctl.limits)
        k = pg.r

        def scaled(s):
            x = self.ref.sample(s)
            return ReferenceSample(x.t, x.pos, k * x.vel, k * k * x.acc)
        now = scaled(pg.s)
        return (now if horizon == 0.0 else scaled(pg.s + k * horizon)), now

    def _filtered(self, acted, tau):
        """Return the observer's bias-corrected prediction of this sample (None: none yet)."""
        return self.obs.predict_unbiased(acted, tau) if self.obs.samples > 1 else None

    def refuse_ns(self, t_ns, why):
        """Answer the sample stamped t_ns with zero for a reason of the caller's; a Step."""
        self.watch.last_ns = t_ns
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
            self.anchor.take_up(q_odom, expected)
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

    def _at_goal(self, t, q, tau, omega_sent):
        """
        Return where the robot is with a path's goal: None, 'turning' or 'reached'.

        The goal is reached once the profile is over, the robot within goal_tolerance of
        it and, where the path sets a goal heading, within goal_heading_tolerance of that
        (before: 'turning' in place to it, until the turn can stop within one sample's
        angular deceleration). At the goal the loop sends zero. A robot pushed off by more
        than twice a tolerance is driven back and stopped again.
        """
        goal = self.ref.goal
        if goal is None:
            return None
        dist = math.hypot(q[0] - goal[0], q[1] - goal[1])
        tol = self.cfg.goal_tolerance
        heading = self.ref.goal_heading
        err = 0.0 if heading is None else wrap(q[2] - heading)
        if self.goal_reached and (dist > 2.0 * tol or
                                  abs(err) > 2.0 * self.cfg.goal_heading_tolerance):
            self.goal_reached = False
            self.ctl.reset()  # from rest, with fresh gains
        if not self.goal_reached and self.elapsed(t) >= self.ref.duration and dist <= tol:
            if heading is None or self._turned(err, omega_sent, tau):
                self.goal_reached = True
                # Held at the goal (goal_hold heading): the path's goal heading, else the
                # direction it arrives in, so that a load along the last leg stays along
                # the wheels; the robot's own heading only where a reference has neither.
                self.hold_heading = next(
                    (h for h in (heading, self.ref.end_heading) if h is not None), q[2])
                self.hold_integral = 0.0
            else:
                return 'turning'
        return 'reached' if self.goal_reached else None

    def _hold_turn(self, heading, tau):
        """
        Turn rate (rad/s) that holds the goal's heading while the goal is held.

        A load with a yaw moment (a wet tyre) turns a robot on P wheel servos slowly away
        from the goal's heading, and a push along the last leg then slides it sideways
        out of the goal. A PI loop on the heading takes the moment (a P loop alone leaves
        the servo's give-way, measured 0.06 rad); its integral stops where the limits hold
        the turn back, and a deadband of a few times the odometry's heading noise keeps it
        from answering noise.
        """
        drift = wrap(heading - self.hold_heading)
        err = 0.0 if abs(drift) <= HOLD_DEADBAND else drift - math.copysign(HOLD_DEADBAND, drift)
        w = -(HOLD_GAIN * err + HOLD_GAIN_I * self.hold_integral)
        lim = self.ctl.limits
        if lim.omega_max <= 0.0 or abs(w) < lim.omega_max:
            self.hold_integral += err * tau
        return w

    def _turned(self, err, omega_sent, tau):
        """Tell whether a turn in place is done: within the heading tolerance, able to stop."""
        alpha = self.ctl.limits.alpha_max
        return abs(err) <= self.cfg.goal_heading_tolerance and (
            alpha <= 0.0 or abs(omega_sent) <= alpha * tau)

    def _aligning(self, t, q, tau, f_hat):
        """
        Turn in place to a new path's first heading when it is far from the robot's.

        As Nav2's rotate-to-heading: a path that starts more than reference.align_angle
        away from where a (slow) robot faces is turned to first, within the goal heading
        tolerance; its time starts once aligned. Returns the turning Step, or None.
        """
        err = wrap(self.align - q[2])
        sent = (self.ctl.v_prev, self.ctl.omega_prev)
        if not self.aligning:
            if abs(err) <= self.cfg.align_angle or abs(sent[0]) > 0.05:
                self.align = None  # close enough, or under way: the law follows it
                return None
            self.aligning = True
        elif self._turned(err, sent[1], tau):
            self.align, self.aligning = None, False
            return None
        v, omega = self._turn(err, tau, sent)
        self.model.send((v, omega))
        self.origin = t  # the path's time stands still while turning
        if self.progress is not None:
            self.progress.reset()
        return Step(v, omega, ALIGNING, None, f_hat, self.ref.sample(0.0))

    def _turn(self, err, tau, sent):
        """Turn in place by the heading error err (rad) within the limits: (v, omega)."""
        err = wrap(err)
        lim = self.ctl.limits
        # Proportional near the heading, and never faster than stops on it within the
        # angular acceleration limit: |omega| <= sqrt(2 alpha_max |err|).
        w = TURN_GAIN * abs(err)
        if lim.alpha_max > 0.0:
            w = min(w, math.sqrt(2.0 * lim.alpha_max * abs(err)))
        v, omega, _ = lim.apply(0.0, math.copysign(w, err), *sent, tau)
        self.ctl.hold(v, omega)
        return v, omega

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
        self.goal_reached = False
        self.align = reference.start_heading
        self.aligning = False

    def state_row(self, t, step):
        """
        Return the controller_state row (controller.STATE_FIELDS) of a Step at time t (s).

        The law's fields are NaN where it did not run (turning to a new path). xd, yd are
        the reference at the sample's own time (not the predicted one the law tracked),
        in the odometry frame as it is now, so that a recording pairs odometry and
        reference at the same stamp.
        """
        out, r = step.out, step.now or step.ref
        if out is None:
            law = [math.nan] * 11
            clipped = math.nan
        else:
            law = [*out.s, out.theta_d, out.thetad_dot, *out.K, *out.phase]
            clipped = float(out.clipped)
        pos = self.anchor.out_of(r.pos)
        return [t, *law, step.v, step.omega, *step.f_hat, pos[0], pos[1], clipped]

    # -- what an operator reads ----------------------------------------------------------
    def diagnostic_values(self, q=None, out=None):
        """
        Key-values for /diagnostics: counters, gains and phases, health, path progress.

        ``q`` (3,) the last odometry pose, for the path's cross-track error; ``out`` the
        last ControlOutput, for the per-channel phase, gain and |s|/eps.
        """
        ctl, h = self.ctl, self.health
        vals = {k: str(v) for k, v in self.watch.counts.items()}
        vals.update({f'loop_{k}': str(v) for k, v in self.counts.items()})
        vals.update(gain_caps=str(ctl.gain_caps), barrier_exits=str(ctl.barrier_exits),
                    velocity_clips=str(ctl.clips), position_error_m=f'{h.position_error:.4f}',
                    limited_share_1s=f'{h.share:.2f}', tracking=h.message)
        if hasattr(self.ref, 'progress') and q is not None:
            t = 0.0 if self.origin is None or self.last_t is None else self.elapsed(self.last_t)
            along, to_go = self.ref.progress(t)
            vals.update(path_along_m=f'{along:.3f}', path_to_go_m=f'{to_go:.3f}',
                        path_cross_track_m=f'{self.ref.cross_track(q):.4f}',
                        goal_reached=str(self.goal_reached))
        if self.progress is not None:
            pg = self.progress
            vals.update(progress_rate=f'{pg.r:.3f}', progress_lag_s=f'{pg.lag:.2f}',
                        progress_slowed_by=pg.why or 'nothing')
        if out is not None:
            for i, ch in enumerate(('x', 'y', 'theta')):
                vals[f'phase_{ch}'] = PHASE_NAMES[int(out.phase[i])]
                vals[f'K_{ch}'] = f'{out.K[i]:.4g}'
                vals[f's_over_eps_{ch}'] = f'{abs(out.s[i]) / self.cfg.eps:.3f}'
        return vals

    def status(self):
        """Return (level, message) of a running loop: health.OK/WARN/ERROR and why."""
        if self.jump_stopped is not None:
            return ERROR, self.jump_stopped
        if not self.enabled:
            return WARN, 'disabled'
        if self.ref.empty:
            return OK, 'waiting for a path on plan'
        if self.goal_reached:
            return OK, 'goal reached'
        level, message = self.health.level, self.health.message
        pg = self.progress
        if pg is not None and pg.lag > self.cfg.warn_lag and (
                pg.why or pg.r < 1.0):
            why = {'limits': 'the trajectory asks for more than the limits',
                   'error': 'the error is near eps (a disturbance beyond the limits?)'}.get(
                       pg.why, 'catching up')
            lag = f'{pg.lag:.1f} s behind schedule at rate {pg.r:.2f}: {why}'
            return max(level, WARN), lag if level == OK else f'{message}; {lag}'
        return level, message
