"""The real-robot law's parts and the strong baseline (Kanayama with integral action)."""

import math

from btsmc_ros import zoo
from btsmc_ros.core.barrier_gain import FixedGain
from btsmc_ros.core.baselines import Kanayama, KanayamaIntegral, scheduled_gains
from btsmc_ros.core.controller import BarrierSMC
from btsmc_ros.core.limits import Limits
from btsmc_ros.core.model import wrap
from btsmc_ros.core.observer import LearningObserver, to_body, to_world
from btsmc_ros.core.references import ReferenceSample
import numpy as np
import pytest

TAU = 0.02


def _turning_robot_with_speed_loss(frame, loss=0.1, seconds=30.0):
    """Drive (0.3 m/s, 0.4 rad/s) with wheels that give `loss` m/s less; return the errors."""
    obs = LearningObserver([2.0] * 3, [0.1] * 3, [0.05] * 3, 1.0, frame=frame)
    q = np.zeros(3)
    u = (0.3, 0.4)
    obs.update(q, u, TAU)
    errs = []
    for _ in range(int(seconds / TAU)):
        # Exact arc of the true motion: speed u0 - loss, turn rate u1.
        v, w = u[0] - loss, u[1]
        th = q[2]
        q = q + np.array([v / w * (math.sin(th + w * TAU) - math.sin(th)),
                          -v / w * (math.cos(th + w * TAU) - math.cos(th)), w * TAU])
        q[2] = wrap(q[2])
        f_hat = obs.update(q, u, TAU)
        truth = to_world([-loss, 0.0, 0.0], q[2])
        errs.append(np.hypot(*(f_hat[:2] - truth[:2])))
    return np.array(errs)


def test_body_and_world_rotations_are_inverse():
    v = np.array([0.3, -0.2, 0.1])
    for th in (0.0, 1.0, -2.5):
        assert to_world(to_body(v, th), th) == pytest.approx(v)
    assert to_body([1.0, 0.0, 0.0], math.pi / 2) == pytest.approx([0.0, -1.0, 0.0])


def test_body_frame_learning_follows_a_speed_loss_on_a_turning_robot():
    # The loss is constant in the robot's frame and turns at 0.4 rad/s in the world's: the
    # world-frame observer lags it for ever; the body-frame one settles on it.
    body = _turning_robot_with_speed_loss('body')[-500:]
    world = _turning_robot_with_speed_loss('world')[-500:]
    assert body.max() < 0.002
    assert world.max() > 10 * body.max()
    with pytest.raises(ValueError, match='frame'):
        LearningObserver(1.0, 1.0, 1.0, 1.0, frame='map')


def _smc(**kw):
    return BarrierSMC([FixedGain(K_a0=1e-9) for _ in range(3)], 'sat', 0.05, None,
                      theta_d='smooth', k_p=2.0, k_theta=2.0, **kw)


def _ref(pos=(0.0, 0.0), vel=(0.2, 0.0)):
    return ReferenceSample(0.0, np.array(pos, float), np.array(vel, float), np.zeros(2))


def test_split_puts_the_along_heading_part_of_f_hat_into_v_only():
    q = np.array([0.0, 0.0, 0.0])
    f_along = np.array([-0.15, 0.0, 0.0])  # the wheels lose 0.15 m/s along the heading
    plain = _smc().compute(q, _ref(), np.zeros(3), TAU)
    split = _smc(split=True).compute(q, _ref(), f_along, TAU)
    # Heading untouched, v raised by the loss: 0.2 + 0.15.
    assert split.theta_d == pytest.approx(plain.theta_d, abs=1e-12)
    assert split.v == pytest.approx(0.35)
    # A sideways part still turns the heading: against 0.05 m/s of slip to the left.
    slip = _smc(split=True).compute(q, _ref(), np.array([0.0, 0.05, 0.0]), TAU)
    assert slip.theta_d == pytest.approx(math.atan2(-0.05, 0.2))


def test_along_floor_keeps_the_heading_when_the_robot_is_ahead():
    # 0.15 m ahead of the reference: k_p s = 0.3 m/s against a 0.2 m/s reference.
    q = np.array([0.15, 0.0, 0.0])
    free = _smc(reverse=False).compute(q, _ref(), np.zeros(3), TAU)
    held = _smc(reverse=False, along_floor=0.5).compute(q, _ref(), np.zeros(3), TAU)
    assert abs(wrap(free.theta_d)) == pytest.approx(math.pi)  # would turn round
    assert held.theta_d == pytest.approx(0.0)                 # keeps facing the path
    assert held.v == pytest.approx(0.2 - 0.3)  # slows (backs) through v alone


