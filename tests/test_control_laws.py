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
    v_sm, _ = bracket(0, e, ed, 0.0, par, g, SM, 1.0)
    v_fl, _ = bracket(0, e, ed, 0.0, par, g, FL, 1.0)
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


def test_adaptive_bias_learns_the_robust_term_inside_the_boundary_layer(payload_law):
    from quadlift.control.asm import BMAX, MU, TAUB, adapt_bias

    par, g = payload_law
    g[:, 2] = (8.0, 0.5)  # q^, k^ on z
    b = np.zeros(3)
    mu, tau = par[MU, 2], par[TAUB, 2]
    s = 0.3 * mu
    adapt_bias(2, s, par, g, b, 0.01, ASM, True)
    # b^' = (k^ s + q^ sat(s)) / tau_b
    assert b[2] == pytest.approx((0.5 * s + 8.0 * s / mu) / tau * 0.01)
    # held for SM/FL, and (growing) while saturated
    for args in ((2, s, SM, True), (2, s, FL, True), (2, s, ASM, False)):
        before = b.copy()
        adapt_bias(args[0], args[1], par, g, b, 0.01, args[2], args[3])
        assert np.array_equal(b, before), args
    adapt_bias(2, -s, par, g, b, 0.01, ASM, False)  # shrinking is allowed while saturated
    assert 0.0 <= b[2] < before[2]
    for _ in range(100000):
        adapt_bias(2, s, par, g, b, 0.01, ASM, True)
    assert b[2] == par[BMAX, 2]


def test_adaptive_bias_is_off_with_tau_b_zero():
    from quadlift.control.asm import adapt_bias

    par = law_params(load_mission(None).controller.attitude)
    g, b = initial_gains(par), np.zeros(3)
    adapt_bias(0, 0.1, par, g, b, 0.01, ASM, True)
    assert not b.any()


def test_payload_bias_removes_a_constant_force_error():
    # m x'' = u_P - m g with u_P from payload_force built on m^ = m / 2 (the -50 % case): the
    # gravity compensation misses m g / 2, which the bias must end up carrying (b^ -> g), so
    # that q^ need not stay high to hold |s| inside the dead band.
    from quadlift.control.loops import payload_force

    m, m_hat, g0, dt = 12.0, 6.0, 9.81, 0.005
    par = law_params(load_mission(None).controller.payload)
    gains, bias = initial_gains(par), np.zeros(3)
    p, v = np.zeros(3), np.zeros(3)
    e, s, u = np.zeros(3), np.zeros(3), np.zeros(3)
    z3 = np.zeros(3)
    for _ in range(int(60 / dt)):
        payload_force(p, v, z3, z3, z3, m_hat, g0, par, gains, bias, ASM, dt, True, e, s, u)
        acc = u / m - np.array([0.0, 0.0, g0])
        v += acc * dt
        p += v * dt
    assert abs(p[2]) < 0.01
    assert bias[2] == pytest.approx(g0, rel=0.05)


def test_formation_frame_matches_numpy_geometry():
    from quadlift.control.loops import formation_frame
    from quadlift.geometry import cable_directions, quat_to_matrix, rot_z

    m = load_mission(None)
    attach = np.asarray(m.payload.attachments_m, float)
    nd_body = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad).T.copy()
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    r = quat_to_matrix(q)
    psi = np.arctan2(r[1, 0], r[0, 0])
    force = rng.normal(size=3)
    moving = rng.normal(size=(2, 4, 3))  # the body-frame rates of a formation move
    out = [np.zeros((3, 3)), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)),
           np.zeros((4, 3)), np.ones((4, 3)), np.ones((4, 3)), np.zeros(3)]
    heading = np.zeros(2)
    c, s = formation_frame(q, attach, nd_body, *moving, heading, 0.0, 0.005, force, *out)
    rz = rot_z(psi)
    np.testing.assert_allclose(out[0], r, atol=1e-12)
    np.testing.assert_allclose(out[1], attach @ r.T, atol=1e-12)
    np.testing.assert_allclose(out[2], attach @ rz.T, atol=1e-12)
    np.testing.assert_allclose(out[3], nd_body @ rz.T, atol=1e-12)
    np.testing.assert_allclose(out[4], moving[0] @ rz.T, atol=1e-12)
    np.testing.assert_allclose(out[5], moving[1] @ rz.T, atol=1e-12)
    assert not out[6].any() and not out[7].any()  # the level attachments do not move (the tilt adds theirs)
    np.testing.assert_allclose(out[8], rz.T @ force, atol=1e-12)
    assert (c, s) == pytest.approx((np.cos(psi), np.sin(psi)))
    # filtered heading: starts at the measured one, then follows a step at rate dt / tau
    heading = np.zeros(2)
    formation_frame(np.array([1.0, 0, 0, 0]), attach, nd_body, *moving, heading, 1.0, 0.01, force, *out)
    assert heading[1] == 0.0
    q90 = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    formation_frame(q90, attach, nd_body, *moving, heading, 1.0, 0.01, force, *out)
    assert heading[1] == pytest.approx(0.01 * np.pi / 2)


