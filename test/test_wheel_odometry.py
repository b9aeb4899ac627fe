"""Odometry from the wheels (sim.odometry wheels): dead reckoning as diff_drive_controller."""

import math

from btsmc_ros import zoo
from btsmc_ros.core.wheel_odometry import make_odometer, WheelOdometry
import numpy as np
import pytest


def test_dead_reckoning_from_the_wheel_angles():
    odo = WheelOdometry([1.0, 2.0, 0.0], wheel_radius=0.1, track=0.5)
    odo.update(0.0, 0.0)
    q = odo.update(2 * math.pi, 2 * math.pi)  # a turn of both wheels: 2 pi r straight on
    assert q == pytest.approx([1.0 + 0.2 * math.pi, 2.0, 0.0])
    # The right wheel alone rolls 0.375 m: 0.375 / 0.5 = 0.75 rad of heading, and half
    # of it as travel along the midpoint heading.
    q = odo.update(2 * math.pi + 3.75, 2 * math.pi)
    ds, dth = 0.1 * 3.75 / 2.0, 0.1 * 3.75 / 0.5
    assert q == pytest.approx([1.0 + 0.2 * math.pi + ds * math.cos(dth / 2),
                               2.0 + ds * math.sin(dth / 2), dth])


def test_encoder_counts_quantise_the_angles():
    odo = WheelOdometry([0.0, 0.0, 0.0], wheel_radius=0.1, track=0.5, ticks=100)
    odo.update(0.0, 0.0)
    tick = 2 * math.pi / 100
    assert odo.update(0.9 * tick, 0.9 * tick)[0] == 0.0  # not a count yet
    assert odo.update(1.1 * tick, 1.1 * tick)[0] == pytest.approx(0.1 * tick)


def test_a_gyro_gives_the_heading_change():
    odo = WheelOdometry([0.0, 0.0, 0.0], wheel_radius=0.1, track=0.5)
    odo.update(0.0, 0.0, yaw=3.0)
    # The wheels say 0.75 rad, the gyro -0.1 (from 3.0 to 2.9): the gyro's is taken.
    q = odo.update(3.75, 0.0, yaw=2.9)
    assert q[2] == pytest.approx(-0.1)
    assert q[:2] == pytest.approx([0.1875 * math.cos(-0.05), 0.1875 * math.sin(-0.05)])


def test_a_robot_without_wheels_has_no_wheel_odometry():
    class Unicycle:
        q = np.zeros(3)
    with pytest.raises(ValueError, match='wheels'):
        make_odometer('wheels', Unicycle(), 0.1, 0.5)
    with pytest.raises(ValueError, match='odometry'):
        make_odometer('gps', Unicycle(), 0.1, 0.5)
    assert make_odometer('pose', Unicycle(), 0.1, 0.5)() == pytest.approx(np.zeros(3))


def _run(effect, dist, ctl):
    return zoo.run_one({'name': 't', 'effect': effect, 'rate_hz': 50.0,
                        'reference': 'circle', 'disturbance': dist, 'controller': ctl,
                        'seed': 0})


def test_what_the_wheels_see_and_what_they_do_not():
    # Calibrated and calm: the encoders follow the true pose to a fraction of a mm.
    calm = _run('all_wheels', 'none', 'real_robot')
    assert calm['max_error_m'] < 1e-3 and calm['odom_error_m'] < 1e-3
    # The zoo's tyres slide sideways under the push; the wheels do not turn for it, so
    # the odometry holds the reference while the robot is half a metre off.
    slid = _run('all_wheels', 'push', 'real_robot')
    assert slid['odom_error_m'] < 0.005 < 0.3 < slid['max_error_m']
    # Miscalibrated wheels drift: every law alike, the odometry on the reference.
    drift = _run('all_wheels_calib', 'none', 'real_robot')
    assert drift['odom_error_m'] < 1e-3 and drift['max_error_m'] > 0.3
    # The heading from a gyro: the track error no longer turns the pose, the radii's
    # 1 % scale error is left (a few mm on the 1 m circle).
    gyro = _run('all_wheels_gyro', 'none', 'real_robot')
    assert gyro['max_error_m'] < 0.02


def test_without_the_noise_floor_the_learned_load_shows():
    # Tyres that grip: the push loads the servos, which the encoders see. Without white
    # pose noise the preset is well inside integral action's error under the push
    # (docs/robustness.md "Odometry from the wheels": 0.8 against 2.5 mm).
    ours = _run('all_wheels_grip', 'push', 'real_robot')
    base = _run('all_wheels_grip', 'push', 'kanayama_i')
    assert ours['max_error_m'] <= 0.5 * base['max_error_m']
    lines = zoo.markdown_odometry([ours, base])
    assert '| all_wheels_grip | 50 | circle | push |' in lines


def test_the_command_path_is_identified_from_encoder_odometry():
    # No white pose noise to fit through: the known delay and lags come back to the ms
    # (docs/robustness.md "Odometry from the wheels"; with the 2 mm pose noise 24 / 46 /
    # 22 ms for the same robot).
    from btsmc_ros.core.excitation import Excitation
    from btsmc_ros.core.identification import identify
    from btsmc_ros.core.simulation import simulate_excitation
    p = zoo.excitation_params('all_wheels', 50.0, 0)
    ex = Excitation(zoo.IDENTIFY_DURATION, p['limits.v_max'], p['limits.omega_max'])
    found = identify(simulate_excitation(p, ex))
    assert found.delay == pytest.approx(0.020, abs=1e-3)
    assert found.v.lag == pytest.approx(0.050, abs=2e-3)
    omega_lag = 4 * 0.8 * 0.05 / (22.6 * 0.5 ** 2)  # 4 I T / (m b^2), 28 ms
    assert found.omega.lag == pytest.approx(omega_lag, abs=2e-3)
    assert not found.warnings