def test_stop_fade_keeps_the_heading_on_a_path_as_it_stops():
    # 3 mm to the left of a reference that is stopping (0.02 m/s): w = (0.02, -k_p e),
    # below SPEED_FLOOR, so the tangent is blended in by 0.05 - |w|. Without the fade the
    # heading turns 0.12 rad toward the path; with it the sideways part is scaled by
    # max(0.02, |w|) / 0.2, a tenth.
    q = np.array([0.0, 0.003, 0.0])
    ref = _ref(vel=(0.02, 0.0))
    free = _smc(stop_fade=0.2)
    free.to_rest = False
    faded = _smc(stop_fade=0.2)
    faded.to_rest = True
    a = free.compute(q, ref, np.zeros(3), TAU).theta_d
    b = faded.compute(q, ref, np.zeros(3), TAU).theta_d
    w = math.hypot(0.02, 2.0 * 0.003)
    along = 0.02 + 0.05 - w
    assert a == pytest.approx(-math.atan2(2.0 * 0.003, along), rel=1e-9)
    assert b == pytest.approx(-math.atan2(w / 0.2 * 2.0 * 0.003, along), rel=1e-9)
    # Far off the path (0.3 m: |w| = 0.6 m/s above stop_fade), the robot is turned
    # toward it as before: a goal it was pushed off is driven back to.
    far = np.array([0.0, 0.3, 0.0])
    assert faded.compute(far, ref, np.zeros(3), TAU).theta_d == pytest.approx(
        _smc().compute(far, ref, np.zeros(3), TAU).theta_d, abs=1e-12)
    # At speed the fade does nothing.
    fast = _smc(stop_fade=0.2)
    fast.to_rest = True
    assert fast.compute(q, _ref(vel=(0.3, 0.0)), np.zeros(3), TAU).theta_d == pytest.approx(
        _smc().compute(q, _ref(vel=(0.3, 0.0)), np.zeros(3), TAU).theta_d, abs=1e-12)


def test_scheduled_gains_place_the_lateral_loop():
    k_x, k_y, k_th = scheduled_gains(2.5, 0.7, 0.2, 0.1)
    assert (k_x, k_y, k_th) == pytest.approx((3.5, 156.25, 17.5))
    # e'' + v^2 k_th e' + v^2 k_y e = 0 has w_n^2 = v^2 k_y and 2 zeta w_n = v k_th
    assert math.sqrt(0.2 ** 2 * k_y) == pytest.approx(2.5)
    assert scheduled_gains(2.5, 0.7, 0.01, 0.1) == scheduled_gains(2.5, 0.7, 0.1, 0.1)


def _line_run(law, loss=0.1, seconds=20.0):
    """Track a line at 0.3 m/s losing `loss` m/s of speed; return the final |e|."""
    q = np.zeros(3)
    for k in range(int(seconds / TAU)):
        t = k * TAU
        r = ReferenceSample(t, np.array([0.3 * t, 0.0]), np.array([0.3, 0.0]), np.zeros(2))
        out = law.compute(q, r, np.zeros(3), TAU)
        v = out.v - loss
        q = q + TAU * np.array([v * math.cos(q[2]), v * math.sin(q[2]), out.omega])
    return math.hypot(q[0] - 0.3 * seconds, q[1])


def test_integral_action_removes_a_constant_speed_loss():
    plain = _line_run(Kanayama(k_x=3.5, k_y=156.0, k_th=17.5))
    integral = _line_run(KanayamaIntegral(bandwidth=2.5, zeta=0.7, k_i=2.0))
    assert plain == pytest.approx(0.1 / 3.5, rel=0.02)  # P only: e = loss / k_x
    assert integral < 1e-4


def test_integral_sliding_surface_removes_a_constant_speed_loss():
    from btsmc_ros.core.factory import make_controller
    from btsmc_ros.core.params import load_preset
    p = load_preset('diff_drive_robot', {'limits.v_max': 0.0, 'limits.a_max': 0.0,
                                         'limits.omega_max': 0.0, 'limits.alpha_max': 0.0})
    plain = _line_run(make_controller({**p, 'control.k_i': 0.0}))
    integral = _line_run(make_controller(p))
    # Without it the loss is held off by k_p and the layer's slope (2 + 2 1/s at most).
    assert plain > 0.1 / (p['control.k_p'] + p['switching.max_slope']) * 0.9
    assert integral < 1e-3 and integral < 0.05 * plain