def test_rotor_lag_compensation_speeds_up_the_rotor_response():
    # One vehicle's firmware kernel on a plant whose rotors lag by 50 ms: with the
    # compensation a thrust step settles about five times faster (10 ms target).
    import dataclasses

    from quadlift.sim.fleet import Onboard
    from quadlift.sim.layout import ROTORS, quad_offset
    from quadlift.sim.model import PlantModel
    from quadlift.sim.simulator import Plant
    from quadlift.sim.state import initial_state

    def rise_time(lead):
        m = load_mission(None)
        m = m.replace(wind=dataclasses.replace(m.wind, enabled=False), events=(), windows=(),
                      duration_s=1.0,
                      controller=dataclasses.replace(m.controller, rotor_lag_target_s=lead))
        model = PlantModel.from_mission(m)
        x0, w0, _ = initial_state(m, model)
        plant = Plant(model, x0, m.rates.physics_dt_s, wcmd=w0)
        thrust0 = 4.0 * model.quads[:, 5] * w0[:, 0] ** 2
        fw = Onboard(m, "asm", x0, thrust0)
        w_start = x0[quad_offset(0) + ROTORS]
        fw.targets[:, 3] = thrust0 * 1.5
        w_goal = np.sqrt(thrust0[0] * 1.5 / (4 * model.quads[0, 5]))
        for k in range(200):
            fw.fly(plant, 1)
            w = plant.x[quad_offset(0) + ROTORS:quad_offset(0) + ROTORS + 4].mean()
            if w - w_start >= 0.9 * (w_goal - w_start):
                return (k + 1) * m.rates.physics_dt_s
        return np.inf

    slow, fast = rise_time(0.0), rise_time(0.01)
    assert 0.09 < slow < 0.14  # 2.3 tau for the bare 50 ms lag
    assert fast < slow / 3


def test_outside_the_boundary_layer_the_bias_learns_at_the_layer_edges_rate(payload_law):
    """Neither wound up by a large error nor unwound by a transient: the weight a bias has
    learnt survives a formation change that throws the loops out of their layers (it used to
    unwind toward zero there, and the payload sank 3 m: docs/DEVIATIONS.md)."""
    from quadlift.control.asm import MU, TAUB, adapt_bias

    par, g = payload_law
    g[:, 2] = (8.0, 0.5)  # q^, k^ on z
    mu, tau = par[MU, 2], par[TAUB, 2]
    edge = (0.5 * mu + 8.0) / tau * 0.01  # one step at the layer's edge
    for far in (2.0 * mu, 50.0 * mu):  # the same step however far out
        b = np.array([0.0, 0.0, 9.81])  # the weight of a -50 % nominal mass
        adapt_bias(2, far, par, g, b, 0.01, ASM, True)
        assert b[2] == pytest.approx(9.81 + edge)
        adapt_bias(2, -far, par, g, b, 0.01, ASM, True)  # the other way: back, not toward zero
        assert b[2] == pytest.approx(9.81)


