"""Wind gusts (quadlift.sim.wind): bounds, shape, seeding, kernel sampling, how the plant applies them."""

import dataclasses

import numpy as np
import pytest
from quadlift.sim.layout import QUAT, RATE, VEL, quad_offset
from quadlift.sim.model import PlantModel
from quadlift.sim.plant import gust_eval
from quadlift.sim.simulator import Plant
from quadlift.sim.state import hover_state
from quadlift.sim.wind import build_gusts, gusts_for

from quadlift.geometry import euler_to_quat, quat_to_matrix
from quadlift.mission import load_mission

# GustField.sample evaluates cos() on the unused slots too (start = inf) before masking them
# out with np.where: a harmless numpy warning, silenced here
pytestmark = pytest.mark.filterwarnings("ignore:invalid value encountered in cos:RuntimeWarning")

MISSION = load_mission(None)
T_GRID = np.arange(0.0, MISSION.duration_s + 1.0, 0.01)  # a bit past the end: no gusts there


def paper_bounds(n):
    """docs/MODEL.md section 2: +-10 N / +-0.01 N m on the payload, +-2 N / +-0.005 N m per quadrotor."""
    return np.concatenate([[10.0] * 3, [0.01] * 3] + [[2.0] * 3 + [0.005] * 3] * n)


@pytest.fixture(scope="module")
def field():
    return gusts_for(MISSION)


@pytest.fixture(scope="module")
def sampled(field):
    """field.sample(T_GRID), (times, channels), computed once."""
    return field.sample(T_GRID)


def test_every_channel_within_the_paper_bounds(field, sampled):
    bounds = paper_bounds(MISSION.n)
    np.testing.assert_array_equal(field.bounds, bounds)
    v = sampled
    assert v.shape == (T_GRID.size, 6 * (MISSION.n + 1))
    assert np.all(np.abs(v) <= bounds * (1 + 1e-12))
    # ... and the bounds are used, not just respected: every channel gets near its bound
    assert np.all(np.abs(v).max(axis=0) > 0.5 * bounds)
    assert np.all(np.abs(v[T_GRID > MISSION.duration_s + field.duration.max()]) == 0.0)


def test_gusts_are_disjoint_one_minus_cosine_pulses(field):
    lo_d, hi_d = MISSION.wind.gust_duration_s
    lo_g, hi_g = MISSION.wind.gust_gap_s
    for c in range(field.count.size):
        k = field.count[c]
        start, dur, amp = field.start[c, :k], field.duration[c, :k], field.amplitude[c, :k]
        assert k > 10  # 100 s of gusts lasting 1-4 s with 0-2 s gaps
        assert np.all((dur >= lo_d) & (dur <= hi_d))
        gaps = start[1:] - (start[:-1] + dur[:-1])
        assert np.all((gaps >= lo_g) & (gaps <= hi_g))  # in particular, never overlapping
        assert lo_g <= start[0] <= hi_g
        assert np.all(np.abs(amp) <= field.bounds[c])
        # the pulse: zero at its start, its amplitude at mid-duration, zero again at its end
        mid = field.sample(start + 0.5 * dur)[:, c]
        np.testing.assert_allclose(mid, amp, rtol=1e-12)
        np.testing.assert_allclose(field.sample(start)[:, c], 0.0, atol=1e-12)
        np.testing.assert_allclose(field.sample(start + dur - 1e-9)[:, c], 0.0, atol=1e-12)


def test_seeded_reproducible_and_seed_dependent(field, sampled):
    again = gusts_for(MISSION)
    for a, b in zip(dataclasses.astuple(field), dataclasses.astuple(again), strict=True):
        np.testing.assert_array_equal(a, b)
    other = gusts_for(MISSION.with_seed(MISSION.wind.seed + 1))
    assert not np.array_equal(sampled[::10], other.sample(T_GRID[::10]))


def test_a_longer_horizon_only_appends_gusts(field):
    """The SITL draws an hour of gusts, the in-process run the mission's 100 s: same start."""
    hour = gusts_for(MISSION, 3600.0)
    for c in range(field.count.size):
        k = field.count[c]
        assert hour.count[c] > k
        np.testing.assert_array_equal(hour.start[c, :k], field.start[c, :k])
        np.testing.assert_array_equal(hour.amplitude[c, :k], field.amplitude[c, :k])
        np.testing.assert_array_equal(hour.duration[c, :k], field.duration[c, :k])
        assert hour.start[c, k] >= MISSION.duration_s


def test_disabled_means_zero():
    calm_mission = MISSION.replace(wind=dataclasses.replace(MISSION.wind, enabled=False))
    calm = gusts_for(calm_mission)
    assert calm.count.sum() == 0
    assert np.all(calm.sample(T_GRID) == 0.0)
    dist = np.ones((MISSION.n + 1, 6))
    ptr = calm.new_pointer()
    for t in T_GRID[::50]:
        gust_eval(t, *calm.kernel_args, ptr, dist)
        assert np.all(dist == 0.0)


