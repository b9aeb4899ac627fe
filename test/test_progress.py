"""Progress control: the reference slowed to what the robot can follow, and caught up."""

from btsmc_ros import zoo
from btsmc_ros.core.health import WARN
from btsmc_ros.core.limits import Limits
from btsmc_ros.core.progress import curve_distance, Progress
from btsmc_ros.core.references import ReferenceSample
import numpy as np
import pytest

LIM = Limits(v_max=0.25, omega_max=1.5)


def _line(speed):
    return ReferenceSample(0.0, np.zeros(2), np.array([speed, 0.0]), np.zeros(2))


def test_feasible_rate_and_barrier():
    pg = Progress(eps=0.05, free=0.3, headroom=0.9, r_min=0.0)
    assert pg.feasible(_line(0.35), LIM) == pytest.approx(0.9 * 0.25 / 0.35)
    assert pg.feasible(_line(0.1), LIM) > 1.0
    turn = ReferenceSample(0.0, np.zeros(2), np.array([0.1, 0.0]), np.array([0.0, 0.2]))
    assert pg.feasible(turn, LIM) == pytest.approx(0.9 * 1.5 / 2.0)  # 2 rad/s asked
    assert pg.tracking(0.01) == 1.0 and pg.tracking(0.05) == 0.0
    assert pg.tracking(0.0325) == pytest.approx(0.5)
    floor = Progress(eps=0.05, free=0.3, r_min=0.3)
    assert floor.tracking(0.05) == pytest.approx(0.3) and floor.tracking(1.0) == 0.3


def test_slowed_then_caught_up_at_a_bounded_rate():
    pg = Progress(eps=0.05, free=0.3, r_max=1.2, catch_up=0.5, rate=2.0, r_min=0.3)
    rates, t = [], 0.0
    for k in range(1500):
        t = 0.02 * k
        behind = 0.05 if 2.0 <= t < 4.0 else 0.0  # eps behind for 2 s: the reference slows
        pg.advance(t, behind, _line(0.2), LIM)
        rates.append(pg.r)
    assert 0.3 <= min(rates) < 0.35 and max(rates) <= 1.2  # near the floor, never 0
    assert max(abs(np.diff(rates))) <= 2.0 * 0.02 + 1e-12
    assert abs(pg.lag) < 0.01  # back on schedule 26 s later
    assert pg.s == pytest.approx(t - pg.lag)


def test_the_wheels_net_of_the_load_decide_when_the_barrier_starts():
    lim = Limits(v_max=0.5, omega_max=1.5)
    pg = Progress(eps=0.05, free=0.3, headroom=0.9, r_max=1.2, keep_time=1.0)
    line = _line(0.2)
    assert pg.net_rate(line, lim, None) == pytest.approx(0.45 / 0.2)
    # 0.3 m/s against the path leaves 0.15; across it, sqrt(0.45^2 - 0.3^2).
    assert pg.net_rate(line, lim, [-0.3, 0.0, 0.0]) == pytest.approx(0.15 / 0.2)
    assert pg.net_rate(line, lim, [0.0, 0.3, 0.0]) == pytest.approx(0.3354102 / 0.2)
    assert pg.net_rate(line, lim, [0.0, 0.5, 0.0]) == 0.0
    turn = ReferenceSample(0.0, np.zeros(2), np.array([0.1, 0.0]), np.array([0.0, 0.2]))
    # 2 rad/s asked, 1.35 allowed; a yaw load along the turn helps, against it takes.
    assert pg.net_rate(turn, lim, [0.0, 0.0, 0.15]) == pytest.approx(1.5 / 2.0)
    assert pg.net_rate(turn, lim, [0.0, 0.0, -0.15]) == pytest.approx(1.2 / 2.0)
    assert pg.tracking(0.04, able=True) == 1.0 and pg.tracking(0.04) == pytest.approx(0.5)
    assert pg.tracking(0.0675, able=True) == pytest.approx(0.65)  # as wide as before
    assert pg.tracking(0.085, able=True) == pytest.approx(0.3)

    def slowest(f_hat):
        p = Progress(eps=0.05, free=0.3, headroom=0.9, r_max=1.2, keep_time=1.0)
        rates = []
        for k in range(200):  # 40 mm behind for 4 s, inside the band
            p.advance(0.02 * k, 0.04, line, lim, f_hat)
            rates.append(p.r)
        return min(rates)
    assert slowest(None) == 1.0  # the wheels can make it up: kept on the clock
    assert slowest([-0.3, 0.0, 0.0]) < 0.6  # a load that leaves too little: slowed
    off = Progress(eps=0.05, free=0.3, keep_time=0.0)  # the barrier from free eps always
    assert off.tracking(0.04, able=True) == pytest.approx(0.5)


