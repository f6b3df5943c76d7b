"""Rotors: the first-order speed lag in the plant, the X rotor map and the onboard mixer.

Expected values are derived here: the lag's step response from its ODE (and the
exact RK4 recursion of a linear ODE), the rotor map from forces at the rotor
positions, the mixer's saturation from the priorities in its docstring.
"""

import numpy as np
import pytest
from quadlift.sim.layout import Q_WMIN
from quadlift.sim.model import PlantModel
from quadlift.sim.rotors import mix, rotor_wrench
from quadlift.sim.simulator import Plant
from quadlift.sim.state import hover_state

from quadlift.mission import load_mission

V = load_mission(None).vehicle
ARM, CT, CD, TAU = V.arm_length_m, V.thrust_coeff, V.drag_coeff, V.rotor_time_constant_s
WMAX = V.rotor_speed_max_rad_s  # 900 rad/s
assert TAU == 0.05  # the paper's 20 / (s + 20)


@pytest.fixture
def hover():
    m = load_mission(None)
    model = PlantModel.from_mission(m)
    f = m.formation
    x, wcmd, _ = hover_state(model, np.array([0.0, 0.0, 15.0]), np.array(f.desired_roll_rad),
                             np.array(f.desired_pitch_rad))
    return model, x, wcmd


def rk4_gain(z):
    """One RK4 step of dw/dt = -w / tau multiplies w by R(-z), z = dt / tau."""
    return 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24


def step_response(plant, n_steps):
    out = []
    for _ in range(n_steps):
        plant.advance(1)
        out.append(plant.rotor_speeds())
    return np.array(out)  # (n_steps, N, 4)


# --------------------------------------------------------------------------------------
# rotor lag 20 / (s + 20)


def test_rotor_speed_follows_command_step_with_50ms_lag(hover):
    model, x, wcmd = hover
    dt = 1e-3
    w0 = wcmd.copy()  # hover speed, ~404 rad/s; rotors start there
    target = np.full_like(w0, 500.0)
    plant = Plant(model, x, dt, wcmd=target)
    w = step_response(plant, 250)  # 5 time constants
    k = np.arange(1, 251)[:, None, None]
    z = dt / TAU
    exact = target + (w0 - target) * np.exp(-k * dt / TAU)  # 1 - exp(-t/tau) of the step
    rk4 = target + (w0 - target) * rk4_gain(z) ** k  # what RK4 does to a linear ODE, exactly
    np.testing.assert_allclose(w, rk4, rtol=1e-12)
    # |R^k - e^{-kz}| <= k |R - e^{-z}| since both are in (0, 1): the RK4 accuracy bound
    bound = k * abs(rk4_gain(z) - np.exp(-z)) * np.abs(target - w0) + 1e-12
    assert np.all(np.abs(w - exact) <= bound)
    assert bound.max() < 1e-6  # rad/s: the lag is integrated essentially exactly
    frac = (w[49] - w0) / (target - w0)  # t = tau = 50 ms
    np.testing.assert_allclose(frac, 1 - np.exp(-1), rtol=1e-8)


def test_rotor_commands_are_clipped_to_limits(hover):
    model, x, wcmd = hover
    model.quads[:, Q_WMIN] = 150.0  # a non-zero minimum so that both clips show
    dt = 1e-3
    cmd = np.array([[1200.0, 950.0, 900.0, 899.0],  # above w_max = 900 -> 900
                    [50.0, -100.0, 150.0, 151.0],  # below w_min = 150 -> 150
                    [1e6, -1e6, 600.0, 300.0],
                    wcmd[3]])
    plant = Plant(model, x, dt, wcmd=cmd)
    w = step_response(plant, 300)
    effective = np.clip(cmd, 150.0, WMAX)
    k = np.arange(1, 301)[:, None, None]
    expected = effective + (wcmd - effective) * rk4_gain(dt / TAU) ** k
    np.testing.assert_allclose(w, expected, rtol=1e-12)
    assert w.max() <= WMAX and w.min() >= 150.0 - 1e-9
    np.testing.assert_array_equal(plant.wcmd, cmd)  # the plant clips internally, keeps the command


