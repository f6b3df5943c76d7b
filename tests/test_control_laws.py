"""The control laws on their own: the ASM law's adaptation rules, thrust-to-attitude, FL/SM modes."""

import numpy as np
import pytest

from quadlift.control.asm import ASM, FL, SM, adapt, bracket, initial_gains, law_params, sat
from quadlift.control.loops import thrust_attitude
from quadlift.geometry import euler_to_matrix
from quadlift.mission import load_mission


@pytest.fixture
def payload_law():
    par = law_params(load_mission(None).controller.payload)
    return par, initial_gains(par)


def test_sat_is_the_boundary_layer_of_remark_6():
    assert sat(2.0, 0.5) == 1.0 and sat(-2.0, 0.5) == -1.0
    assert sat(0.25, 0.5) == pytest.approx(0.5)


def test_gains_rise_outside_the_deadband_and_fall_back_to_their_floor(payload_law):
    par, g = payload_law
    eps = par[3, 0]
    for _ in range(100):
        adapt(0, 3.0 * eps, par, g, 0.01, ASM, True)
    risen = g[:, 0].copy()
    assert np.all(risen > par[5:7, 0])
    # dq/dt = G_q |s|, dk/dt = G_k s^2 while |s| > eps
    assert risen[0] == pytest.approx(par[5, 0] + 100 * 0.01 * par[1, 0] * 3 * eps)
    assert risen[1] == pytest.approx(par[6, 0] + 100 * 0.01 * par[2, 0] * (3 * eps) ** 2)
    for _ in range(100000):
        adapt(0, 0.5 * eps, par, g, 0.01, ASM, True)
    assert np.array_equal(g[:, 0], par[5:7, 0])  # Remark 5: never below the initial gains


def test_gains_never_exceed_their_caps_and_do_not_rise_while_saturated(payload_law):
    par, g = payload_law
    for _ in range(10000):
        adapt(2, 1e3, par, g, 0.01, ASM, True)
    assert g[0, 2] == par[7, 2] and g[1, 2] == par[8, 2]
    g2 = initial_gains(par)
    adapt(1, 10.0, par, g2, 0.01, ASM, False)
    assert np.array_equal(g2, initial_gains(par))


def test_sm_and_fl_freeze_adaptation_and_fl_drops_the_switching_term(payload_law):
    par, g = payload_law
    for mode in (SM, FL):
        adapt(0, 10.0, par, g, 1.0, mode, True)
        assert np.array_equal(g, initial_gains(par))
    e, ed = 0.3, -0.1
    s = ed + par[0, 0] * e
    v_sm, _ = bracket(0, e, ed, 0.0, par, g, SM)
    v_fl, _ = bracket(0, e, ed, 0.0, par, g, FL)
    assert v_sm - v_fl == pytest.approx(g[0, 0] * sat(s, par[4, 0]))
    assert v_fl == pytest.approx(par[0, 0] * ed + g[1, 0] * s)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_thrust_attitude_points_body_z_along_the_request(yaw):
    u = np.array([3.0, -5.0, 60.0])
    roll, pitch, thrust, limited = thrust_attitude(*u, yaw, np.radians(45))
    z_body = euler_to_matrix(roll, pitch, yaw)[:, 2]
    assert not limited
    assert thrust == pytest.approx(np.linalg.norm(u))
    np.testing.assert_allclose(z_body, u / np.linalg.norm(u), atol=1e-12)


def test_thrust_attitude_limits_tilt_and_refuses_to_point_down():
    roll, pitch, thrust, limited = thrust_attitude(50.0, 0.0, 10.0, 0.0, np.radians(30))
    assert limited and pitch == pytest.approx(np.radians(30))
    roll, pitch, thrust, limited = thrust_attitude(0.0, 0.0, -20.0, 0.0, np.radians(30))
    assert limited and abs(roll) < 1e-9 and abs(pitch) < 1e-9 and thrust > 0