@pytest.mark.parametrize("m_hat, expect", [(6.0, 1.0), (18.0, -1.0 / 3.0)])
def test_feedforward_mass_ratio_learns_the_mass_error_on_the_reference_acceleration(m_hat, expect):
    # m x'' = u on x, y, tracking the paper's sinusoids with a feedforward mass m^ != m: theta
    # must converge to m / m^ - 1 (its regressor is r_d''), the horizontal bias switched off.
    from quadlift.control.asm import TAUB, adapt_feedforward_mass
    from quadlift.control.loops import payload_force

    m, g0, dt = 12.0, 9.81, 0.005
    par = law_params(load_mission(None).controller.payload)
    par[TAUB, :2] = 0.0
    gains, bias, theta = initial_gains(par), np.zeros(3), np.zeros(1)
    p, v = np.array([0.0, 4.2, 0.0]), np.zeros(3)
    e, s, u = np.zeros(3), np.zeros(3), np.zeros(3)
    w1, w2 = 0.2 * np.pi, 0.1 * np.pi
    for i in range(int(300 / dt)):
        t = i * dt
        rp = np.array([1.2 * np.sin(w1 * t), 4.2 * np.cos(w2 * t), 0.0])
        rv = np.array([1.2 * w1 * np.cos(w1 * t), -4.2 * w2 * np.sin(w2 * t), 0.0])
        ra = np.array([-1.2 * w1**2 * np.sin(w1 * t), -4.2 * w2**2 * np.cos(w2 * t), 0.0])
        payload_force(p, v, rp, rv, ra, m_hat, g0, par, gains, bias, ASM, dt, True, e, s, u)
        adapt_feedforward_mass(ra, s, par, gains, theta, m_hat, 5.0, dt, ASM, True, u)
        v += (u / m - np.array([0.0, 0.0, g0])) * dt
        p += v * dt
    assert theta[0] == pytest.approx(expect, abs=0.1)
    for mode, may_rise in ((SM, True), (FL, True), (ASM, False)):  # frozen: baselines, saturated
        th = theta.copy()
        adapt_feedforward_mass(ra, np.array([0.1, 0.1, 0.0]), par, gains, th, m_hat, 5.0, dt, mode,
                               may_rise, u)
        assert th[0] == theta[0]


def _formation_case(length_scale, hold_w, quad_v_along=0.0):
    """One vehicle above a level payload at the desired direction, at length_scale x L0."""
    from quadlift.control.loops import formation_targets
    from quadlift.geometry import cable_directions

    m = load_mission(None)
    par = law_params(m.controller.formation)
    n_d = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad).T[:1].copy()
    attach = np.asarray(m.payload.attachments_m, float)[:1].copy()
    l0 = m.cables.rest_length_m
    p_p, v_p = np.zeros(3), np.zeros(3)
    quad_p = (attach + length_scale * l0 * n_d).copy()
    quad_v = quad_v_along * n_d
    out = [np.zeros((1, 4)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, dtype=np.bool_)]
    formation_targets(p_p, v_p, np.zeros(3), np.eye(3), attach, attach, np.zeros((1, 3)),
                      np.zeros((1, 3)), n_d, np.zeros((1, 3)), np.zeros((1, 3)), quad_p, quad_v,
                      np.array([10.0]), np.zeros(3), np.array([4.0]), 9.81, 0.0, np.radians(45.0), 400.0,
                      par, initial_gains(par)[None].copy(), np.zeros((1, 3)), ASM, 0.005,
                      np.ones(1, dtype=np.bool_), *out, l0, hold_w)
    return out[2][0], n_d[0]


def test_slack_cable_hold_pushes_out_along_the_cable_only_while_slack():
    # taut (longer than the rest length): the hold changes nothing
    taut_on, _ = _formation_case(1.0001, 20.0)
    taut_off, _ = _formation_case(1.0001, 0.0)
    assert np.allclose(taut_on, taut_off)
    # 4 cm short (slack): outward along the cable, about m^ w^2 dL plus the desired position's share
    slack_on, n = _formation_case(1.0 - 0.04 / 2.5, 20.0)
    slack_off, _ = _formation_case(1.0 - 0.04 / 2.5, 0.0)
    extra = slack_on - slack_off
    assert extra @ n > 4.0 * 20.0**2 * 0.04 * 0.99
    assert np.linalg.norm(extra - (extra @ n) * n) < 1e-6 * np.linalg.norm(extra) + 1e-9
    # moving outward fast: the damping cancels the push, and it never pulls the vehicle in
    fast_on, _ = _formation_case(1.0 - 0.04 / 2.5, 20.0, quad_v_along=5.0)
    fast_off, _ = _formation_case(1.0 - 0.04 / 2.5, 0.0, quad_v_along=5.0)
    assert (fast_on - fast_off) @ n >= 0.0


