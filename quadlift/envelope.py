"""The geometry the safety envelope checks each control tick, compiled (it runs every tick).

Pure math on measured states: the lowest vehicle and the cable farthest from vertical.
The station (gcs.station) turns what it returns into its one-line reasons.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def lowest_and_steepest(quad_p, p_p, q_p, attach_body):
    """(index of the lowest vehicle, its z, index of the steepest cable, its cos from vertical).

    A cable runs from the attachment point r_P + R_P b_i to vehicle i; ``q_p`` is the payload's
    attitude quaternion (w, x, y, z; body -> world)."""
    w, x, y, z = q_p[0], q_p[1], q_p[2], q_p[3]
    inv = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * inv, x * inv, y * inv, z * inv
    r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    low, low_z, steep, steep_cos = 0, np.inf, 0, np.inf
    for i in range(quad_p.shape[0]):
        bx, by, bz = attach_body[i, 0], attach_body[i, 1], attach_body[i, 2]
        dx = quad_p[i, 0] - (p_p[0] + r00 * bx + r01 * by + r02 * bz)
        dy = quad_p[i, 1] - (p_p[1] + r10 * bx + r11 * by + r12 * bz)
        dz = quad_p[i, 2] - (p_p[2] + r20 * bx + r21 * by + r22 * bz)
        c = dz / max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
        if not c >= steep_cos:  # NaN counts as the steepest
            steep, steep_cos = i, c
        if not quad_p[i, 2] >= low_z:
            low, low_z = i, quad_p[i, 2]
    return low, low_z, steep, steep_cos