def test_integral_is_bounded_and_held_while_limited():
    law = KanayamaIntegral(limits=Limits(v_max=0.1), k_i=5.0, i_max=0.2)
    far = ReferenceSample(0.0, np.array([10.0, 0.0]), np.array([0.3, 0.0]), np.zeros(2))
    law.compute(np.zeros(3), far, np.zeros(3), TAU)
    assert law.limited
    z = law.z.copy()
    for _ in range(100):
        law.compute(np.zeros(3), far, np.zeros(3), TAU)
    assert law.z == pytest.approx(z)  # frozen: every command hit v_max
    free = KanayamaIntegral(k_i=5.0, i_max=0.2)
    for _ in range(500):
        free.compute(np.zeros(3), far, np.zeros(3), TAU)
    assert np.hypot(*free.z) == pytest.approx(0.2)


def test_the_integral_takes_its_path_gain_on_a_path_and_leaves_the_noise_out():
    law = _smc(k_i=2.0, k_i_path=1.0, i_max=1.0)
    ref = ReferenceSample(0.0, np.array([0.01, -0.02]), np.array([0.3, 0.0]), np.zeros(2))
    q = np.zeros(3)
    law.compute(q, ref, np.zeros(3), TAU)
    assert law.z == pytest.approx(TAU * 2.0 * np.array([0.01, -0.02]))
    law.reset()
    law.to_rest = True  # a path: k_i_path
    law.compute(q, ref, np.zeros(3), TAU)
    assert law.z == pytest.approx(TAU * 1.0 * np.array([0.01, -0.02]))
    # With the odometry's noise given (control.i_state filtered), the pose less it.
    law.reset()
    law.to_rest = False
    law.i_noise = np.array([0.004, 0.001])
    law.compute(q, ref, np.zeros(3), TAU)
    assert law.z == pytest.approx(TAU * 2.0 * np.array([0.014, -0.019]))
    # -1: k_i on paths too; the baseline takes the noise out the same way.
    assert _smc(k_i=2.0).k_i_path == 2.0
    base = KanayamaIntegral(k_i=2.0, i_max=1.0)
    base.i_noise = np.array([0.004, 0.001])
    base.compute(q, ref, np.zeros(3), TAU)
    assert base.z == pytest.approx(TAU * 2.0 * np.array([0.014, -0.019]))


def _zoo(effect, disturbance, controller, seed=0, reference='circle'):
    return zoo.run_one({'name': 't', 'effect': effect, 'rate_hz': 50.0,
                        'reference': reference, 'disturbance': disturbance,
                        'controller': controller, 'seed': seed})['max_error_m']


def _worst(controller, reference, disturbance, effect='all', seeds=range(3)):
    """Return the worst of the seeds' max position error (m) of one zoo cell, 50 Hz."""
    return max(_zoo(effect, disturbance, controller, seed, reference) for seed in seeds)


def test_the_filtered_integral_passes_less_odometry_noise_to_the_robot():
    # The calm lemniscate of the tuned robot (2 mm odometry noise): integrated with the
    # noise, k_i 2 wanders (worst of three seeds: 1.97 mm at k_i 2, 1.91 at k_i 1); with
    # the innovation's white part left out, 1.60 mm.
    filtered = _worst('real_robot', 'lemniscate', 'none')
    raw = _worst('real_robot@control.i_state=measured', 'lemniscate', 'none')
    assert filtered < 0.9 * raw and filtered < 0.0018


def test_the_along_track_learning_waits_for_a_clearer_load():
    # observer.load_z [2, 1, 1]: the speed channel learns at the full rate only once the
    # innovation's mean stands 2 standard deviations out. The tuned robot's calm circle,
    # worst of three seeds: 1.60 mm against 1.76 at [1, 1, 1]; its pushed circle the same
    # (2.25 mm both, the push is sideways). With the share held after a load
    # (observer.load_hold): 1.48 against 1.58, pushed 2.30 both.
    before = 'real_robot@observer.load_z=[1 1 1]'
    assert _worst('real_robot', 'circle', 'none') < 0.95 * _worst(before, 'circle', 'none')
    assert _worst('real_robot', 'circle', 'push') < 1.03 * _worst(before, 'circle', 'push')


