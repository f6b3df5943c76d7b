"""Frame conversions at the MAVLink edge: ENU/FLU (project) <-> NED/FRD (MAVLink).

Inertial: NED = (y, x, -z) of ENU, and the same map back (it is its own inverse).
Body:     FRD = (x, -y, -z) of FLU, also its own inverse.

Quaternions are scalar-first (w, x, y, z) and rotate body -> inertial, in both
conventions. With T the ENU->NED map and B the FLU->FRD map (both proper rotations,
T = 180 deg about (1, 1, 0)/sqrt(2), B = 180 deg about x):

    R_ned_frd = T R_enu_flu B      q_ned = q_T (x) q_enu (x) q_B

Euler angles (Z-Y-X) relate as roll_ned = roll_enu, pitch_ned = -pitch_enu,
yaw_ned = pi/2 - yaw_enu (wrapped to (-pi, pi]). Body rates: FRD = (p, -q, -r) of FLU.
"""

import math

import numpy as np

_S = math.sqrt(0.5)
Q_T = (0.0, _S, _S, 0.0)  # ENU -> NED as a rotation
Q_B = (0.0, 1.0, 0.0, 0.0)  # FLU -> FRD as a rotation


def enu_to_ned(v) -> np.ndarray:
    """Inertial vector (position, velocity, acceleration) ENU -> NED."""
    return np.array([v[1], v[0], -v[2]], dtype=float)


ned_to_enu = enu_to_ned  # the swap-and-negate map is its own inverse


def flu_to_frd(v) -> np.ndarray:
    """Body vector (rates, forces, moments) FLU -> FRD."""
    return np.array([v[0], -v[1], -v[2]], dtype=float)


frd_to_flu = flu_to_frd


def quat_mul(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a (x) b of scalar-first quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _canonical(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return -q if q[0] < 0.0 else q


def quat_enu_flu_to_ned_frd(q) -> np.ndarray:
    """Attitude body(FLU)->ENU into body(FRD)->NED (w >= 0)."""
    return _canonical(quat_mul(quat_mul(Q_T, tuple(q)), Q_B))


def quat_ned_frd_to_enu_flu(q) -> np.ndarray:
    """Attitude body(FRD)->NED into body(FLU)->ENU (w >= 0); T and B are their own inverses."""
    return _canonical(quat_mul(quat_mul(Q_T, tuple(q)), Q_B))


def quat_to_euler(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) Z-Y-X of a scalar-first unit quaternion (any frame pair)."""
    w, x, y, z = (float(c) for c in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, math.asin(sp), yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Scalar-first quaternion of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return _canonical((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                       cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy))


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def euler_enu_to_ned(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of an ENU/FLU attitude, expressed NED/FRD."""
    return roll, -pitch, wrap_pi(0.5 * math.pi - yaw)


def euler_ned_to_enu(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Z-Y-X Euler angles of an NED/FRD attitude, expressed ENU/FLU."""
    return roll, -pitch, wrap_pi(0.5 * math.pi - yaw)


# ---- geodetic (flat earth about an origin; fine over the few km a mission spans)

EARTH_RADIUS_M = 6378137.0


def ned_to_geodetic(ned, lat0_deg: float, lon0_deg: float, alt0_m: float) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) of a local NED position about a geodetic origin."""
    lat = lat0_deg + math.degrees(ned[0] / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(ned[1] / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon, alt0_m - ned[2]


def geodetic_to_ned(lat_deg: float, lon_deg: float, alt_m: float, lat0_deg: float, lon0_deg: float,
                    alt0_m: float) -> tuple[float, float, float]:
    """The local NED position of a geodetic point about a geodetic origin (ned_to_geodetic's inverse)."""
    north = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    east = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return north, east, alt0_m - alt_m
