"""Switching functions, the barrier SMC law, Kanayama's law and the limits."""

import math

from btsmc_ros.core.barrier_gain import AdaptiveBarrierGain
from btsmc_ros.core.baselines import kanayama_law
from btsmc_ros.core.controller import BarrierSMC, SPEED_FLOOR
from btsmc_ros.core.differentiator import FilteredDifference, LevantDifferentiator, ZeroRate
from btsmc_ros.core.limits import Limits
from btsmc_ros.core.references import ReferenceSample
from btsmc_ros.core.switching import switching_term
from hypothesis import given, strategies as st
import numpy as np
import pytest


@given(s=st.floats(-10, 10), K=st.floats(1e-3, 1e6), tau=st.floats(1e-4, 0.1))
def test_implicit_never_carries_s_across_zero(s, K, tau):
    # s_next = s - tau K sw(s): same sign as s or zero, and never larger.
    s_next = s - tau * switching_term('implicit', K, s, tau, 0.01)
    assert s_next * s >= -1e-12
    assert abs(s_next) <= abs(s) + 1e-12
    if abs(s) <= K * tau:
        assert abs(s_next) <= 1e-9 * max(1.0, abs(s))


def test_sign_and_sat_hand_values():
    assert switching_term('sign', 3.0, -0.2, 0.01, 0.1) == -3.0
    assert switching_term('sign', 3.0, 0.0, 0.01, 0.1) == 0.0
    assert switching_term('sat', 3.0, 0.05, 0.01, 0.1) == pytest.approx(1.5)
    assert switching_term('sat', 3.0, -1.0, 0.01, 0.1) == -3.0
    assert switching_term('implicit', 100.0, 0.5, 0.01, 0.1) == pytest.approx(50.0)
    assert switching_term('implicit', 100.0, 2.0, 0.01, 0.1) == 100.0
    with pytest.raises(ValueError):
        switching_term('tanh', 1.0, 1.0, 0.01, 0.1)


def make_smc(mode='implicit', limits=None, rate=None):
    gains = [AdaptiveBarrierGain(1000.0, 10.0, 0.05, 0.05) for _ in range(3)]
    return BarrierSMC(gains, mode, 0.01, rate or ZeroRate(), limits)


def ref(px, py, vx, vy):
    return ReferenceSample(0.0, np.array([px, py]), np.array([vx, vy]), np.zeros(2))


@given(px=st.floats(-3, 3), py=st.floats(-3, 3), vx=st.floats(-2, 2), vy=st.floats(-2, 2),
       fx=st.floats(-1, 1), fy=st.floats(-1, 1), th=st.floats(-3, 3))
def test_v_is_hypot_of_u_and_theta_d_its_angle(px, py, vx, vy, fx, fy, th):
    c = make_smc()
    q = np.array([0.0, 0.0, th])
    out = c.compute(q, ref(px, py, vx, vy), np.array([fx, fy, 0.0]), 0.01)
    # By hand: s = -p; the first gain is K_a(0) = 10, or the barrier F / (eps - |s|) when
    # |s| <= eps / 2 already; implicit switching is K clip(s / (K tau)).

    def by_hand(s):
        k = 0.05 / (0.05 - abs(s)) if abs(s) <= 0.025 else 10.0
        return k, (s / 0.01 if abs(s) <= k * 0.01 else k * math.copysign(1.0, s))
    (k1, w1), (k2, w2) = by_hand(-px), by_hand(-py)
    assert out.K[0] == pytest.approx(k1) and out.K[1] == pytest.approx(k2)
    u1 = vx - fx - w1
    u2 = vy - fy - w2
    n = math.hypot(u1, u2)
    if n >= SPEED_FLOOR:  # the paper's law as written
        assert out.v == pytest.approx(n, abs=1e-9)
        assert out.theta_d == pytest.approx(math.atan2(u2, u1), abs=1e-12)
    else:  # u vanishing: the reference's direction (at rest: the heading) blended in
        sp = math.hypot(vx, vy)
        t1, t2 = (vx / sp, vy / sp) if sp > 1e-6 else (math.cos(th), math.sin(th))
        beta = SPEED_FLOOR - n
        assert out.theta_d == pytest.approx(math.atan2(u2 + beta * t2, u1 + beta * t1),
                                            abs=1e-9)
        assert out.v == pytest.approx(u1 * math.cos(out.theta_d) + u2 * math.sin(out.theta_d),
                                      abs=1e-9)
        assert abs(out.v) <= n + 1e-12
    assert -math.pi < out.s[2] <= math.pi
    assert math.remainder(out.s[2] - (th - out.theta_d), 2 * math.pi) == pytest.approx(
        0.0, abs=1e-9)


def test_a_robot_just_ahead_of_a_reference_at_rest_is_not_turned_round():
    # A path's goal: the reference at rest, the robot 0.1 mm past it. u points back; the
    # paper's atan2(u) says theta_d = pi, and the heading gains spun the robot at 417 rad/s.
    c = make_smc()
    out = c.compute(np.array([1e-4, 0.0, 0.0]), ref(0.0, 0.0, 0.0, 0.0), np.zeros(3), 0.01)
    assert abs(out.theta_d) < 1e-9 and abs(out.s[2]) < 1e-9
    assert -0.011 < out.v < 0.0  # backs up the 0.1 mm instead (implicit switching: s / tau)


def test_hypot_is_regular_where_u1_is_zero():
    c = make_smc()
    out = c.compute(np.array([0.0, 0.0, math.pi / 2]), ref(0, 0, 0.0, 1.0), np.zeros(3), 0.01)
    assert out.v == pytest.approx(1.0)
    assert out.theta_d == pytest.approx(math.pi / 2)
    assert out.omega == pytest.approx(0.0, abs=1e-12)