def test_the_learning_share_is_held_after_a_load_on_trajectories_only():
    # observer.load_hold 0.5 s: the tuned robot's calm circle, worst of three seeds, 1.48 mm
    # against 1.60 with the share falling back at once, the pushed circle 2.30 against 2.25
    # (docs/robustness.md "The learning share held after a load"); on a path the hold is off
    # (load_hold_paths false), so a path run is the same (to rounding: a run is not
    # bit-reproducible across processes, 3e-16 m measured).
    before = 'real_robot@observer.load_hold=0'
    assert _worst('real_robot', 'circle', 'none') < 0.95 * _worst(before, 'circle', 'none')
    assert _worst('real_robot', 'circle', 'push') < 1.05 * _worst(before, 'circle', 'push')
    path = _zoo('all', 'push', 'real_robot', reference='path')
    assert path == pytest.approx(_zoo('all', 'push', before, reference='path'), abs=1e-12)
    held = _zoo('all', 'push', 'real_robot@observer.load_hold_paths=true', reference='path')
    assert abs(held - path) > 1e-6  # 0.1 mm measured: the option reaches the path run


def test_a_load_is_learned_faster_behind_a_quick_servo_on_trajectories_only():
    # observer.fast_gain 1.5 while the fitted delay + speed lag is within 10 periods (0.2 s):
    # the tuned robot's pushed lemniscate, worst of three seeds, 2.91 mm against 3.41 as tuned
    # (docs/robustness.md "A load learned faster behind a quick servo"). Behind a 250 ms
    # servo the fit settles past the fade and the run is the one as tuned; on a path the
    # schedule is off.
    before = 'real_robot@observer.fast_gain=1'
    assert _worst('real_robot', 'lemniscate', 'push') < \
        0.92 * _worst(before, 'lemniscate', 'push')
    for effect, reference in (('all_servo250', 'circle'), ('all', 'path')):
        got = _zoo(effect, 'push', 'real_robot', reference=reference)
        assert got == pytest.approx(_zoo(effect, 'push', before, reference=reference),
                                    abs=1e-12)


def test_real_robot_preset_against_the_strong_baseline_on_a_slow_servo():
    # docs/robustness.md: a 100 ms servo under the 40 N push was 168 mm (the preset before
    # the body frame, the split and the floor) against this baseline's 7.5 mm; 2.9 mm worst
    # of three seeds with the integral surface.
    ours = _zoo('all_servo100', 'push', 'real_robot')
    base = _zoo('all_servo100', 'push', 'kanayama_i')
    assert ours <= 0.004 and ours <= 0.5 * base
    calm = _zoo('all_servo100', 'none', 'real_robot')
    assert calm <= 0.003 and calm <= 1.5 * _zoo('all_servo100', 'none', 'kanayama_i')


def test_calm_learning_rate_lowers_the_noise_floor():
    # docs/robustness.md "A calmer learning rate": with 2 mm odometry noise and no load,
    # learning at the full rate moves the robot by the noise it learns. Over three seeds of
    # the calm lemniscate the mean was 1.49 mm at calm_gain 0.25 against 1.70 at the full
    # rate (no_calm_gain) and integral action's 1.67. With the integral of both fed the
    # pose less its noise (control.i_state): 1.47 against 1.66, integral action 1.45 (1.67
    # integrating the noise); with the along-track learning waiting for a clearer load
    # (observer.load_z): 1.35 against integral action's 1.44 (1.48 at load_z [1, 1, 1]);
    # with the share held after a load (observer.load_hold): 1.34 against 1.43.
    def mean(controller):
        return np.mean([zoo.run_one({'name': 't', 'effect': 'all', 'rate_hz': 50.0,
                                     'reference': 'lemniscate', 'disturbance': 'none',
                                     'controller': controller, 'seed': s})['max_error_m']
                        for s in range(3)])
    ours = mean('real_robot')
    assert ours < 0.95 * mean('no_calm_gain')
    assert ours < mean('kanayama_i')
    assert ours < 0.95 * mean('kanayama_i@control.i_state=measured')


