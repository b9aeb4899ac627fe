"""The goal keeper on its own: reached, left, held with its heading, turns in place."""

import math

from btsmc_ros.core.goal import (GoalKeeper, GoalSettings, HOLD_AIM_MAX, HOLD_DEADBAND,
                                 HOLD_DEADBAND_SD, HOLD_GAIN, HOLD_GAIN_I, HOLD_LOAD_AIM_MAX,
                                 HOLD_SPEED_DEADBAND, TURN_GAIN)
from btsmc_ros.core.limits import Limits
from btsmc_ros.core.path_reference import PathReference
import pytest


def _keeper(hold='heading', omega_max=1.0, alpha_max=2.0, steer=0.0):
    limits = Limits(v_max=0.5, omega_max=omega_max, a_max=1.0, alpha_max=alpha_max)
    return GoalKeeper(GoalSettings(hold=hold, tolerance=0.05, heading_tolerance=0.1,
                                   align_angle=0.785, steer=steer), limits)


L_PATH = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]


def test_reached_after_the_profile_within_the_tolerance_and_left_beyond_twice_it():
    ref = PathReference(L_PATH, speed=0.3)
    g = _keeper()
    g.follow(ref)
    at_goal = (2.0, 1.97, 1.5)
    # Within the tolerance before the profile has ended: not yet.
    assert g.check(ref, ref.duration - 0.1, at_goal, 0.02, 0.0) is None and not g.reached
    assert g.check(ref, ref.duration, at_goal, 0.02, 0.0) == 'reached'
    # Held: the last leg's direction (+y), not the heading the robot arrived with.
    assert g.hold_heading == pytest.approx(math.pi / 2, abs=1e-9)
    # Between one and two tolerances off it stays reached; beyond, it has left.
    assert g.check(ref, ref.duration + 1.0, (2.0, 2.08, 1.5), 0.02, 0.0) == 'reached'
    assert not g.left
    assert g.check(ref, ref.duration + 2.0, (2.0, 2.11, 1.5), 0.02, 0.0) is None
    assert g.left and not g.reached
    # A new reference starts with no goal reached.
    g.check(ref, ref.duration + 3.0, at_goal, 0.02, 0.0)
    g.follow(PathReference(L_PATH, speed=0.3))
    assert not g.reached and not g.left


def test_the_heading_deadband_is_no_wider_than_the_heading_noise_asks():
    """A cleanly measured heading is held inside the fixed band too; a noisy one is not."""
    drift = 0.6 * HOLD_DEADBAND
    assert _held(drift, None) == 0.0  # the noise unknown: the fixed band
    assert _held(drift, 0.004) == 0.0  # 2.5 x 4 mrad is wider: capped at the fixed band
    sd = 0.0004  # 0.4 mrad: a band of 1 mrad
    band = HOLD_DEADBAND_SD * sd
    assert _held(drift, sd) == pytest.approx(-HOLD_GAIN * (drift - band))
    assert _held(drift, 0.0) == pytest.approx(-HOLD_GAIN * drift)  # no noise: no band


def _held(drift, sd):
    g = _keeper()
    g.hold_heading = 0.0
    return g.hold_turn(drift, 0.02, heading_sd=sd)


def test_a_goal_heading_is_turned_to_before_the_goal_is_reached_and_then_held():
    ref = PathReference(L_PATH, speed=0.3, goal_heading=math.pi)
    g = _keeper()
    g.follow(ref)
    assert g.check(ref, ref.duration, (2.0, 2.0, 1.57), 0.02, 0.0) == 'turning'
    # Within the heading tolerance but turning faster than one sample can stop: not yet.
    assert g.check(ref, ref.duration, (2.0, 2.0, math.pi - 0.05), 0.02, 0.5) == 'turning'
    assert g.check(ref, ref.duration, (2.0, 2.0, math.pi - 0.05), 0.02, 0.01) == 'reached'
    assert g.hold_heading == pytest.approx(math.pi)