# --------------------------------------------------------------------------------------
# rotor map (eqs. 9-12)


def test_rotor_wrench_is_forces_at_the_rotor_positions():
    """X layout, rotors at (+-l, +-l, 0): 1 front-right, 2 front-left, 3 rear-left, 4 rear-right."""
    pos = ARM * np.array([[1, -1, 0], [1, 1, 0], [-1, 1, 0], [-1, -1, 0]], dtype=float)
    spin = np.array([1, -1, 1, -1])  # drag moment signs: 1 and 3 one way, 2 and 4 the other
    rng = np.random.default_rng(3)
    for _ in range(20):
        w = rng.uniform(0, WMAX, 4)
        f = CT * w**2
        torque = sum(np.cross(p, [0.0, 0.0, fj]) for p, fj in zip(pos, f, strict=True))
        torque[2] += CD * np.sum(spin * w**2)
        np.testing.assert_allclose(rotor_wrench(w, ARM, CT, CD), [f.sum(), *torque], rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------------------
# mixer


def mix_wrench(thrust, tx, ty, tz, wmin=0.0, wmax=WMAX):
    out = np.zeros(4)
    sat = mix(thrust, tx, ty, tz, ARM, CT, CD, wmin, wmax, out)
    return np.array(rotor_wrench(out, ARM, CT, CD)), out, bool(sat)


def _round_trip(w, wmin):
    wrench = np.array(rotor_wrench(w, ARM, CT, CD))
    back, speeds, sat = mix_wrench(*wrench, wmin=wmin)
    assert not sat
    np.testing.assert_allclose(speeds, w, rtol=1e-9)
    np.testing.assert_allclose(back, wrench, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("wmin", [0.0, 150.0])
def test_mixer_round_trip_is_identity_near_hover(wmin):
    """Every rotor within +-30% of the 404 rad/s hover speed: the mixer inverts exactly."""
    rng = np.random.default_rng(4)
    for _ in range(500):
        _round_trip(rng.uniform(0.7 * 404.0, 1.3 * 404.0, 4), wmin)


@pytest.mark.parametrize("wmin", [0.0, 150.0])
def test_mixer_round_trip_is_identity_inside_limits(wmin):
    """The docstring: 'Inside the limits the mixer is the exact inverse of the forward map'."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        _round_trip(rng.uniform(wmin + 1.0, WMAX - 1.0, 4), wmin)


def test_mixer_does_not_cut_roll_pitch_that_yaw_makes_feasible():
    w = np.array([325.90992379, 154.31537786, 199.77379055, 865.33165537])  # all inside [0, 900]
    wrench = np.array(rotor_wrench(w, ARM, CT, CD))  # (96.5 N, -33.2, 27.7, -1.32 N m)
    back, _, sat = mix_wrench(*wrench)
    # before the fix: (96.5, -21.1, 17.5, -1.32): roll/pitch cut by 37%, yaw kept in full
    np.testing.assert_allclose(back, wrench, rtol=1e-9)
    assert not sat


HOVER_T = 4 * CT * 400.0**2  # 67.2 N, rotors at 400 rad/s
FMAX = CT * WMAX**2


def test_mixer_sacrifices_yaw_first():
    # roll/pitch fits, yaw does not: thrust and roll/pitch exact, yaw as large as fits
    back, speeds, sat = mix_wrench(HOVER_T, 2.0, -1.0, 5.0)
    assert sat
    np.testing.assert_allclose(back[:3], [HOVER_T, 2.0, -1.0], rtol=1e-9)
    assert 0.0 < back[3] < 5.0
    # largest feasible yaw: some rotor at a limit
    assert np.isclose(speeds, WMAX).any() or np.isclose(speeds, 0.0, atol=1e-6).any()
    # pure yaw: the room is min(F_max - T/4, T/4 - F_min) per rotor, analytically
    back, _, sat = mix_wrench(HOVER_T, 0.0, 0.0, -5.0)
    room = min(FMAX - HOVER_T / 4, HOVER_T / 4)
    assert sat
    np.testing.assert_allclose(back, [HOVER_T, 0.0, 0.0, -4 * room * CD / CT], rtol=1e-9, atol=1e-9)


def test_mixer_keeps_thrust_then_roll_pitch_direction():
    tx, ty, tz = 80.0, -60.0, 0.3  # far beyond what 4 rotors at 67 N total can make
    back, speeds, sat = mix_wrench(HOVER_T, tx, ty, tz)
    assert sat
    assert back[0] == pytest.approx(HOVER_T, rel=1e-9)
    s = back[1] / tx
    assert 0.0 < s < 1.0
    assert back[2] == pytest.approx(s * ty, rel=1e-9)  # same direction, scaled
    # yaw never takes room from roll/pitch: the same roll/pitch as when no yaw is asked
    alone, speeds_alone, _ = mix_wrench(HOVER_T, tx, ty, 0.0)
    np.testing.assert_allclose(back[1:3], alone[1:3], rtol=1e-9)
    assert np.isclose(speeds_alone, WMAX).any() or np.isclose(speeds_alone, 0.0, atol=1e-6).any()
    assert back[3] * tz >= -1e-12 and abs(back[3]) <= tz


@pytest.mark.parametrize("wmin", [0.0, 150.0])
def test_mixer_clips_thrust(wmin):
    back, speeds, sat = mix_wrench(5 * FMAX, 1.0, 1.0, 0.1, wmin=wmin)
    assert sat
    np.testing.assert_allclose(speeds, WMAX)  # full thrust leaves no room for torque
    np.testing.assert_allclose(back, [4 * FMAX, 0.0, 0.0, 0.0], atol=1e-9)
    back, speeds, sat = mix_wrench(-10.0, 0.0, 0.0, 0.0, wmin=wmin)
    assert sat
    np.testing.assert_allclose(speeds, wmin, atol=1e-9)
    np.testing.assert_allclose(back[0], 4 * CT * wmin**2, atol=1e-9)


@pytest.mark.parametrize("wmin", [0.0, 150.0])
def test_mixer_saturation_priorities_random_wrenches(wmin):
    """Over random wrenches: thrust = clip(T), roll/pitch scaled along its direction, yaw
    scaled with its sign, speeds within limits, and the flag says whether anything was lost."""
    fmin = CT * wmin**2
    rng = np.random.default_rng(5)
    for _ in range(2000):
        want = np.array([rng.uniform(-50, 400), *rng.uniform(-60, 60, 2), rng.uniform(-3, 3)])
        if rng.uniform() < 0.5:  # many small torques too, where only yaw or nothing saturates
            want[1:] *= 0.02
        back, speeds, sat = mix_wrench(*want, wmin=wmin)
        assert np.all(speeds >= wmin - 1e-9) and np.all(speeds <= WMAX + 1e-9)
        t_exp = np.clip(want[0], 4 * fmin, 4 * FMAX)
        assert back[0] == pytest.approx(t_exp, rel=1e-9, abs=1e-9)
        rp, rp_want = back[1:3], want[1:3]
        assert abs(rp[0] * rp_want[1] - rp[1] * rp_want[0]) <= 1e-9 * (1 + rp_want @ rp_want)
        assert rp @ rp_want >= 0.0 and np.linalg.norm(rp) <= np.linalg.norm(rp_want) * (1 + 1e-9)
        assert back[3] * want[3] >= -1e-12 and abs(back[3]) <= abs(want[3]) * (1 + 1e-9) + 1e-12
        lost = not np.allclose(back, want, rtol=1e-7, atol=1e-7)
        assert sat == lost
