"""
A path's goal and its turns in place: reached, held, turned to; a new path's first heading.

The law tracks positions: at rest its heading is free, so what a robot does at a path's
ends is decided here, outside the law (docs/method.md, section 6a). The tracking loop asks
`GoalKeeper` each sample and sends what it returns through the law's limits.
"""

from dataclasses import dataclass
import math

from .model import wrap

TURNING = 'turning to the goal heading'
ALIGNING = 'turning to the path'
GOAL = 'goal reached'  # zero sent, or with reference.goal_hold along / heading, the law's speed
TURN_GAIN = 2.0  # 1/s: heading error to turn rate at the goal
HOLD_GAIN = 2.0  # 1/s: heading drift to turn rate while a goal is held with its heading
HOLD_GAIN_I = 2.0  # 1/s^2: ... and its integral (zeta 0.71, w_n 1.4 rad/s)
HOLD_DEADBAND = 0.005  # rad of drift left alone there at most (2.5x the zoo's 2 mrad noise)
HOLD_DEADBAND_SD = 2.5  # ... and no more than this many of the heading's noise std devs
HOLD_AIM_MAX = 0.3  # rad: the most the held heading is aimed off the leg
HOLD_LOAD_AIM_MAX = 0.02  # rad: ... by the wheels' speed against a load (no-slip tyres: no use)
HOLD_SPEED_DEADBAND = 0.01  # m/s of speed that steers nothing (the law's noise at rest)


def _beyond(x, band):
    """Return x less a deadband of half-width band (0 inside it; its sign kept)."""
    return math.copysign(max(0.0, abs(x) - band), x)


@dataclass
class GoalSettings:
    """What the goal keeper reads of the parameters (reference.goal_*, align_angle)."""

    hold: str  # stop | along | heading
    tolerance: float  # m
    heading_tolerance: float  # rad
    align_angle: float  # rad: turn in place to a path's first heading past it
    steer: float = 0.0  # s/m^2: a held heading aimed back onto the last leg (hold_turn)


