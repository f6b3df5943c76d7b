"""The compiled plant (quadlift.sim.plant via quadlift.sim.simulator.Plant) against physical laws.

Every expected value here comes from mechanics (docs/MODEL.md section 2), not from a
stored run: static equilibrium, conservation of momentum and energy, the
spring-damper cable law, determinism, the payload-drop event and the RK4
stability limit of the linearised plant.
"""

import numpy as np
import pytest
from quadlift.sim.layout import POS, QUAT, RATE, ROTORS, VEL, quad_offset, state_size
from quadlift.sim.model import PlantModel
from quadlift.sim.simulator import Plant
from quadlift.sim.stability import rk4_margin
from quadlift.sim.state import hover_state
from quadlift.sim.wind import gusts_for

from quadlift.geometry import quat_to_matrix
from quadlift.mission import load_mission

G = 9.81
HOVER_AT = np.array([0.0, 0.0, 15.0])


@pytest.fixture(scope="module")
def mission():
    return load_mission(None)


@pytest.fixture
def model(mission):
    return PlantModel.from_mission(mission)


def paper_hover(model, mission):
    """Static hover at the paper's desired square formation (25/25 deg)."""
    f = mission.formation
    return hover_state(model, HOVER_AT, np.array(f.desired_roll_rad), np.array(f.desired_pitch_rad))


def bodies(model):
    """(state offset, mass, inertia diagonal) of the payload and every quadrotor."""
    out = [(0, model.payload[0], model.payload[1:4])]
    out += [(quad_offset(i), model.quads[i, 0], model.quads[i, 1:4]) for i in range(model.n)]
    return out


def cable_geometry(model, x):
    """Per cable: length L, unit vector n (payload -> quadrotor), dL/dt, from the state."""
    rp = quat_to_matrix(x[QUAT:QUAT + 4])
    w = x[RATE:RATE + 3]
    out = []
    for i in range(model.n):
        b = model.cables[i, :3]
        o = quad_offset(i)
        d = x[o + POS:o + POS + 3] - (x[POS:POS + 3] + rp @ b)
        length = np.linalg.norm(d)
        n = d / length
        rel_v = x[o + VEL:o + VEL + 3] - (x[VEL:VEL + 3] + rp @ np.cross(w, b))
        out.append((length, n, rel_v @ n))
    return out


def reference_derivative(model, x, wcmd):
    """Newton-Euler of docs/MODEL.md section 2 in plain numpy (no gusts): the kernel's spec."""
    dx = np.zeros_like(x)
    rp = quat_to_matrix(x[QUAT:QUAT + 4])
    force_p = np.array([0.0, 0.0, -model.payload[0] * model.gravity])
    moment_p = np.zeros(3)
    tensions = np.zeros(model.n)
    for i, (length, n, ldot) in enumerate(cable_geometry(model, x)):
        k, c, l0 = model.cables[i, 3:6]
        t = max(0.0, k * (length - l0) + c * ldot) if length > l0 else 0.0
        tensions[i] = t
        force_p += t * n
        moment_p += np.cross(model.cables[i, :3], rp.T @ (t * n))
        o = quad_offset(i)
        m, jq, (arm, ct, cd, tau, wmin, wmax) = model.quads[i, 0], model.quads[i, 1:4], model.quads[i, 4:]
        w = x[o + ROTORS:o + ROTORS + 4]
        f = ct * w**2
        thrust = f.sum()
        torque = np.array([arm * (f[1] + f[2] - f[0] - f[3]), arm * (f[2] + f[3] - f[0] - f[1]),
                           cd * (w[0] ** 2 - w[1] ** 2 + w[2] ** 2 - w[3] ** 2)])
        rq = quat_to_matrix(x[o + QUAT:o + QUAT + 4])
        dx[o + POS:o + POS + 3] = x[o + VEL:o + VEL + 3]
        dx[o + VEL:o + VEL + 3] = (thrust * rq[:, 2] - t * n) / m + [0.0, 0.0, -model.gravity]
        dx[o + QUAT:o + QUAT + 4] = quat_rate(x[o + QUAT:o + QUAT + 4], x[o + RATE:o + RATE + 3])
        wq = x[o + RATE:o + RATE + 3]
        dx[o + RATE:o + RATE + 3] = (torque - np.cross(wq, jq * wq)) / jq
        dx[o + ROTORS:o + ROTORS + 4] = (np.clip(wcmd[i], wmin, wmax) - w) / tau  # 1/(tau s + 1)
    mp, jp = model.payload[0], model.payload[1:4]
    wp = x[RATE:RATE + 3]
    dx[POS:POS + 3] = x[VEL:VEL + 3]
    dx[VEL:VEL + 3] = force_p / mp
    dx[QUAT:QUAT + 4] = quat_rate(x[QUAT:QUAT + 4], wp)
    dx[RATE:RATE + 3] = (moment_p - np.cross(wp, jp * wp)) / jp
    return dx, tensions