def test_zoo_seeds_change_the_noise_and_are_aggregated():
    recs = [zoo.run_one(r) for r in zoo.plan(['all'], [50.0], ['circle'], ['none'],
                                             ['kanayama_i'], seeds=(0, 1, 2))]
    errs = [r['max_error_m'] for r in recs]
    assert len(set(errs)) == 3  # three noise draws
    a = zoo.aggregate(recs)[('all', 50.0, 'circle', 'none', 'kanayama_i')]
    assert a['seeds'] == 3 and a['worst_m'] == max(errs)
    assert a['median_m'] == pytest.approx(sorted(errs)[1])


def _pushed_robot(push=(-40.0, 40.0, 0.0), **kw):
    """Drive a diff drive at 0.2 m/s for 10 s, pushed 40 N back and 40 N sideways."""
    from btsmc_ros.core.disturbances import NoDisturbance
    from btsmc_ros.core.robots import DiffDriveRobot
    robot = DiffDriveRobot([0.0, 0.0, 0.0], NoDisturbance(), servo_time_constant=0.15,
                           lateral_damping=1000.0, push=push, **kw)
    for k in range(500):  # 10 s
        robot.step(0.02 * k, (0.2, 0.0), 0.02)
    return robot


def test_plant_pi_servo_and_gripping_tyres():
    p_only = _pushed_robot()
    # A P servo loses F T / m of speed: 40 N x 0.15 s / 22.6 kg.
    assert p_only.v == pytest.approx(0.2 - 40.0 * 0.15 / 22.6, abs=2e-3)
    assert p_only.v_lat == pytest.approx(40.0 / 1000.0, abs=1e-3)  # slides sideways
    pi = _pushed_robot(servo_integral=0.3, lateral_static=155.0)
    assert pi.v == pytest.approx(0.2, abs=2e-3)  # the integral wins the speed back
    assert pi.v_lat == 0.0  # 40 N is below what the tyres hold
    rolling = _pushed_robot(push=(0.0, 0.0, 0.0), coulomb=0.25)
    # Rolling resistance is one more load on a P servo: 2 x 0.25 N m / 0.1 m = 5 N.
    assert rolling.v == pytest.approx(0.2 - 5.0 * 0.15 / 22.6, abs=2e-3)


def test_k_lat_acts_across_the_path_only():
    """control.k_lat: the gain that turns the heading onto the path; k_p stays along it."""
    from btsmc_ros.core.factory import make_controller
    from btsmc_ros.core.params import load_preset
    p = {**load_preset('diff_drive_robot'), 'control.k_lat_paths': False,
         'control.k_lat_lag': 0.0}
    ref = ReferenceSample(0.0, np.zeros(2), np.array([0.3, 0.0]), np.zeros(2))
    out = {}
    for k_lat in (-1.0, 1.5, 3.0):
        for name, q in (('across', [0.0, -0.01, 0.0]), ('along', [-0.01, 0.0, 0.0])):
            c = make_controller({**p, 'control.k_lat': k_lat, 'control.k_i': 0.0})
            out[k_lat, name] = c.compute(np.array(q), ref, np.zeros(3), TAU)
    for k_lat in (1.5, 3.0):
        # 1 cm to the right of a path along +x: the heading turns left by atan(k_lat e / v).
        assert out[k_lat, 'across'].theta_d == pytest.approx(math.atan2(k_lat * 0.01, 0.3))
        # 1 cm behind: nothing to turn, and the same speed whatever k_lat.
        assert out[k_lat, 'along'].theta_d == pytest.approx(0.0, abs=1e-12)
        assert out[k_lat, 'along'].v == out[-1.0, 'along'].v
    assert out[1.5, 'across'].v == out[-1.0, 'across'].v  # -1: k_p, which is 1.5
    assert out[1.5, 'across'].theta_d == out[-1.0, 'across'].theta_d


def _path(effect, disturbance, over):
    run = {'effect': effect, 'rate_hz': 50.0, 'reference': 'path', 'disturbance': disturbance,
           'controller': 'real_robot', 'seed': 0}
    return zoo.run_one(run, overrides=over)['max_error_m']


def test_k_lat_brings_a_path_in_closer_and_its_schedule_keeps_a_slow_servo_calm():
    # k_lat 2 across a path: the 150 ms PI servo's pushed L path arrives with less of the
    # corner's cross-track offset (measured 2.4 against 4.1 mm at k_p).
    assert _path('all_pi_servo150', 'push', {}) < 0.7 * _path(
        'all_pi_servo150', 'push', {'control.k_lat': -1.0})
    # Behind a 300 ms servo the fitted response time lowers it to k_p; k_lat 2 fixed rang
    # (measured 1.9 against 12.6 mm).
    slow = {'robot.servo_time_constant': 0.3}
    scheduled = _path('all', 'none', slow)
    assert scheduled < 0.003
    assert _path('all', 'none', {**slow, 'control.k_lat_lag': 0.0}) > 3 * scheduled