def test_curve_distance_is_the_distance_from_the_stretch_searched():
    from btsmc_ros.core.references import LineReference
    line = LineReference(start=(0.0, 0.0), heading=0.0, speed=0.2)  # x = 0.2 t
    assert curve_distance(line, (0.5, 0.3), 5.0, 5.0, 0.01) == pytest.approx(0.3, abs=1e-5)
    # Only [s - back, s] counts: a point beside x = 0.5 is 0.1 m from x <= 0.4.
    assert curve_distance(line, (0.5, 0.0), 2.0, 1.0, 0.01) == pytest.approx(0.1, abs=1e-5)
    assert curve_distance(line, (-0.4, 0.3), 1.0, 10.0, 0.01) == pytest.approx(0.5, abs=1e-5)


def _held(pg, apart_at, seconds, behind=0.06, speed=0.2):
    """Advance pg for ``seconds`` with the robot eps+ behind, apart_at(t) from it."""
    t0 = 0.0 if pg.nominal is None else pg.nominal
    for k in range(int(seconds / 0.02)):
        t = t0 + 0.02 * (k + 1)
        pg.advance(t, behind, _line(speed), LIM, None,
                   apart_at(t) if pg.watching else None)
    return pg


def test_a_robot_carried_off_the_curve_releases_the_barrier():
    # At r_min for 2 s and 2 eps off the curve, further than when the wait began.
    pg = _held(Progress(eps=0.05, r_min=0.3, release=2.0), lambda t: (0.3, 0.1 + 0.02 * t),
               1.5)
    assert pg.r < 0.5 and not pg.released  # at r_min (times r_catch)
    _held(pg, lambda t: (0.3, 0.1 + 0.02 * t), 1.5)
    assert pg.released and pg.releases == 1 and pg.track == 1.0
    _held(pg, lambda t: (0.3, 0.2), 1.0)
    assert pg.r > 0.9  # on the clock (and catching up, the barrier let go)
    _held(pg, lambda t: (0.03, 0.0), 0.1)  # back within eps of the point
    assert not pg.released
    _held(pg, lambda t: (0.03, 0.0), 2.0)
    assert pg.r < 0.5  # waited for again


@pytest.mark.parametrize('apart, release', [
    (lambda t: (0.3, 0.04), 2.0),          # late, on the curve: waited for
    (lambda t: (0.3, 0.15 - 0.01 * t), 2.0),  # off it but coming back
    (lambda t: (0.3, 0.1 + 0.02 * t), 0.0),   # release off
])
def test_a_robot_on_its_way_is_waited_for(apart, release):
    pg = _held(Progress(eps=0.05, r_min=0.3, release=release), apart, 10.0)
    assert not pg.released and pg.releases == 0 and pg.r < 0.5