def test_the_heading_hold_is_a_pi_loop_beyond_the_deadband():
    g = _keeper()
    g.hold_heading = 0.0
    assert g.hold_turn(HOLD_DEADBAND * 0.9, 0.02) == 0.0 and g.hold_integral == 0.0
    drift, tau = 0.05, 0.02
    err = drift - HOLD_DEADBAND
    assert g.hold_turn(drift, tau) == pytest.approx(-HOLD_GAIN * err)
    assert g.hold_integral == pytest.approx(err * tau)
    assert g.hold_turn(drift, tau) == pytest.approx(-(HOLD_GAIN * err + HOLD_GAIN_I * err * tau))
    # At the turn-rate limit the integral is held (no wind-up).
    g = _keeper(omega_max=0.05)
    g.hold_turn(0.5, tau)
    assert g.hold_integral == 0.0
    # 'along' never turns.
    g = _keeper(hold='along')
    assert g.hold_turn(0.5, tau) == 0.0


def test_the_heading_hold_answers_the_learned_yaw_load_at_once():
    g = _keeper()
    g.hold_heading = 0.0
    # On the held heading, a learned yaw drift of 0.06 rad/s is turned against at once
    # (the integral still at zero); beyond the deadband the PI loop adds to it.
    assert g.hold_turn(0.0, 0.02, yaw_load=0.06) == pytest.approx(-0.06)
    assert g.hold_integral == 0.0
    drift = 0.05
    w = g.hold_turn(drift, 0.02, yaw_load=0.06)
    assert w == pytest.approx(-(HOLD_GAIN * (drift - HOLD_DEADBAND) + 0.06))
    # The turn-rate limit counts the whole turn: past it the integral is held.
    g = _keeper(omega_max=0.1)
    g.hold_turn(drift, 0.02, yaw_load=0.06)
    assert g.hold_integral == 0.0
    # 'along' does not turn, whatever the load.
    assert _keeper(hold='along').hold_turn(drift, 0.02, yaw_load=0.06) == 0.0


def test_the_held_heading_is_aimed_back_onto_the_leg_as_the_robot_moves_along_it():
    g = _keeper(steer=300.0)
    g.hold_heading = math.pi / 2  # the last leg runs along +y
    goal = (2.0, 2.0)
    # Left of a leg along +y is -x.
    assert g.lateral_offset(goal, (1.99, 2.3, 0.0)) == pytest.approx(0.01)
    assert g.lateral_offset(goal, (2.004, 1.7, 0.0)) == pytest.approx(-0.004)
    tau, h = 0.02, math.pi / 2
    # At rest it holds the leg's heading, whatever the offset (nothing to steer with).
    assert g.hold_turn(h, tau, 0.01, 0.0) == 0.0
    # ... or at a speed within the deadband (the noise of the law's speed at rest).
    assert g.hold_turn(h, tau, 0.01, 0.9 * HOLD_SPEED_DEADBAND) == 0.0
    # 5 mm left, moving forward at 0.05 m/s: aimed 300 x (0.05 - deadband) x 0.005 rad to
    # the right, so the robot turns right; backwards the other way (its rear swings in).
    v = 0.05 - HOLD_SPEED_DEADBAND
    aim = 300.0 * v * 0.005
    err = aim - HOLD_DEADBAND
    assert g.hold_turn(h, tau, 0.005, 0.05) == pytest.approx(-HOLD_GAIN * err)
    g.hold_integral = 0.0
    assert g.hold_turn(h, tau, 0.005, -0.05) == pytest.approx(HOLD_GAIN * err)
    # Already turned to the aim: no turn.
    g.hold_integral = 0.0
    assert g.hold_turn(h - aim, tau, 0.005, 0.05) == 0.0
    # Faster, the offset would close quicker than the heading loop turns (300 v^2 above
    # HOLD_GAIN 1/s): the aim's gain is capped to HOLD_GAIN / v, 2 / 0.29 x 0.005 rad at
    # 0.3 m/s rather than 300 x 0.29 x 0.005.
    v = 0.3 - HOLD_SPEED_DEADBAND
    aim = HOLD_GAIN / v * 0.005
    assert aim < 300.0 * v * 0.005 / 10
    assert g.hold_turn(h - aim, tau, 0.005, 0.3) == 0.0
    assert g.hold_turn(h, tau, 0.005, 0.3) == pytest.approx(-HOLD_GAIN * (aim - HOLD_DEADBAND))
    g.hold_integral = 0.0
    # Far off and fast: aimed no further than HOLD_AIM_MAX.
    assert g.hold_turn(h - HOLD_AIM_MAX, tau, 0.1, 0.5) == 0.0
    # steer 0: the leg's heading only.
    g = _keeper(steer=0.0)
    g.hold_heading = h
    assert g.hold_turn(h, tau, 0.005, 0.1) == 0.0