def quat_rate(q, w):
    """dq/dt = 1/2 q (x) (0, w), body rates, scalar-first."""
    qw, qx, qy, qz = q
    return 0.5 * np.array([-qx * w[0] - qy * w[1] - qz * w[2], qw * w[0] + qy * w[2] - qz * w[1],
                           qw * w[1] + qz * w[0] - qx * w[2], qw * w[2] + qx * w[1] - qy * w[0]])


# --------------------------------------------------------------------------------------
# static hover


def test_hover_equilibrium_holds_and_tensions_match_statics(model, mission):
    x0, wcmd, tens = paper_hover(model, mission)
    plant = Plant(model, x0, mission.rates.physics_dt_s, wcmd=wcmd)
    drift = 0.0
    for _ in range(10):  # 10 s in 1 s blocks; the worst position drift of any body
        plant.advance(1000)
        for o, _m, _j in bodies(model):
            drift = max(drift, np.linalg.norm(plant.x[o + POS:o + POS + 3] - x0[o + POS:o + POS + 3]))
    assert plant.t == pytest.approx(10.0)
    assert drift < 1e-3
    # Square formation, cable angles +-phi, +-theta: each cable's unit vector is
    # [cos phi sin theta, -sin phi, cos phi cos theta], so its vertical component is
    # cos(phi) cos(theta) and four equal tensions carry m_P g: T = m_P g / (N cos phi cos theta).
    phi, theta = np.radians(25.0), np.radians(25.0)
    expected = mission.payload.mass_kg * G / (4 * np.cos(phi) * np.cos(theta))
    assert expected == pytest.approx(35.83, abs=0.01)  # docs/DEVIATIONS.md, finding 1
    np.testing.assert_allclose(tens, expected, rtol=1e-3)
    np.testing.assert_allclose(plant.tension, expected, rtol=1e-3)
    assert plant.slack_steps.sum() == 0 and plant.slack_events.sum() == 0