def test_omega_cancels_f3_hat_and_heading_error():
    c = make_smc()
    out = c.compute(np.array([0.0, 0.0, 0.004]), ref(0, 0, 1.0, 0.0), np.array([0, 0, 0.1]),
                    0.01)
    # Inside the implicit band the heading error is removed in one sample: -s3 / tau.
    assert out.omega == pytest.approx(-0.1 - 0.004 / 0.01)


def test_limits_clip_and_count():
    lim = Limits(v_max=1.0, omega_max=0.5, a_max=10.0, alpha_max=0.0)
    c = make_smc(limits=lim)
    out = c.compute(np.array([-2.0, 0.0, 0.0]), ref(0, 0, 1.0, 0.0), np.zeros(3), 0.01)
    assert out.v == pytest.approx(0.1)  # acceleration limit from rest: a_max tau
    assert out.clipped and c.clips == 1
    assert lim.apply(5.0, -3.0, 5.0, 0.0, 0.01) == (1.0, -0.5, True)
    assert out.held_back  # asked 2 m/s from rest: the limits, for real


def test_a_rate_limit_trimming_noise_is_not_held_back():
    lim = Limits(v_max=0.5, omega_max=1.5, a_max=1.0, alpha_max=3.0)
    tau = 0.02  # 0.02 m/s and 0.06 rad/s per sample
    # omega asked 0.1 rad/s off the last sent: trimmed to 0.06, within two samples' worth.
    v, w, clipped = lim.apply(0.2, 0.4, 0.2, 0.3, tau)
    assert clipped and w == pytest.approx(0.36)
    assert not lim.held_back(0.2, 0.4, v, w, tau)
    # A step of 0.5 rad/s needs eight samples: held back. So is a speed 0.1 m/s past v_max.
    v, w, clipped = lim.apply(0.2, 0.8, 0.2, 0.3, tau)
    assert lim.held_back(0.2, 0.8, v, w, tau)
    v, w, clipped = lim.apply(0.6, 0.3, 0.5, 0.3, tau)
    assert clipped and v == 0.5 and lim.held_back(0.6, 0.3, v, w, tau)
    # Without rate limits any cut counts.
    assert Limits(v_max=0.5).held_back(0.51, 0.0, 0.5, 0.0, tau)


def test_filtered_difference_and_levant_follow_a_ramp():
    fd, lv = FilteredDifference(0.02), LevantDifferentiator(lipschitz=5.0)
    for k in range(2000):
        a = math.remainder(0.7 * k * 0.01, 2 * math.pi)  # wraps several times
        r1, r2 = fd.update(a, 0.01), lv.update(a, 0.01)
    assert r1 == pytest.approx(0.7, abs=1e-6)
    # Discrete Levant chatters by up to lambda0 * lipschitz * tau.
    assert r2 == pytest.approx(0.7, abs=1.1 * 5.0 * 0.01)


def test_kanayama_hand_values():
    r = ReferenceSample(0.0, np.array([1.0, 0.0]), np.array([1.0, 0.0]), np.zeros(2))
    v, w, (ex, ey, eth) = kanayama_law([0.0, 0.0, 0.0], r, 2.0, 3.0, 4.0)
    assert (ex, ey, eth) == pytest.approx((1.0, 0.0, 0.0))
    assert (v, w) == pytest.approx((1.0 + 2.0, 0.0))
    # Robot at the origin facing +y, reference ahead on +x moving along +x.
    v, w, (ex, ey, eth) = kanayama_law([0.0, 0.0, math.pi / 2], r, 2.0, 3.0, 4.0)
    assert (ex, ey, eth) == pytest.approx((0.0, -1.0, -math.pi / 2))
    assert v == pytest.approx(math.cos(-math.pi / 2) + 0.0, abs=1e-12)
    assert w == pytest.approx(1.0 * (3.0 * -1.0 + 4.0 * -1.0))


@pytest.mark.parametrize('heading, sense, v_sign', [
    (math.pi, 1.0, 1.0),  # facing w already: drive forwards to it, no turn
    (0.0, -1.0, -1.0),    # w behind the robot and back along the path: back up
])
def test_smooth_form_backs_up_only_when_that_saves_turning(heading, sense, v_sign):
    gains = [AdaptiveBarrierGain(1000.0, 10.0, 0.05, 0.05) for _ in range(3)]
    c = BarrierSMC(gains, 'sat', 0.05, None, theta_d='smooth', k_p=2.0, k_theta=4.0)
    # On the reference, path tangent +x at 0.2 m/s, f_hat = 0.5 m/s along +x: the wheels
    # must add w = (0.2 - 0.5, 0) = (-0.3, 0) m/s, which points back along the path.
    out = c.compute(np.array([0.0, 0.0, heading]), ref(0.0, 0.0, 0.2, 0.0),
                    np.array([0.5, 0.0, 0.0]), 0.02)
    assert c.sigma == sense
    assert math.cos(out.theta_d - heading) == pytest.approx(1.0)  # no turn asked for
    assert out.v == pytest.approx(v_sign * 0.3)


def test_every_law_is_a_tracking_law():
    from btsmc_ros.core import factory
    from btsmc_ros.core.law import TrackingLaw
    from btsmc_ros.core.params import load_preset
    for kind in ('barrier_smc', 'kanayama', 'kanayama_ff', 'kanayama_i'):
        law = factory.make_controller(load_preset('diff_drive_robot', {'controller.type': kind}))
        assert isinstance(law, TrackingLaw), kind
        out = law.compute(np.zeros(3), ref(0, 0, 0.2, 0.0), np.zeros(3), 0.02)
        assert np.isfinite([out.v, out.omega]).all() and law.v_prev == out.v