def test_formation_feedforward_is_the_payload_loops_commanded_acceleration():
    # The vehicles' horizontal feedforward is r_Pd'' + c (the payload loop's feedback
    # acceleration): with the payload 1 m off in x, the formation's thrust leans toward it.
    import dataclasses

    from quadlift.control.ground import GroundController
    from quadlift.geometry import cable_directions
    from quadlift.reference import reference_state

    m = load_mission(None)
    p, v, _ = reference_state(m.reference, 0.0)
    off = np.asarray(p, float) - [1.0, 0.0, 0.0]
    n_d = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad).T
    quad_p = off + np.asarray(m.payload.attachments_m, float) + m.cables.rest_length_m * n_d
    ux = {}
    for c in (0.0, 1.0):
        mc = m.replace(controller=dataclasses.replace(m.controller, formation_command_feedforward=c,
                                                      join_speed_m_s=0.0))  # (the raw offset, no join)
        gc = GroundController(mc)
        gc.update(0.0, off, np.asarray(v, float), np.array([1.0, 0, 0, 0]), quad_p, np.zeros((4, 3)))
        ux[c] = gc.tick.thrust_vector[:, 0].copy()
    a_cmd_x = gc.tick.force[0] / gc.m_p_hat  # bias is zero on the first tick
    ref_ax = reference_state(m.reference, 0.0)[2][0]
    assert np.allclose(ux[1.0] - ux[0.0], gc.m_q_hat * (a_cmd_x - ref_ax))
    assert np.all(ux[1.0] > ux[0.0])


def test_formation_tilt_rotates_the_formation_onto_the_target_with_consistent_derivatives():
    from quadlift.control.loops import formation_tilt
    from quadlift.geometry import cable_directions

    m = load_mission(None)
    nd0 = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad).T.copy()
    lvl0 = np.asarray(m.payload.attachments_m, float)
    dt, omega = 0.005, 10.0

    def run(target_of, ticks):
        max_tilt = np.radians(25.0)
        state = np.zeros(14)
        out = []
        for k in range(ticks):
            nd, lvl = nd0.copy(), lvl0.copy()
            arrs = [np.zeros((4, 3)) for _ in range(4)]
            rot, u_bal = np.eye(3), np.zeros(3)
            force = np.array([3.0, -2.0, 100.0])
            formation_tilt(target_of(k * dt), 0.0, force, state, omega, max_tilt, dt, lvl, arrs[0], arrs[1],
                           nd, arrs[2], arrs[3], rot, 1.0, 0.0, u_bal, np.zeros(3), 0.0, 1.0, False)
            out.append((nd, arrs[2], arrs[3], lvl, arrs[0], rot.copy(), u_bal.copy(), force))
        return out

    # a constant target: the formation's axis converges onto it, the square turned rigidly
    target = np.array([2.0, -1.0, 9.81])
    nd, _, _, lvl, _, rot, u_bal, force = run(lambda t: target, 400)[-1]
    assert np.allclose(rot[:, 2], target / np.linalg.norm(target), atol=1e-6)
    assert np.allclose(nd, nd0 @ rot.T) and np.allclose(lvl, lvl0 @ rot.T)
    assert np.allclose(u_bal, rot.T @ force)  # heading 0: Rz = I
    assert np.allclose(rot @ rot.T, np.eye(3))
    # the bound: a target 60 deg off vertical is held at 25 deg
    rot = run(lambda t: np.array([np.sqrt(3.0), 0.0, 1.0]), 400)[-1][5]
    assert np.degrees(np.arccos(rot[2, 2])) == pytest.approx(25.0, abs=1e-3)
    # a moving target: the analytic derivatives match the differences of the directions
    seq = run(lambda t: np.array([np.sin(0.6 * t), 0.8 * np.cos(0.9 * t), 9.81]), 600)
    for k in (300, 450):
        d1 = (seq[k + 1][0] - seq[k - 1][0]) / (2 * dt)
        d2 = (seq[k + 1][0] - 2 * seq[k][0] + seq[k - 1][0]) / dt**2
        assert np.allclose(seq[k][1], d1, atol=2e-4)
        assert np.allclose(seq[k][2], d2, atol=2e-3)
        assert np.allclose(seq[k][4], (seq[k + 1][3] - seq[k - 1][3]) / (2 * dt), atol=2e-4)
