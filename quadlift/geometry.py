"""Rotations and cable geometry (numpy, set-up and analysis code; kernels inline their own).

Quaternions are scalar-first (w, x, y, z) and rotate body -> inertial.
Euler angles are Z-Y-X (yaw psi, pitch theta, roll phi): R = Rz(psi) Ry(theta) Rx(phi).
"""

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(r)
    if tr > 0.0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.zeros(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.asarray(q, dtype=float)
    return q if q[0] >= 0.0 else -q


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of quaternions (..., 4) (w, x, y, z; normalised here)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return matrix_to_quat(euler_to_matrix(roll, pitch, yaw))


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) (..., 3) of quaternions (..., 4), Z-Y-X."""
    r = quat_to_matrix(q)
    return np.stack([np.arctan2(r[..., 2, 1], r[..., 2, 2]), -np.arcsin(np.clip(r[..., 2, 0], -1, 1)),
                     np.arctan2(r[..., 1, 0], r[..., 0, 0])], axis=-1)


def cable_directions(roll: np.ndarray, pitch: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Unit cable directions (payload -> quadrotor) R_C e3 as the columns of a 3xN matrix."""
    roll, pitch = np.asarray(roll, dtype=float), np.asarray(pitch, dtype=float)
    d = np.vstack([np.cos(roll) * np.sin(pitch), -np.sin(roll), np.cos(roll) * np.cos(pitch)])
    return rot_z(yaw) @ d


def tilt_to(direction: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """Rotation whose body z-axis is ``direction`` and whose heading is ``yaw``."""
    z = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    x_c = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    y = np.cross(z, x_c)
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


#: a start may be this far from exact static balance (fraction of the payload's weight): the
#: plant starts a hair off equilibrium and settles, as a real lift does
BALANCE_TOL = 0.01


def static_tensions(attach_body: np.ndarray, directions: np.ndarray, payload_r: np.ndarray,
                    weight: float) -> tuple[np.ndarray, float]:
    """(tensions, residual): the cable tensions (least norm, non-negative) that hold a payload of
    ``weight`` (N) still, net force up and zero moment, and what of that 6-D balance they miss
    (N). ``attach_body`` (N, 3) in the payload frame, ``directions`` (3, N) in the world,
    ``payload_r`` the payload's attitude matrix."""
    n = directions.shape[1]
    a = np.zeros((6, n))
    a[:3] = directions
    for i in range(n):
        a[3:, i] = np.cross(attach_body[i], payload_r.T @ directions[:, i])
    rhs = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
    # least norm (a symmetric formation: equal tensions); the cutoff is relative, since a
    # radial formation's moment rows repeat its force rows (rank 3) and numpy's default
    # cutoff takes rounding noise for rank
    t = np.linalg.pinv(a, rcond=1e-9) @ rhs
    if (t < 0.0).any():  # another balance may hold with every cable pulling
        from scipy.optimize import nnls

        t = nnls(a, rhs)[0]
    return t, float(np.linalg.norm(a @ t - rhs))