def test_the_held_goal_is_steered_back_onto_the_last_leg():
    # Behind the underdamped 250 ms PI servo the pushed L arrives 8 mm across the last leg
    # and rings along it while held; held on the leg's heading it stayed off (measured 6.9
    # mm), aimed back onto the leg as it rings it comes in (1.6; integral action 1.5).
    steered = _path('all_pi_servo250', 'push', {})
    assert steered < 0.003
    assert steered < 0.5 * _path('all_pi_servo250', 'push', {'reference.goal_steer': 0.0})


@pytest.mark.parametrize('path, turn_lag, k_lat', [
    (False, 0.05, 1.5),    # a trajectory: k_p
    (True, 0.05, 2.0),     # a path behind a quick servo: k_lat
    (True, 0.125, 1.6),    # 0.2 s / 0.125 s
    (True, 0.16, 1.5),     # 0.2 / 0.16 = 1.25, below k_p: k_p
    (True, 0.3, 1.5)])
def test_k_lat_on_a_path_falls_to_k_p_as_the_turn_lag_grows(path, turn_lag, k_lat):
    """The preset's k_lat 2 on paths only, lowered to k_lat_lag / turn_lag, not below k_p."""
    from btsmc_ros.core.factory import make_controller
    from btsmc_ros.core.params import load_preset
    p = load_preset('diff_drive_robot')
    assert (p['control.k_p'], p['control.k_lat'], p['control.k_lat_lag'],
            p['control.k_lat_paths']) == (1.5, 2.0, 0.2, True)
    c = make_controller({**p, 'control.k_i': 0.0, 'control.k_i_path': 0.0,
                         'control.stop_fade': 0.0})
    c.to_rest, c.turn_lag = path, turn_lag
    ref = ReferenceSample(0.0, np.zeros(2), np.array([0.3, 0.0]), np.zeros(2))
    out = c.compute(np.array([0.0, -0.01, 0.0]), ref, np.zeros(3), TAU)
    assert c.k_lat_now == pytest.approx(k_lat)
    assert out.theta_d == pytest.approx(math.atan2(k_lat * 0.01, 0.3))


def test_the_pose_share_follows_what_the_fitted_delay_is(monkeypatch):
    # docs/method.md 6.8: a 250 ms PI servo (integral time 0.25 s) and 160 ms of dead time
    # both fit as 0.12-0.15 s of delay. Behind the servo the command model's prediction is
    # right and takes the share (over the last 20 s a mean of 0.98, dipping to 0.57 with the
    # learning share held after a load, 0.65 without; calm circle 1.75 mm against 4.1 in the
    # feedforward form); behind the dead time, under a push that turns
    # in the robot's frame, the disturbance estimate it carries is not (0.20-0.55; 2.50
    # against 2.47 mm).
    from btsmc_ros.core.tracking import TrackingLoop
    seen = []
    step = TrackingLoop._step

    def spy(self, *args):
        out = step(self, *args)
        seen.append((self.last_t, self.predict_share, self.model.delay))
        return out
    monkeypatch.setattr(TrackingLoop, '_step', spy)

    def run(effect, disturbance, controller='real_robot'):
        seen.clear()
        rec = zoo.run_one({'effect': effect, 'rate_hz': 50.0, 'reference': 'circle',
                           'disturbance': disturbance, 'controller': controller, 'seed': 0})
        t, share, delay = np.array(seen).T
        return rec['max_error_m'], share[t >= 20.0], delay[-1]

    feedforward = 'real_robot@compensation.predict=feedforward'
    servo, share, delay = run('all_pi_servo250', 'none')
    assert delay >= 0.1 and share.mean() > 0.9 and share.min() > 0.5
    assert servo < 0.7 * run('all_pi_servo250', 'none', feedforward)[0]
    dead, share, delay = run('all_delay8', 'push')
    assert delay >= 0.1 and share.mean() < 0.6
    assert dead < 1.1 * run('all_delay8', 'push', feedforward)[0]
