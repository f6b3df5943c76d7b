"""ENU/FLU <-> NED/FRD conversions pinned against hand-computed cases."""

import math

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401  (MAVLink 2)
from quadlift.mavlink_bridge import frames as f

from quadlift.geometry import euler_to_matrix, quat_to_matrix

C45 = math.sqrt(0.5)


def test_positions_and_velocities():
    assert f.enu_to_ned([1.0, 2.0, 3.0]).tolist() == [2.0, 1.0, -3.0]  # east 1, north 2, up 3
    assert f.ned_to_enu([2.0, 1.0, -3.0]).tolist() == [1.0, 2.0, 3.0]


def test_body_rates():
    assert f.flu_to_frd([0.1, 0.2, 0.3]).tolist() == [0.1, -0.2, -0.3]
    assert f.frd_to_flu([0.1, -0.2, -0.3]).tolist() == [0.1, 0.2, 0.3]


@pytest.mark.parametrize("q_enu, q_ned", [
    # level, nose East: ENU identity; NED yaw +90 deg (East of North)
    ((1.0, 0.0, 0.0, 0.0), (C45, 0.0, 0.0, C45)),
    # level, nose North: ENU yaw +90 deg; NED identity
    ((C45, 0.0, 0.0, C45), (1.0, 0.0, 0.0, 0.0)),
    # level, nose West: ENU yaw 180 deg; NED yaw -90 deg
    ((0.0, 0.0, 0.0, 1.0), (C45, 0.0, 0.0, -C45)),
])
def test_quaternion_heading_cases(q_enu, q_ned):
    _same_rotation(f.quat_enu_flu_to_ned_frd(q_enu), q_ned)
    _same_rotation(f.quat_ned_frd_to_enu_flu(q_ned), q_enu)


def _same_rotation(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert np.allclose(a, b, atol=1e-12) or np.allclose(a, -b, atol=1e-12), (a, b)


def test_roll_and_pitch_signs_by_hand():
    # nose East, FLU roll +0.1 (left side up = right side down): NED roll +0.1, yaw 90 deg
    r, p, y = f.quat_to_euler(f.quat_enu_flu_to_ned_frd(f.euler_to_quat(0.1, 0.0, 0.0)))
    assert (r, p, y) == pytest.approx((0.1, 0.0, math.pi / 2))
    # nose East, FLU pitch +0.2 (about the left axis: nose down): NED pitch -0.2
    r, p, y = f.quat_to_euler(f.quat_enu_flu_to_ned_frd(f.euler_to_quat(0.0, 0.2, 0.0)))
    assert (r, p, y) == pytest.approx((0.0, -0.2, math.pi / 2))
    # body x (nose) of a NED attitude with pitch +0.2 points up: z_ned of the nose < 0
    rn = quat_to_matrix(f.euler_to_quat(0.0, 0.2, 0.0))
    assert rn[2, 0] == pytest.approx(-math.sin(0.2))


def test_euler_maps_and_matrix_identity():
    t = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    b = np.diag([1.0, -1.0, -1.0])
    rng = np.random.default_rng(3)
    for _ in range(200):
        e = rng.uniform([-1.5, -1.5, -math.pi], [1.5, 1.5, math.pi])
        q = f.euler_to_quat(*e)
        np.testing.assert_allclose(quat_to_matrix(q), euler_to_matrix(*e), atol=1e-12)
        qn = f.quat_enu_flu_to_ned_frd(q)
        np.testing.assert_allclose(quat_to_matrix(qn), t @ euler_to_matrix(*e) @ b, atol=1e-12)
        np.testing.assert_allclose(f.quat_to_euler(qn), f.euler_enu_to_ned(*e), atol=1e-9)
        np.testing.assert_allclose(f.euler_ned_to_enu(*f.euler_enu_to_ned(*e)), e, atol=1e-12)
        np.testing.assert_allclose(f.quat_ned_frd_to_enu_flu(qn), q, atol=1e-12)
        assert qn[0] >= 0.0


def test_yaw_wrap():
    assert f.euler_enu_to_ned(0.0, 0.0, -math.pi / 2)[2] == pytest.approx(math.pi)  # South
    assert f.wrap_pi(3 * math.pi) == pytest.approx(math.pi)


def test_geodetic_offsets():
    lat, lon, alt = f.ned_to_geodetic((111319.49, 0.0, -10.0), 0.0, 0.0, 100.0)
    assert (lat, lon, alt) == pytest.approx((1.0, 0.0, 110.0), abs=1e-6)
    lat, lon, _ = f.ned_to_geodetic((0.0, 1000.0, 0.0), 60.0, 10.0, 0.0)
    assert lon - 10.0 == pytest.approx(math.degrees(1000.0 / (6378137.0 * 0.5)), rel=1e-9)
