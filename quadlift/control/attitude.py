"""The onboard attitude loop (docs/MODEL.md eqs. 58-60): ASM on Z-Y-X Euler angles.

    u_Theta = J^ (Theta_d'' + lam e' + k^ s + q^ sat(s)) + w x (J^ w)

with the paper's design assumption w ~ Theta' (the plant itself integrates the
full rigid-body dynamics). The desired angle rates and accelerations are taken
as zero unless a body-rate feed-forward is given: the ground station sends
attitude targets at its own rate and the vehicle holds each one.
"""

import numpy as np
from numba import njit

from quadlift.control.asm import adapt, bracket


@njit(cache=True)
def quat_euler(q):
    """(roll, pitch, yaw) of a scalar-first unit quaternion, Z-Y-X."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    sp = min(max(sp, -1.0), 1.0)
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, np.arcsin(sp), yaw


@njit(cache=True)
def wrap_pi(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def attitude_torque(q, w, target, rate_ff, j_hat, par, gains, mode, dt, may_rise, tau):
    """Body torque for attitude target (roll, pitch, yaw, ...); integrates the gains over dt."""
    ang = quat_euler(q)
    for j in range(3):
        e = target[j] - ang[j]
        if j == 2:
            e = wrap_pi(e)
        v, s = bracket(j, e, rate_ff[j] - w[j], 0.0, par, gains, mode, 1.0)
        tau[j] = j_hat[j] * v
        adapt(j, s, par, gains, dt, mode, may_rise)
    # + w x (J^ w)
    tau[0] += w[1] * j_hat[2] * w[2] - w[2] * j_hat[1] * w[1]
    tau[1] += w[2] * j_hat[0] * w[0] - w[0] * j_hat[2] * w[2]
    tau[2] += w[0] * j_hat[1] * w[1] - w[1] * j_hat[0] * w[0]