def test_kernel_sampling_equals_sample(field, sampled):
    """quadlift.sim.plant.gust_eval (forward-only cursor, as the RK4 stages use it) = GustField.sample."""

    def kernel(times):
        dist = np.zeros((MISSION.n + 1, 6))
        ptr = field.new_pointer()
        out = np.empty((len(times), dist.size))
        for k, t in enumerate(times):
            gust_eval(t, *field.kernel_args, ptr, dist)
            out[k] = dist.ravel()
        return out

    np.testing.assert_allclose(kernel(T_GRID[::5]), sampled[::5], rtol=1e-12, atol=1e-15)
    # at the stage times of a 1 kHz RK4 step (t, t + dt/2 twice, t + dt: the same time may
    # come again, never an earlier one), and exactly at every gust start
    stages = np.arange(0.0, 3.0, 5e-4)
    starts = field.start[field.start < 3.0]
    times = np.sort(np.concatenate([stages, stages[1::2], starts]))
    np.testing.assert_allclose(kernel(times), field.sample(times), rtol=1e-12, atol=1e-15)


def test_other_draw_parameters_keep_the_bounds():
    g = build_gusts(3, 10.0, 7, 1.5, 4.0, 0.02, 0.03, (0.2, 0.5), (0.0, 0.1))
    assert g.bounds.size == 6 * 4
    v = g.sample(np.arange(0.0, 11.0, 0.005))
    assert np.all(np.abs(v) <= g.bounds * (1 + 1e-12))
    assert np.all(np.abs(v).max(axis=0) > 0.5 * g.bounds)


def test_plant_applies_forces_inertial_and_moments_in_body_frame(field):
    """The gust part of the accelerations: F/m for every body, J^-1 M for the rotations.

    At the same state and time the only difference between a gusty and a calm plant is
    the gust wrench (the gyroscopic and cable terms are the same in both).
    """
    model = PlantModel.from_mission(MISSION)
    f = MISSION.formation
    x, wcmd, _ = hover_state(model, np.array([0.0, 0.0, 15.0]), np.array(f.desired_roll_rad),
                             np.array(f.desired_pitch_rad))
    x[QUAT:QUAT + 4] = euler_to_quat(0.1, -0.05, 0.3)  # not an equilibrium any more: no matter
    windy = Plant(model, x, 1e-3, gusts=field, wcmd=wcmd)
    calm = Plant(model, x, 1e-3, wcmd=wcmd)
    for step in (1234, 5678, 43210):
        windy.step = calm.step = step
        w = field.sample([windy.t])[0].reshape(-1, 6)
        assert np.abs(w).max() > 0.0
        diff = windy.derivative() - calm.derivative()
        blocks = [(0, model.payload[0], model.payload[1:4])]
        blocks += [(quad_offset(i), model.quads[i, 0], model.quads[i, 1:4]) for i in range(model.n)]
        for (o, mass, j), (force, moment) in zip(blocks, zip(w[:, :3], w[:, 3:], strict=True), strict=True):
            np.testing.assert_allclose(diff[o + VEL:o + VEL + 3], force / mass, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(diff[o + RATE:o + RATE + 3], moment / j, rtol=1e-9, atol=1e-12)
        # the payload is tilted and yawed: its body-frame moment is not the inertial one
        assert not np.allclose(quat_to_matrix(x[QUAT:QUAT + 4]) @ w[0, 3:], w[0, 3:])


def gust_impulse(field, channel, t1):
    """Exact integral over [0, t1] of one channel's 1-cosine train."""
    total = 0.0
    for t0, d, a in zip(field.start[channel], field.duration[channel], field.amplitude[channel],
                        strict=True):
        s = np.clip(t1 - t0, 0.0, d) if np.isfinite(t0) else 0.0
        total += 0.5 * a * (s - d / (2 * np.pi) * np.sin(2 * np.pi * s / d))
    return total


def test_gust_impulse_equals_momentum_change(field):
    """Zero g, rotors off: cables are internal, so the total momentum changes only by the gust
    impulse. Per step RK4 integrates a force of time alone by Simpson's rule (gusts sampled at
    t, t + dt/2, t + dt), so the match is far better than the O(dt) of a wrong stage time
    (measured: 2e-10 N s; with the k2/k3 gusts sampled at t instead of t + dt/2, 2e-3 N s)."""
    model = PlantModel.from_mission(MISSION)
    f = MISSION.formation
    x, _, _ = hover_state(model, np.array([0.0, 0.0, 15.0]), np.array(f.desired_roll_rad),
                          np.array(f.desired_pitch_rad))
    model.gravity = 0.0
    for i in range(model.n):
        x[quad_offset(i) + 13:quad_offset(i) + 17] = 0.0  # rotors stopped, commands 0
    plant = Plant(model, x, 1e-3, gusts=field)
    masses = np.concatenate([[model.payload[0]], model.quads[:, 0]])
    offsets = [0] + [quad_offset(i) for i in range(model.n)]

    def momentum():
        return sum(mass * plant.x[o + VEL:o + VEL + 3] for mass, o in zip(masses, offsets, strict=True))

    p0 = momentum()
    worst, scale = 0.0, 0.0
    for _ in range(6):
        plant.advance(500)
        impulse = np.array([sum(gust_impulse(field, 6 * b + axis, plant.t) for b in range(model.n + 1))
                            for axis in range(3)])
        worst = max(worst, np.abs(momentum() - p0 - impulse).max())
        scale = max(scale, np.abs(impulse).max())
    assert scale > 1.0  # N s: the gusts did push
    assert worst < 1e-6, worst