class GoalKeeper:
    """
    The goal of the reference being followed, and the turns in place at a path's ends.

    Parameters
    ----------
    settings : GoalSettings
    limits : limits.Limits
        The law's limits (shared, changed in place at run time): every turn keeps within
        them.

    """

    def __init__(self, settings, limits):
        self.cfg = settings
        self.limits = limits
        self.reached = False
        self.left = False  # the last check found the robot pushed off the goal
        self.hold_heading = 0.0
        self.hold_integral = 0.0  # rad s
        self.heading_set = False  # the held heading is the path's goal heading
        self.align = None  # a path's first heading, until turned to (or not needed)
        self.aligning = False

    def follow(self, reference):
        """Start on a new reference: no goal reached, its first heading still to check."""
        self.reached = self.left = False
        self.align = reference.start_heading
        self.aligning = False

    def check(self, ref, elapsed, q, tau, omega_sent):
        """
        Return where the robot is with ref's goal: None, 'turning' or 'reached'.

        The goal is reached once the profile is over (elapsed, the reference's own time in
        s, past its duration), the robot within the tolerance of it and, where the path
        sets a goal heading, within the heading tolerance of that (before: 'turning' in
        place to it, until the turn can stop within one sample's angular deceleration). A
        robot pushed off by more than twice a tolerance has left it (``left`` is True
        after that check): the law drives it back, from rest with fresh gains.
        """
        self.left = False
        goal = ref.goal
        if goal is None:
            return None
        dist = math.hypot(q[0] - goal[0], q[1] - goal[1])
        tol = self.cfg.tolerance
        heading = ref.goal_heading
        err = 0.0 if heading is None else wrap(q[2] - heading)
        if self.reached and (dist > 2.0 * tol or abs(err) > 2.0 * self.cfg.heading_tolerance):
            self.reached, self.left = False, True
        if not self.reached and elapsed >= ref.duration and dist <= tol:
            if heading is None or self.turned(err, omega_sent, tau):
                self.reached = True
                # Held at the goal (hold heading): the path's goal heading, else the
                # direction it arrives in, so that a load along the last leg stays along
                # the wheels; the robot's own heading only where a reference has neither.
                self.hold_heading = next(
                    (h for h in (heading, ref.end_heading) if h is not None), q[2])
                self.heading_set = heading is not None
                self.hold_integral = 0.0
            else:
                return 'turning'
        return 'reached' if self.reached else None

    @property
    def holds_moving(self):
        """Tell whether a held goal keeps the law's speed (settings.hold along or heading)."""
        return self.cfg.hold in ('along', 'heading')

    def hold_turn(self, heading, tau, offset=0.0, speed=0.0, yaw_load=0.0, heading_sd=None,
                  load_speed=0.0):
        """
        Turn rate (rad/s) that holds the goal's heading while the goal is held.

        A load with a yaw moment (a wet tyre) turns a robot on P wheel servos slowly away
        from the goal's heading, and a push along the last leg then slides it sideways
        out of the goal. A PI loop on the heading takes the moment (a P loop alone leaves
        the servo's give-way, measured 0.06 rad); its integral stops where the limits hold
        the turn back, and a deadband of a few times the odometry's heading noise keeps it
        from answering noise. The load the observer has learned on the heading is answered
        at once, as the law's feed-forward answers it (``yaw_load``): the integral starts
        from zero at the goal, and while it wound up to a wet tyre's moment the heading gave
        way for seconds, with a push along the leg sliding the robot sideways by that angle
        (the zoo's pushed path: 3.8 mm, 2.0 with it). Zero unless settings.hold is
        'heading'.

        Parameters
        ----------
        heading : float
            The robot's heading (rad).
        tau : float
            The sample interval (s).
        offset : float
            The robot's offset across the held heading from the goal (m, left positive):
            `lateral_offset`.
        speed : float
            The speed the robot moves at along its heading (m/s; negative backwards).
        load_speed : float
            The wheel speed that only holds the learned load (m/s: `tracking.load_speed`),
            which the robot's own speed leaves out.
        yaw_load : float
            The turn rate a load adds to the robot's (rad/s): the observer's f_hat[2].
        heading_sd : float or None
            The odometry heading's noise (rad, one standard deviation; the observer's
            estimate), or None (unknown): the deadband is HOLD_DEADBAND_SD of it, at most
            HOLD_DEADBAND. A heading left at rest inside the band walks a robot pushed
            along the leg sideways by the push's share across it; where the heading is
            measured cleanly (wheel odometry, a simulation without noise) there is no
            noise to keep out.

        Notes
        -----
        While the robot moves along the leg (a push it gives way to, the hold ringing on
        a slow servo) the held heading is aimed back toward the leg's line by
        -settings.steer speed offset (at most HOLD_AIM_MAX; the speed less
        HOLD_SPEED_DEADBAND): the sideways correction of Kanayama's law with the robot's
        own speed in place of the reference's, so it vanishes at rest. Without it a robot
        that arrives a few mm off keeps that offset, and one that rings along the leg with
        its heading off walks sideways. The offset then closes at steer speed^2 (1/s),
        capped at HOLD_GAIN: faster than the heading loop that carries the aim, it rings.

        At rest under a load along the leg (a push the wheels answer by turning against
        it, the tyres sliding) the wheels' own speed is the lever instead: the held robot
        moves across the leg at that speed times the heading's angle off the leg, so the
        aim takes load_speed in place of the robot's speed, at most HOLD_LOAD_AIM_MAX. Where
        the wheels do not turn against the load (a servo that holds it with its integral)
        or the tyres do not slide (they take the load's share across the heading) the aim
        turns the heading by that much to no effect: at a larger cap (0.07 rad seen)
        integral action's hold then rang along the leg on the zoo's gripping tyres. Where
        the path sets a goal heading no aim goes past half its tolerance (beyond twice the
        tolerance the goal counts as left).

        """
        if self.cfg.hold != 'heading':
            return 0.0
        speed = _beyond(speed, HOLD_SPEED_DEADBAND)
        cap = HOLD_AIM_MAX
        if not speed:  # at rest: the wheels' speed against the load steers (Notes)
            speed = _beyond(load_speed, HOLD_SPEED_DEADBAND)
            cap = HOLD_LOAD_AIM_MAX
        # The offset closes at steer v^2 (1/s); above HOLD_GAIN the heading loop that
        # carries the aim cannot follow it and the hold rings.
        steer = min(self.cfg.steer, HOLD_GAIN / speed ** 2) if speed else 0.0
        if self.heading_set:
            cap = min(cap, 0.5 * self.cfg.heading_tolerance)
        aim = max(-cap, min(cap, -steer * speed * offset))
        drift = wrap(heading - self.hold_heading - aim)
        band = HOLD_DEADBAND if heading_sd is None else min(HOLD_DEADBAND,
                                                            HOLD_DEADBAND_SD * heading_sd)
        err = _beyond(drift, band)
        w = -(HOLD_GAIN * err + HOLD_GAIN_I * self.hold_integral) - yaw_load
        if self.limits.omega_max <= 0.0 or abs(w) < self.limits.omega_max:
            self.hold_integral += err * tau
        return w

    def held_load(self, yaw_load=0.0):
        """
        Turn rate (rad/s) that holds only the load at the held goal: no heading measured.

        What `hold_turn` sends with its heading error at zero: the integral's share and the
        learned yaw load (rad/s). Zero unless settings.hold is 'heading'.
        """
        if self.cfg.hold != 'heading':
            return 0.0
        return -HOLD_GAIN_I * self.hold_integral - yaw_load

    def lateral_offset(self, goal, q):
        """Return q's offset (m) across the held heading from goal (x, y): left positive."""
        h = self.hold_heading
        return -math.sin(h) * (q[0] - goal[0]) + math.cos(h) * (q[1] - goal[1])

    def turned(self, err, omega_sent, tau):
        """Tell whether a turn in place is done: within the heading tolerance, able to stop."""
        alpha = self.limits.alpha_max
        return abs(err) <= self.cfg.heading_tolerance and (
            alpha <= 0.0 or abs(omega_sent) <= alpha * tau)

    def alignment(self, heading, tau, sent):
        """
        Turn in place to a new path's first heading when it is far from the robot's.

        As Nav2's rotate-to-heading: a path that starts more than align_angle away from
        where a (slow) robot faces is turned to first, within the heading tolerance.
        heading is the robot's (rad), sent the last (v, omega). Returns the turn's
        (v, omega), or None once aligned or when no turn is needed.
        """
        if self.align is None:
            return None
        err = wrap(self.align - heading)
        if not self.aligning:
            if abs(err) <= self.cfg.align_angle or abs(sent[0]) > 0.05:
                self.align = None  # close enough, or under way: the law follows it
                return None
            self.aligning = True
        elif self.turned(err, sent[1], tau):
            self.align, self.aligning = None, False
            return None
        return self.turn(err, tau, sent)

    def turn(self, err, tau, sent):
        """Turn in place by the heading error err (rad) within the limits: (v, omega)."""
        err = wrap(err)
        lim = self.limits
        # Proportional near the heading, and never faster than stops on it within the
        # angular acceleration limit: |omega| <= sqrt(2 alpha_max |err|).
        w = TURN_GAIN * abs(err)
        if lim.alpha_max > 0.0:
            w = min(w, math.sqrt(2.0 * lim.alpha_max * abs(err)))
        v, omega, _ = lim.apply(0.0, math.copysign(w, err), *sent, tau)
        return v, omega