def test_at_rest_under_a_load_the_wheels_speed_against_it_steers_the_held_heading():
    """A push along the leg, held by the wheels turning against it: their speed steers."""
    g = _keeper(steer=300.0)
    h = math.pi / 2  # the last leg runs along +y
    g.hold_heading = h
    tau, load = 0.02, -0.089  # the wheels run back at 89 mm/s against a push along +y
    # 0.5 mm left of the leg, at rest: aimed 300 x (-(0.089 - deadband)) x 0.0005 rad, so
    # that the backward wheel speed carries the robot right, onto the leg.
    v = -(0.089 - HOLD_SPEED_DEADBAND)
    aim = -300.0 * v * 0.0005
    assert aim == pytest.approx(0.01185)
    assert g.hold_turn(h, tau, 0.0005, 0.0, load_speed=load) == pytest.approx(
        -HOLD_GAIN * (-aim + HOLD_DEADBAND))
    g.hold_integral = 0.0
    assert g.hold_turn(h + aim, tau, 0.0005, 0.0, load_speed=load) == 0.0
    # 2 mm off would aim 0.047 rad: no further than HOLD_LOAD_AIM_MAX (tyres that do not
    # slide make the aim useless).
    assert g.hold_turn(h + HOLD_LOAD_AIM_MAX, tau, 0.002, 0.0, load_speed=load) == 0.0
    # A load within the speed deadband steers nothing; nor does it while the robot moves
    # along the leg (its own speed steers then, up to HOLD_AIM_MAX).
    assert g.hold_turn(h, tau, 0.002, 0.0, load_speed=0.9 * HOLD_SPEED_DEADBAND) == 0.0
    moving = g.hold_turn(h, tau, 0.005, 0.05, load_speed=load)
    g.hold_integral = 0.0
    assert moving == g.hold_turn(h, tau, 0.005, 0.05)
    g.hold_integral = 0.0
    # Where the path sets a goal heading, aimed no further than half its tolerance (0.05
    # rad here: twice the tolerance leaves the goal).
    g.heading_set = True
    cap = 0.5 * g.cfg.heading_tolerance
    assert g.hold_turn(h - cap, tau, 0.1, 0.5) == 0.0
    g.heading_set = False
    assert g.hold_turn(h - cap, tau, 0.1, 0.5) != 0.0


def test_turns_in_place_stop_on_the_heading_within_the_angular_deceleration():
    g = _keeper(omega_max=10.0, alpha_max=1.0)
    tau = 0.02
    # Far off: no faster than stops on the heading, sqrt(2 alpha |e|) = 2 rad/s for 2 rad
    # (proportional would be 4); sent at that rate already, so the rate limit is not what
    # bounds it.
    v, omega = g.turn(2.0, tau, (0.0, 2.0))
    assert v == 0.0 and omega == pytest.approx(math.sqrt(2.0 * 1.0 * 2.0))
    # Near: proportional, TURN_GAIN |e|; the other way round for a negative error.
    v, omega = g.turn(-0.02, tau, (0.0, -0.04))
    assert omega == pytest.approx(-TURN_GAIN * 0.02)


def test_a_path_is_turned_to_first_only_from_rest_and_when_far_off():
    ref = PathReference([[0.0, 0.0], [0.0, 2.0]], speed=0.3)  # starts along +y
    g = _keeper()
    g.follow(ref)
    assert g.alignment(0.0, 0.02, (0.2, 0.0)) is None and g.align is None  # under way
    g.follow(ref)
    assert g.alignment(1.2, 0.02, (0.0, 0.0)) is None  # within align_angle of +y
    g.follow(ref)
    v, omega = g.alignment(0.0, 0.02, (0.0, 0.0))
    assert g.aligning and v == 0.0 and omega > 0.0
    # Done once within the heading tolerance and able to stop.
    assert g.alignment(math.pi / 2 - 0.05, 0.02, (0.0, 0.01)) is None
    assert not g.aligning and g.align is None