def test_hover_thrust_balances_gravity_plus_cable(model, mission):
    """Each quadrotor's rotor thrust is m_Q g up plus its cable's pull, along its body z."""
    x0, wcmd, tens = paper_hover(model, mission)
    ct = model.quads[0, 5]
    for i, (_l, n, _ld) in enumerate(cable_geometry(model, x0)):
        o = quad_offset(i)
        thrust = 4 * ct * wcmd[i, 0] ** 2
        need = tens[i] * n + [0.0, 0.0, model.quads[i, 0] * G]
        body_z = quat_to_matrix(x0[o + QUAT:o + QUAT + 4])[:, 2]
        np.testing.assert_allclose(thrust * body_z, need, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(x0[o + ROTORS:o + ROTORS + 4], wcmd[i])


# --------------------------------------------------------------------------------------
# the kernel is Newton-Euler


def test_derivative_matches_newton_euler(model, mission):
    """At a generic (tilted, moving, spinning) state the kernel equals a numpy Newton-Euler."""
    x0, wcmd, _ = paper_hover(model, mission)
    rng = np.random.default_rng(7)
    x = x0.copy()
    for o, _m, _j in bodies(model):
        x[o + POS:o + POS + 3] += 1e-3 * rng.standard_normal(3)  # mm: cables stretch or slacken
        x[o + VEL:o + VEL + 3] = 0.3 * rng.standard_normal(3)
        q = x[o + QUAT:o + QUAT + 4] + 0.1 * rng.standard_normal(4)
        x[o + QUAT:o + QUAT + 4] = q / np.linalg.norm(q)
        x[o + RATE:o + RATE + 3] = rng.standard_normal(3)
    for i in range(model.n):  # unequal rotor speeds: torques about all three axes
        o = quad_offset(i)
        x[o + ROTORS:o + ROTORS + 4] = wcmd[i] * (1 + 0.1 * rng.standard_normal(4))
    cmd = wcmd * rng.uniform(0.0, 2.5, wcmd.shape)  # some beyond w_max = 900 rad/s
    assert cmd.max() > model.quads[0, 9]
    plant = Plant(model, x, 1e-3, wcmd=cmd)
    expected, tens = reference_derivative(model, x, cmd)
    got = plant.derivative()
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(plant.tension, tens, rtol=1e-10, atol=1e-9)
    assert (tens > 0).any() and (tens == 0).any()  # both branches of the cable law exercised


# --------------------------------------------------------------------------------------
# the cable law (eq. 13, unilateral)


def _move_quad_along_cable(model, x, i, dl, ldot):
    """Quadrotor i moved dl further along its cable, with cable-length rate ldot (payload still)."""
    x = x.copy()
    x[VEL:VEL + 3] = 0.0
    x[RATE:RATE + 3] = 0.0
    _l, n, _ld = cable_geometry(model, x)[i]
    o = quad_offset(i)
    x[o + POS:o + POS + 3] += dl * n
    side = np.cross(n, [0.0, 0.0, 1.0])  # a sideways velocity does not change the length
    x[o + VEL:o + VEL + 3] = ldot * n + 0.2 * side
    return x


def test_stretched_cable_moving_apart_carries_k_dl_plus_c_dldot(model, mission):
    x0, wcmd, _ = paper_hover(model, mission)
    x = _move_quad_along_cable(model, x0, 0, 2e-3, 0.05)
    x[RATE:RATE + 3] = [0.3, -0.2, 0.5]  # the attachment point moves too
    plant = Plant(model, x, 1e-3, wcmd=wcmd)
    dx = plant.derivative()
    k, c, l0 = model.cables[0, 3:6]
    length, n, ldot = cable_geometry(model, x)[0]
    assert length > l0 and ldot > 0
    expected = k * (length - l0) + c * ldot
    assert plant.tension[0] == pytest.approx(expected, rel=1e-12)
    # the cable pulls the quadrotor back along -n: its acceleration is (thrust - T n)/m - g
    o = quad_offset(0)
    thrust = 4 * model.quads[0, 5] * wcmd[0, 0] ** 2 * quat_to_matrix(x[o + QUAT:o + QUAT + 4])[:, 2]
    acc = (thrust - expected * n) / model.quads[0, 0] + [0.0, 0.0, -G]
    np.testing.assert_allclose(dx[o + VEL:o + VEL + 3], acc, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(
    "dl, ldot",
    [(-1e-2, 0.0), (-1e-2, 10.0),  # shorter than rest length, even when moving apart fast
     (1e-3, -1.0)],  # stretched but closing fast: k dL + c dL/dt = 100 - 200 < 0 N
)
def test_cable_cannot_push(model, mission, dl, ldot):
    x0, wcmd, _ = paper_hover(model, mission)
    x = _move_quad_along_cable(model, x0, 0, dl, ldot)
    plant = Plant(model, x, 1e-3, wcmd=wcmd)
    dx = plant.derivative()
    assert plant.tension[0] == 0.0
    # quadrotor 0 feels only its thrust and gravity
    o = quad_offset(0)
    thrust = 4 * model.quads[0, 5] * wcmd[0, 0] ** 2 * quat_to_matrix(x[o + QUAT:o + QUAT + 4])[:, 2]
    acc = thrust / model.quads[0, 0] + [0.0, 0.0, -G]
    np.testing.assert_allclose(dx[o + VEL:o + VEL + 3], acc, rtol=1e-12, atol=1e-12)
    # the payload feels the other three cables only
    pull = sum(t * n for t, (_l, n, _ld) in zip(plant.tension, cable_geometry(model, x), strict=True))
    np.testing.assert_allclose(dx[VEL:VEL + 3], pull / model.payload[0] + [0.0, 0.0, -G],
                               rtol=1e-12, atol=1e-9)


def free_model(model, damping=0.0):
    """The paper's bodies and cables with gravity, rotors, events and (optionally) damping off."""
    m = model.copy()
    m.gravity = 0.0
    m.cables[:, 4] = damping
    m.events = np.zeros((0, 5))
    return m


def test_slack_cable_is_ballistic_then_bounces(model):
    """Zero g: quadrotor 0 drifts 1 mm towards its rest length at 0.1 m/s, the others (2 cm
    short) stay slack.

    While slack nothing moves but quadrotor 0, at constant velocity; its cable becomes
    taut after 10 ms, pulls like a damped spring and lets go when k s + c ds/dt reaches
    0 (a cable cannot push). The slack counters agree with the tensions step by step.
    """
    m = free_model(model, damping=model.cables[0, 4])
    n = m.n
    x = np.zeros(state_size(n))
    x[QUAT] = 1.0
    dirs = []
    for i in range(n):
        b = m.cables[i, :3]
        u = np.array([b[0], b[1], 0.0]) / np.hypot(b[0], b[1])  # outward, horizontal
        o = quad_offset(i)
        x[o + POS:o + POS + 3] = b + (m.cables[i, 5] - (1e-3 if i == 0 else 2e-2)) * u
        x[o + QUAT] = 1.0
        dirs.append(u)
    x[quad_offset(0) + VEL:quad_offset(0) + VEL + 3] = 0.1 * dirs[0]
    dt = 1e-4
    plant = Plant(m, x, dt)
    taut = []
    for _ in range(300):
        plant.advance(1)
        taut.append(plant.tension > 0.0)
        if plant.step == 99:  # still slack: exact ballistic motion, payload untouched
            np.testing.assert_array_equal(plant.x[:13], x[:13])
            o = quad_offset(0)
            np.testing.assert_allclose(plant.x[o + VEL:o + VEL + 3], 0.1 * dirs[0], rtol=0, atol=1e-15)
    taut = np.array(taut)
    assert int(np.argmax(taut[:, 0])) in (100, 101)  # L reaches L0 at t = 10 ms, up to rounding
    assert not taut[:, 1:].any()
    # Contact: the corner of the payload is lighter than the payload (it also rotates):
    # 1/m_eff = 1/m_P + sum_k ((b x u)_k)^2 / J_k, reduced mass mu = m_Q m_eff / (m_Q + m_eff).
    # s = A e^{-a t} sin(w t), a = c / (2 mu), w^2 = k/mu - a^2; T = k s + c ds/dt = 0 when
    # tan(w t) = -c w / (k - c a): the release comes before the half period pi / w.
    k, c = m.cables[0, 3], m.cables[0, 4]
    bxu = np.cross(m.cables[0, :3], dirs[0])
    m_eff = 1.0 / (1.0 / m.payload[0] + np.sum(bxu**2 / m.payload[1:4]))
    mu = m.quads[0, 0] * m_eff / (m.quads[0, 0] + m_eff)
    a = c / (2 * mu)
    w = np.sqrt(k / mu - a * a)
    release = (np.pi - np.arctan(c * w / (k - c * a))) / w  # 7.6 ms
    contact = int(taut[:, 0].sum()) * dt
    assert abs(contact - release) < 3 * dt
    # counters: every step whose start tension is zero is a slack step; taut -> slack is an event
    np.testing.assert_array_equal(plant.slack_steps, (~taut).sum(axis=0))
    np.testing.assert_array_equal(plant.slack_events, [2, 1, 1, 1])


# --------------------------------------------------------------------------------------
# conservation laws (gravity, damping, thrust and wind off)


def spinning_star(m, omega, radial=0.0, rock=0.0, noise=0.0, seed=0):
    """The cables horizontal and radial, the assembly spinning rigidly about the vertical axis.

    Each quadrotor's cable carries the centripetal force m_Q omega^2 rho (a stretch of
    mm), so moderate perturbations keep every cable taut. Perturbations on top of the
    rigid spin: ``radial`` m/s along the cables on the quadrotors (1, 0.5, 1, 0.5 times),
    ``rock`` rad/s of payload roll (and half of it in pitch), ``noise`` random velocities
    and rates on every body. Rotor speeds and commands are 0.
    """
    n = m.n
    x = np.zeros(state_size(n))
    x[QUAT] = 1.0
    radial_dirs = []
    for i in range(n):
        b = m.cables[i, :3]
        u = np.array([b[0], b[1], 0.0]) / np.hypot(b[0], b[1])
        mass, k, l0 = m.quads[i, 0], m.cables[i, 3], m.cables[i, 5]
        rho = (np.hypot(b[0], b[1]) + l0) / (1 - mass * omega**2 / k)  # k (rho - |b_xy| - L0) = m w^2 rho
        o = quad_offset(i)
        x[o + POS:o + POS + 3] = rho * u + [0.0, 0.0, b[2]]
        x[o + QUAT] = 1.0
        radial_dirs.append(u)
    rng = np.random.default_rng(seed)
    for o, _m, _j in bodies(m):
        x[o + VEL:o + VEL + 3] = np.cross([0.0, 0.0, omega], x[o + POS:o + POS + 3])
        x[o + VEL:o + VEL + 3] += noise * rng.standard_normal(3)
        x[o + RATE:o + RATE + 3] = [0.0, 0.0, omega]
        x[o + RATE:o + RATE + 3] += noise * rng.standard_normal(3)
    for i, u in enumerate(radial_dirs):
        x[quad_offset(i) + VEL:quad_offset(i) + VEL + 3] += radial * (0.5 if i % 2 else 1.0) * u
    x[RATE:RATE + 2] += [rock, 0.5 * rock]
    return x


def invariants(m, x):
    """Total linear momentum, angular momentum about the origin, energy; and the momentum scale."""
    p, h, e, scale = np.zeros(3), np.zeros(3), 0.0, 0.0
    for o, mass, j in bodies(m):
        r, v, w = x[o + POS:o + POS + 3], x[o + VEL:o + VEL + 3], x[o + RATE:o + RATE + 3]
        p += mass * v
        h += mass * np.cross(r, v) + quat_to_matrix(x[o + QUAT:o + QUAT + 4]) @ (j * w)
        e += 0.5 * mass * v @ v + 0.5 * w @ (j * w)
        scale += mass * np.linalg.norm(v)
    for i, (length, _n, _ld) in enumerate(cable_geometry(m, x)):
        stretch = length - m.cables[i, 5]
        if stretch > 0.0:
            e += 0.5 * m.cables[i, 3] * stretch**2
    return p, h, e, scale


def run_invariants(m, x0, dt, horizon, every=1e-3):
    plant = Plant(m, x0, dt)
    per = int(round(every / dt))
    out = [invariants(m, x0)]
    for _ in range(int(round(horizon / every))):
        plant.advance(per)
        out.append(invariants(m, plant.x))
    return plant, out


def test_momentum_is_conserved(model):
    m = free_model(model)
    x0 = spinning_star(m, omega=6.0, radial=0.2, rock=0.5, noise=0.3)
    plant, inv = run_invariants(m, x0, 1e-4, 0.1)
    assert plant.slack_steps.sum() == 0  # the run stays in the taut regime
    p0, h0, _e0, scale = inv[0]
    # P0 is ~0 by symmetry, so its error is measured against sum |m v| (the size of its terms)
    for p, h, _e, _s in inv[1:]:
        assert np.linalg.norm(p - p0) / scale < 1e-9
        assert np.linalg.norm(h - h0) / np.linalg.norm(h0) < 1e-9
    assert np.linalg.norm(h0) > 500  # a real spin: about 1e3 kg m^2/s


@pytest.mark.parametrize(
    "perturbation, ratio",
    [
        # quadrotors vibrating along their cables in the spinning frame (Coriolis and
        # centrifugal coupling): a nonlinear motion, the generic RK4 energy error O(dt^4)
        (dict(radial=0.4), 16.0),
        # the payload rocking on its stiff cables (the fastest mode, ~ 500 1/s), nearly a
        # linear oscillator: there RK4's O(dt^4) global error is a pure phase error and
        # the energy (amplitude) error is O(dt^5), since |R(i theta)|^2 = 1 - theta^6 / 72
        (dict(rock=1.0), 32.0),
    ],
    ids=["vibrating-quadrotors-dt4", "rocking-payload-dt5"],
)
def test_energy_error_order_in_dt(model, perturbation, ratio):
    """The worst energy error over 20 ms, dt = 0.2, 0.1, 0.05 ms: 16x (or 32x) per halving.

    Tolerance 20% of the ratio. The error is A dt^p + B dt^(p+1) + rounding: with
    |lambda| dt <= 0.1 for the fastest mode at dt = 0.2 ms the next term moves the ratio
    by a few percent (measured 15.7, 16.5 and 32.0, 32.2); rounding in E is ~2-3e-15 of
    E0 (measured with dt = 12.5 us), <= 7% of the smallest error (~4e-14 of E0). 20% keeps
    the two orders apart (19.2 < 25.6) and far from 8 (3rd order) or ~1 (an O(1) force
    error, e.g. a wrong sign in a moment, makes the energy drift whatever dt).
    """
    m = free_model(model)
    x0 = spinning_star(m, omega=6.0, **perturbation)
    errors = []
    for dt in (2e-4, 1e-4, 5e-5):
        plant, inv = run_invariants(m, x0, dt, 0.02)
        assert plant.slack_steps.sum() == 0
        e0 = inv[0][2]
        errors.append(max(abs(e - e0) for _p, _h, e, _s in inv[1:]) / e0)
    errors = np.array(errors)
    assert errors[0] < 1e-10
    np.testing.assert_allclose(errors[:-1] / errors[1:], ratio, rtol=0.2)


def test_damping_only_dissipates(model):
    """With the cables' dampers on, energy never increases (dE/dt = -sum c (dL/dt)^2)."""
    m = free_model(model, damping=model.cables[0, 4])
    x0 = spinning_star(m, omega=6.0, radial=0.2, rock=0.5, noise=0.3)
    plant, inv = run_invariants(m, x0, 1e-4, 0.05)
    assert plant.slack_steps.sum() == 0
    energy = np.array([e for _p, _h, e, _s in inv])
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < energy[0] * (1 - 1e-4)  # and the vibration does decay


# --------------------------------------------------------------------------------------
# determinism, events


def test_same_seed_same_commands_bit_identical(model, mission):
    x0, wcmd, _ = paper_hover(model, mission)
    gusts = gusts_for(mission)
    a = Plant(model, x0, 1e-3, gusts=gusts, wcmd=wcmd)
    b = Plant(model, x0, 1e-3, gusts=gusts_for(mission), wcmd=wcmd)
    a.advance(2000)
    for _ in range(20):  # chunking must not matter: time is the step index
        b.advance(100)
    assert a.t == b.t == pytest.approx(2.0)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.tension, b.tension)
    c = Plant(model, x0, 1e-3, gusts=gusts_for(mission.with_seed(2)), wcmd=wcmd)
    c.advance(2000)
    assert np.abs(c.x - a.x).max() > 1e-6  # the gusts do act, and the seed picks them


def test_payload_drop_event(model, mission):
    """The paper's drop at t = 60 s: 12 kg -> 2.5 kg, J -> diag(0.15, 0.15, 0.32)."""
    x0, wcmd, tens = paper_hover(model, mission)
    plant = Plant(model, x0, mission.rates.physics_dt_s, wcmd=wcmd)
    plant.advance(60_000)  # the last step before the event ran from 59.999 s to 60 s
    assert plant.t == pytest.approx(60.0)
    np.testing.assert_array_equal(plant.model.payload, [12.0, 0.3, 0.3, 0.65])
    np.testing.assert_allclose(plant.x[:3], x0[:3], atol=1e-9)  # the hover held exactly until now
    vz_before = plant.x[VEL + 2]
    plant.advance(1)  # the step from 60 s on runs with the new payload
    np.testing.assert_array_equal(plant.model.payload, [2.5, 0.15, 0.15, 0.32])
    np.testing.assert_array_equal(model.payload, [12.0, 0.3, 0.3, 0.65])  # the caller's model untouched
    # the cables still hold 12 kg worth of tension: the 2.5 kg payload shoots up at
    # a0 = (T_z - m g)/m = (12/2.5 - 1) g. Over the first step after the event, damping
    # (4 c cos^2(25 deg) / m = 263 1/s) and the relaxing stretch only lower that:
    # dv = a0 dt (1 - 263 dt / 2 - ...) ~ 0.87 a0 dt; before it, dv was zero.
    a0 = (12.0 / 2.5 - 1.0) * G
    assert abs(vz_before) < 1e-9
    assert 0.8 * a0 * 1e-3 < plant.x[VEL + 2] - vz_before < a0 * 1e-3


# --------------------------------------------------------------------------------------
# RK4 stability margin (sim.stability, documented in sim/plant.py)


@pytest.mark.parametrize(
    "after_drop, documented",
    [(False, 9.2), (True, 6.4)],  # sim/plant.py: "dt could grow by 9.2x (before) and 6.4x (after)"
)
def test_rk4_margin_at_paper_hover(model, mission, after_drop, documented):
    if after_drop:
        model.payload[:] = model.events[0, 1:]
    x0, wcmd, _ = paper_hover(model, mission)
    plant = Plant(model, x0, 1e-3, wcmd=wcmd)
    margin, mode = rk4_margin(plant)
    assert margin > 1.0
    assert margin == pytest.approx(documented, abs=0.05)
    assert mode.real < 0 and abs(mode.imag) > 100  # the payload bouncing on its cables
    dt_crit = documented * 1e-3  # ~9.2 ms before the drop, ~6.4 ms after
    assert rk4_margin(plant, dt=0.97 * dt_crit)[0] > 1.0
    assert rk4_margin(plant, dt=1.03 * dt_crit)[0] < 1.0
    # ... and the real integrator agrees: a 1e-6 perturbation stays small 5% below the
    # limit and grows by orders of magnitude 5% above it
    dx = 1e-6 * np.random.default_rng(1).standard_normal(x0.size)
    dev = {}
    for f in (0.95, 1.05):
        p = Plant(model, x0 + dx, f * margin * 1e-3, wcmd=wcmd)
        p.advance(400)
        dev[f] = np.abs(p.x - x0).max()
    assert dev[0.95] < 1e-3 and dev[1.05] > 1e-2