def test_a_push_onset_the_robot_can_make_up_is_made_up_on_the_clock():
    # A 40 N push on a 150 ms servo: the robot falls 60-70 mm behind for a second and can
    # catch up. Slowing the reference then (the barrier from 15 mm) doubled the
    # time-indexed error of the transient (121 against 72 mm on the lemniscate).
    from btsmc_ros.core.simulation import simulate
    worst = {}
    for ctl in ('real_robot', 'no_progress'):
        p = zoo.run_params({'effect': 'all_servo150', 'rate_hz': 50.0,
                            'reference': 'lemniscate', 'disturbance': 'push',
                            'controller': ctl, 'seed': 0})
        res = simulate(p)
        win = (res.t >= 9.0) & (res.t < 17.0)
        worst[ctl] = res.position_error[win].max()
        if ctl == 'real_robot':
            assert res.contour_error(win).max() < 0.05 and abs(res.t[-1] - res.ref_time[-1]) < 0.01
    assert worst['no_progress'] > 0.05  # the transient leaves the band on the clock too
    assert worst['real_robot'] <= 1.1 * worst['no_progress']


def _zoo(effect, ref, dist, ctl, seed=0):
    return zoo.run_one({'name': 't', 'effect': effect, 'rate_hz': 50.0, 'reference': ref,
                        'disturbance': dist, 'controller': ctl, 'seed': seed})


@pytest.mark.parametrize('ref', ['circle', 'lemniscate'])
def test_too_fast_a_trajectory_is_followed_on_the_curve(ref):
    ours = _zoo('all_fast', ref, 'push', 'real_robot')
    base = _zoo('all_fast', ref, 'push', 'kanayama_i')
    # docs/robustness.md "Beyond the limits": every law on the clock cuts across.
    assert ours['contour_error_m'] <= 0.05 < 0.2 <= base['contour_error_m']
    # Still under way: at least 60 % of what v_max allows (0.25 m/s; nominal 1.75x).
    nominal = {'circle': 0.35, 'lemniscate': None}[ref]
    if nominal:
        assert ours['mean_rate'] * nominal >= 0.6 * 0.25


def test_feasible_rows_keep_their_time_indexed_error():
    on = _zoo('all', 'circle', 'push', 'real_robot')
    off = _zoo('all', 'circle', 'push', 'no_progress')
    assert on['max_error_m'] <= 1.1 * off['max_error_m']
    assert abs(on['lag_s']) < 0.01


def test_lagging_is_reported():
    from btsmc_ros.core.params import load_preset
    from btsmc_ros.core.factory import make_tracking_loop
    p = zoo.run_params({'effect': 'all_fast', 'rate_hz': 50.0, 'reference': 'circle',
                        'disturbance': 'none', 'controller': 'real_robot'})
    loop = make_tracking_loop(load_preset('recommended', p))
    q = np.zeros(3)
    for k in range(500):  # an ideal unicycle, 10 s
        st = loop.step(0.02 * k, q)
        q = q + 0.02 * np.array([st.v * np.cos(q[2]), st.v * np.sin(q[2]), st.omega])
    level, message = loop.status()
    assert level >= WARN and 'behind schedule' in message and 'limits' in message
    from btsmc_ros.nodes.loop_report import diagnostic_values
    vals = diagnostic_values(loop)
    assert float(vals['progress_rate']) < 0.7 and vals['progress_slowed_by'] == 'limits'
    assert vals['progress_can_catch_up'] == 'false'  # too fast a trajectory: it cannot


def test_a_push_beyond_a_slow_servo_is_followed_late_on_the_curve():
    # 40 N on a 250 ms P servo costs 0.44 m/s (docs/robustness.md "Beyond the limits"):
    # on the clock every law ends about 1 m off; slowed, the preset keeps to the curve.
    ours = _zoo('all_servo250', 'circle', 'push', 'real_robot')
    base = _zoo('all_servo250', 'circle', 'push', 'kanayama_i')
    assert ours['contour_error_m'] <= 0.05 and ours['lag_s'] > 5.0
    assert base['max_error_m'] >= zoo.BEYOND and base['contour_error_m'] >= 0.3
    # Judged by the time-indexed error alone it would look 1.7x worse than the baseline.
    assert ours['max_error_m'] > base['max_error_m']


