"""Reference trajectories: analytic derivatives against finite differences."""

import math

import numpy as np
import pytest

from quadlift.mission import Reference, parse_mission
from quadlift.reference import minimum_jerk, reference_state, reference_track

WAYPOINTS = Reference(kind="waypoints",
                      points_m=((0.0, 0.0, 1.0), (2.0, -1.0, 3.0), (2.0, 4.0, 3.0), (-1, 0, 2)),
                      times_s=(0.0, 4.0, 7.5, 12.0))

REFS = {
    "paper": Reference(),
    "hover": Reference(kind="hover", position_m=(1.0, -2.0, 5.0)),
    "circle": Reference(kind="circle", center_m=(1.0, 2.0, 10.0), radius_m=5.0, period_s=30.0),
    "waypoints": WAYPOINTS,
}

# sample times that avoid the waypoints' knots (the law is C2 there, but not C3)
TIMES = np.array([0.3, 1.7, 2.9, 4.4, 5.5, 6.1, 8.0, 9.9, 11.3, 13.0, 20.0, 41.2, 77.7])


@pytest.mark.parametrize("kind", sorted(REFS))
def test_derivatives_match_finite_differences(kind):
    ref = REFS[kind]
    h = 1e-4
    for t in TIMES:
        p, v, a = reference_state(ref, t)
        pp, vp, _ = reference_state(ref, t + h)
        pm, vm, _ = reference_state(ref, t - h)
        assert v == pytest.approx((pp - pm) / (2 * h), abs=1e-6), t
        assert a == pytest.approx((vp - vm) / (2 * h), abs=1e-6), t
        assert a == pytest.approx((pp - 2 * p + pm) / h**2, abs=1e-4), t


@pytest.mark.parametrize("kind", sorted(REFS))
def test_track_matches_state(kind):
    ref = REFS[kind]
    t = np.concatenate([TIMES, [0.0, 4.0, 7.5, 12.0, -1.0]])
    P, V, A = reference_track(ref, t)
    assert P.shape == V.shape == A.shape == (len(t), 3)
    for i, ti in enumerate(t):
        p, v, a = reference_state(ref, ti)
        assert np.allclose(P[i], p, atol=1e-12)
        assert np.allclose(V[i], v, atol=1e-12)
        assert np.allclose(A[i], a, atol=1e-12)


def test_paper_formula():
    p, v, a = reference_state(Reference(), 2.5)
    assert p == pytest.approx([1.2 * math.sin(0.5 * math.pi), 4.2 * math.cos(0.25 * math.pi), 15])
    p0, _, _ = reference_state(Reference(), 0.0)
    assert p0 == pytest.approx([0.0, 4.2, 15.0])


def test_circle_geometry():
    ref = REFS["circle"]
    P, V, A = reference_track(ref, np.linspace(0, 30, 61))
    r = np.linalg.norm(P[:, :2] - [1.0, 2.0], axis=1)
    assert r == pytest.approx(5.0)
    assert np.all(P[:, 2] == 10.0)
    assert np.linalg.norm(V, axis=1) == pytest.approx(2 * math.pi * 5 / 30)
    assert P[0] == pytest.approx([6.0, 2.0, 10.0])


def test_quintic_hits_waypoints_at_rest():
    ref = WAYPOINTS
    for tk, pk in zip(ref.times_s, ref.points_m, strict=True):
        for t in (tk, tk - 1e-12, tk + 1e-12):
            p, v, a = reference_state(ref, t)
            assert p == pytest.approx(pk, abs=1e-9)
            assert v == pytest.approx([0, 0, 0], abs=1e-9)
            assert a == pytest.approx([0, 0, 0], abs=1e-6)
    # the last point is held afterwards, the first before
    p, v, a = reference_state(ref, 100.0)
    assert p == pytest.approx(ref.points_m[-1]) and not v.any() and not a.any()
    p, v, a = reference_state(ref, -3.0)
    assert p == pytest.approx(ref.points_m[0]) and not v.any() and not a.any()


def test_quintic_midpoint_and_peak_speed():
    s, ds, dds = minimum_jerk(0.5)
    assert (s, ds, dds) == pytest.approx((0.5, 1.875, 0.0))
    ref = Reference(kind="waypoints", points_m=((0, 0, 0), (10, 0, 0)), times_s=(0, 5))
    _, v, _ = reference_state(ref, 2.5)
    assert v == pytest.approx([1.875 * 10 / 5, 0, 0])
    # monotone: the quintic law never overshoots
    P, _, _ = reference_track(ref, np.linspace(0, 5, 501))
    assert np.all(np.diff(P[:, 0]) >= 0) and P[:, 0].max() == pytest.approx(10.0)


def test_reference_from_a_mission():
    m = parse_mission({"reference": {"kind": "hover", "position_m": [0, 0, 5]}}, "x")
    p, v, a = reference_state(m.reference, 12.0)
    assert p.tolist() == [0.0, 0.0, 5.0] and not v.any() and not a.any()


def test_a_quintic_path_leaves_a_moving_state_and_arrives_at_rest():
    """The take-over's path: it starts at the body's position, velocity and acceleration and
    ends at rest at its goal, with the derivatives it reports being its own."""
    from quadlift.reference import quintic_path, quintic_state

    p0, v0, a0, p1, dur = np.array([0.0, 0.0, 0.55]), np.array([0.1, 0.0, 0.14]), np.array([0.0, 0.0, 0.3]), \
        np.array([0.0, 4.2, 15.0]), 15.0
    c = quintic_path(p0, v0, a0, p1, dur)
    start, end = quintic_state(c, dur, 0.0), quintic_state(c, dur, dur)
    np.testing.assert_allclose(np.concatenate(start), np.concatenate([p0, v0, a0]), atol=1e-12)
    np.testing.assert_allclose(np.concatenate(end), np.concatenate([p1, np.zeros(3), np.zeros(3)]), atol=1e-9)
    np.testing.assert_allclose(quintic_state(c, dur, 20.0)[0], p1, atol=1e-9)  # held after its end
    h = 1e-5
    for t in (1.0, 7.3, 14.0):
        (pm, vm, _), (p, v, a), (pp, vp, _) = (quintic_state(c, dur, t + d) for d in (-h, 0.0, h))
        np.testing.assert_allclose(v, (pp - pm) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(a, (vp - vm) / (2 * h), rtol=1e-5, atol=1e-7)


def test_an_eased_start_reaches_its_speed_smoothly():
    """From rest to unit speed over the ramp, with distance and acceleration its own, then
    half the ramp behind a motion that had started at full speed."""
    from quadlift.reference import eased_start

    assert eased_start(-1.0, 2.0) == (0.0, 0.0, 0.0)
    assert eased_start(0.0, 2.0) == (0.0, 0.0, 0.0)
    d, v, a = eased_start(2.0, 2.0)
    assert (d, v, a) == (1.0, 1.0, 0.0)
    assert eased_start(5.0, 2.0)[0] == pytest.approx(4.0)
    h = 1e-6
    for t in (0.3, 1.0, 1.7):
        before, now, after = eased_start(t - h, 2.0), eased_start(t, 2.0), eased_start(t + h, 2.0)
        assert now[1] == pytest.approx((after[0] - before[0]) / (2 * h), rel=1e-6)
        assert now[2] == pytest.approx((after[1] - before[1]) / (2 * h), rel=1e-5)
