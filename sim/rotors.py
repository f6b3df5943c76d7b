"""Rotor map of the X quadrotor and its inverse, the onboard mixer.

Forward (docs/MODEL.md eqs. 9-12), rotors 1 front-right, 2 front-left, 3 rear-left,
4 rear-right, F_j = c_T w_j^2:
    T   = F1 + F2 + F3 + F4
    t_x = l (F2 + F3 - F1 - F4)
    t_y = l (F3 + F4 - F1 - F2)
    t_z = c_D (w1^2 - w2^2 + w3^2 - w4^2)

Saturation of the mixer, in priority order (what a pilot would want kept):
1. collective thrust is clipped to what four rotors can make, [4 F_min, 4 F_max];
2. roll/pitch torque is scaled down (direction kept) until every rotor fits;
3. yaw torque gets whatever room is left, scaled down likewise.
Inside the limits the mixer is the exact inverse of the forward map.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def rotor_wrench(w, arm, ct, cd):
    """(thrust, t_x, t_y, t_z) from the four rotor speeds."""
    f1, f2, f3, f4 = ct * w[0] ** 2, ct * w[1] ** 2, ct * w[2] ** 2, ct * w[3] ** 2
    return (
        f1 + f2 + f3 + f4,
        arm * (f2 + f3 - f1 - f4),
        arm * (f3 + f4 - f1 - f2),
        cd * (w[0] ** 2 - w[1] ** 2 + w[2] ** 2 - w[3] ** 2),
    )


@njit(cache=True)
def _room(base, part, lo, hi):
    """Largest s in [0, 1] with lo <= base_j + s part_j <= hi for all four rotors."""
    s = 1.0
    for j in range(4):
        p = part[j]
        if p > 0.0:
            s = min(s, (hi - base[j]) / p)
        elif p < 0.0:
            s = min(s, (lo - base[j]) / p)
    return max(s, 0.0)


@njit(cache=True)
def mix(thrust, tx, ty, tz, arm, ct, cd, wmin, wmax, out):
    """Rotor speed commands for a desired wrench; returns True when it saturated.

    ``out`` (4,) receives the commands in rad/s.
    """
    fmin, fmax = ct * wmin * wmin, ct * wmax * wmax
    saturated = False
    if thrust < 4.0 * fmin:
        thrust, saturated = 4.0 * fmin, True
    elif thrust > 4.0 * fmax:
        thrust, saturated = 4.0 * fmax, True
    a, b, c = tx / arm, ty / arm, tz * ct / cd
    base = np.full(4, 0.25 * thrust)
    rp = np.array([-a - b, a - b, a + b, -a + b]) * 0.25
    yaw = np.array([c, -c, c, -c]) * 0.25
    exact = True
    for j in range(4):
        f = base[j] + rp[j] + yaw[j]
        if f < fmin or f > fmax:
            exact = False
    if exact:  # inside the limits: the exact inverse, nothing sacrificed
        for j in range(4):
            out[j] = np.sqrt((base[j] + rp[j] + yaw[j]) / ct)
        return saturated
    s_rp = _room(base, rp, fmin, fmax)
    for j in range(4):
        base[j] += s_rp * rp[j]
    s_yaw = _room(base, yaw, fmin, fmax)
    if s_rp < 1.0 or s_yaw < 1.0:
        saturated = True
    for j in range(4):
        f = base[j] + s_yaw * yaw[j]
        f = min(max(f, fmin), fmax)
        out[j] = np.sqrt(f / ct)
    return saturated