def _rec(effect, ctl, err, contour=None, seed=0, rate=1.0):
    r = {'effect': effect, 'rate_hz': 50.0, 'reference': 'circle', 'disturbance': 'push',
         'controller': ctl, 'seed': seed, 'diverged': False, 'max_error_m': err,
         'rms_error_m': err, 'mean_rate': rate, 'lag_s': 0.0}
    if contour is not None:
        r['contour_error_m'] = contour
    return r


def test_rows_beyond_the_limits_are_judged_by_the_contour_error():
    recs = [_rec('all_servo250', 'real_robot', 1.9, 0.012, rate=0.36),
            _rec('all_servo250', 'kanayama_i', 1.1, 0.55),
            _rec('all_servo250', 'kanayama', 1.0, 0.48),
            _rec('all_servo250', 'no_progress', 1.1, 0.58),
            # one law within 0.3 m on the clock: not beyond the limits
            _rec('all', 'real_robot', 0.003), _rec('all', 'kanayama_i', 0.002),
            _rec('all', 'kanayama', 0.4, 0.35),
            # the preset off the curve by more than eps
            _rec('all_torque2', 'real_robot', 1.6, 0.41, rate=0.5),
            _rec('all_torque2', 'kanayama_i', 1.0, 0.79)]
    assert zoo.beyond_limits(recs) == [('all_servo250', 50.0, 'circle', 'push'),
                                       ('all_torque2', 50.0, 'circle', 'push')]
    lines = zoo.progress_targets(recs)
    assert len(lines) == 2
    assert 'contour 12.0 mm at rate 0.36' in lines[0] and 'kanayama 480 mm' in lines[0]
    assert lines[0].endswith('met') and lines[1].endswith('MISSED')
    table = zoo.markdown_progress(recs)
    assert '| all_servo250 | 50 | circle | push | 12.0 / 1900 / 0.0 |' in table
    assert '| all |' not in table


def test_on_a_path_every_law_is_on_the_clock():
    # Progress control does not act on a path: the preset's own record counts there.
    recs = [dict(_rec('all_servo250', 'real_robot', 0.04), reference='path'),
            dict(_rec('all_servo250', 'kanayama_i', 0.41), reference='path'),
            dict(_rec('all_servo250', 'kanayama', 0.35), reference='path'),
            dict(_rec('all_torque2', 'real_robot', 0.48), reference='path'),
            dict(_rec('all_torque2', 'kanayama_i', 0.92), reference='path')]
    assert zoo.beyond_limits(recs) == [('all_torque2', 50.0, 'path', 'push')]


def test_a_push_the_robot_cannot_beat_lets_the_reference_go_and_says_so():
    # An ideal unicycle carried sideways at 0.3 m/s, more than its 0.25 m/s: a reference
    # that waits for it would wait for ever.
    from btsmc_ros.core.params import load_preset
    from btsmc_ros.core.factory import make_tracking_loop
    from btsmc_ros.nodes.loop_report import diagnostic_values
    p = zoo.run_params({'effect': 'all_fast', 'rate_hz': 50.0, 'reference': 'circle',
                        'disturbance': 'none', 'controller': 'real_robot'})
    loop = make_tracking_loop(load_preset('recommended', p))
    q, released_at = np.zeros(3), None
    for k in range(1000):  # 20 s
        st = loop.step(0.02 * k, q)
        drift = np.array([0.0, 0.3, 0.0]) if k >= 100 else np.zeros(3)
        q = q + 0.02 * (np.array([st.v * np.cos(q[2]), st.v * np.sin(q[2]), st.omega]) + drift)
        if released_at is None and loop.progress.released:
            released_at = 0.02 * k
            level, message = loop.status()
            assert level >= WARN and 'carried off the curve' in message
            assert diagnostic_values(loop)['progress_released'] == 'true'
    assert released_at is not None and released_at > 2.0 + 2.0
    assert any('off the curve after 2 s of waiting' in m for _, m in loop.events)
    assert loop.progress.releases >= 1
