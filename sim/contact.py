"""Ground contact, compiled: penalty springs at body points, Coulomb friction by anchors.

Bodies are indexed 0 (the payload) and 1..N (the vehicles); body b's state block starts at
``BODY + QUAD * (b - 1)`` (the payload's at 0) with the layout of ``sim.layout``. Each has up
to ``pts.shape[1]`` contact points in its body frame (``npts[b]`` used; ``radius[b]`` the
farthest one's distance, so a body higher than that above the plane costs one comparison).

The ground is the plane n . p = d (``ground`` = [enabled, d, mu, nx, ny, nz], n a unit
normal; the mission's is horizontal, tests tilt it). A point below it by ``pen`` > 0 with
velocity v feels, per point, the normal force f_n = k pen - c (n . v) (never pulling) and a
tangential force -k (p_t - anchor) - c v_t capped at mu f_n: below the cap the point sticks
to its anchor (elastically, mm), at the cap it slides. The anchors are state of the contact,
not of the ODE: RK4's stages read them, ``update_contacts`` moves them after each step (the
first touch puts the anchor under the point and records the approach speed).
"""

import numpy as np
from numba import njit
from quadlift.sim.layout import BODY, QUAD

#: ground array: enabled flag, plane offset d, friction coefficient, unit normal
G_ON, G_D, G_MU, G_NX, G_NY, G_NZ = range(6)


@njit(cache=True, inline="always")
def _offset(b):
    return 0 if b == 0 else BODY + QUAD * (b - 1)


@njit(cache=True, inline="always")
def _rotation(x, o):
    """Body -> world rotation (row-major 9-tuple) of the quaternion at x[o+6:o+10] (normalised)."""
    qw, qx, qy, qz = x[o + 6], x[o + 7], x[o + 8], x[o + 9]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    return (1.0 - s * (qy * qy + qz * qz), s * (qx * qy - qw * qz), s * (qx * qz + qw * qy),
            s * (qx * qy + qw * qz), 1.0 - s * (qx * qx + qz * qz), s * (qy * qz - qw * qx),
            s * (qx * qz - qw * qy), s * (qy * qz + qw * qx), 1.0 - s * (qx * qx + qy * qy))


@njit(cache=True, inline="always")
def _point(x, o, r, pt):
    """World offset, position and velocity of body point pt (body frame), as 9 scalars."""
    ox = r[0] * pt[0] + r[1] * pt[1] + r[2] * pt[2]
    oy = r[3] * pt[0] + r[4] * pt[1] + r[5] * pt[2]
    oz = r[6] * pt[0] + r[7] * pt[1] + r[8] * pt[2]
    wx, wy, wz = x[o + 10], x[o + 11], x[o + 12]
    cx, cy, cz = wy * pt[2] - wz * pt[1], wz * pt[0] - wx * pt[2], wx * pt[1] - wy * pt[0]
    return (ox, oy, oz, x[o] + ox, x[o + 1] + oy, x[o + 2] + oz,
            x[o + 3] + r[0] * cx + r[1] * cy + r[2] * cz,
            x[o + 4] + r[3] * cx + r[4] * cy + r[5] * cz,
            x[o + 5] + r[6] * cx + r[7] * cy + r[8] * cz)


@njit(cache=True, inline="always")
def _far(x, o, ground, radius):
    """Whether every point of the body is above the plane (its centre farther than its radius)."""
    return (ground[G_NX] * x[o] + ground[G_NY] * x[o + 1] + ground[G_NZ] * x[o + 2] - ground[G_D]
            > radius)


@njit(cache=True, inline="always")
def _force(ground, k, c, pen, px, py, pz, vx, vy, vz, anchor, touching):
    """The contact force (world) of one point pen below the plane; zero if it would pull."""
    nx, ny, nz = ground[G_NX], ground[G_NY], ground[G_NZ]
    vn = nx * vx + ny * vy + nz * vz
    fn = k * pen - c * vn
    if fn <= 0.0:
        return 0.0, 0.0, 0.0
    d0, d1, d2 = (px - anchor[0], py - anchor[1], pz - anchor[2]) if touching else (0.0, 0.0, 0.0)
    t0 = -k * d0 - c * (vx - vn * nx)
    t1 = -k * d1 - c * (vy - vn * ny)
    t2 = -k * d2 - c * (vz - vn * nz)
    tn = nx * t0 + ny * t1 + nz * t2  # keep it in the plane (the anchor may lie slightly off it)
    t0, t1, t2 = t0 - tn * nx, t1 - tn * ny, t2 - tn * nz
    mag = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    cap = ground[G_MU] * fn
    scale = cap / mag if mag > cap else 1.0
    return fn * nx + scale * t0, fn * ny + scale * t1, fn * nz + scale * t2


@njit(cache=True)
def near_ground(x, ground, radius) -> bool:
    """Whether the ground is on and some body is within its radius of it: else a step can skip
    the contact (no body crosses its radius in one step) and its arrays (passing them costs)."""
    if ground[G_ON] == 0.0:
        return False
    for b in range(radius.shape[0]):
        if not _far(x, _offset(b), ground, radius[b]):
            return True
    return False


@njit(cache=True)
def contact_wrenches(x, ground, pts, npts, radius, k, c, anchor, touching, wrench):
    """Each body's ground force (world, wrench[b, :3]) and moment (body frame, wrench[b, 3:])."""
    if ground[G_ON] == 0.0:
        return
    for b in range(npts.shape[0]):
        for j in range(6):
            wrench[b, j] = 0.0
        o = _offset(b)
        if _far(x, o, ground, radius[b]):
            continue
        r = _rotation(x, o)
        for j in range(npts[b]):
            ox, oy, oz, px, py, pz, vx, vy, vz = _point(x, o, r, pts[b, j])
            pen = ground[G_D] - (ground[G_NX] * px + ground[G_NY] * py + ground[G_NZ] * pz)
            if pen <= 0.0:
                continue
            fx, fy, fz = _force(ground, k[b], c[b], pen, px, py, pz, vx, vy, vz, anchor[b, j],
                                touching[b, j])
            wrench[b, 0] += fx
            wrench[b, 1] += fy
            wrench[b, 2] += fz
            mx, my, mz = oy * fz - oz * fy, oz * fx - ox * fz, ox * fy - oy * fx
            wrench[b, 3] += r[0] * mx + r[3] * my + r[6] * mz
            wrench[b, 4] += r[1] * mx + r[4] * my + r[7] * mz
            wrench[b, 5] += r[2] * mx + r[5] * my + r[8] * mz


@njit(cache=True)
def update_contacts(x, ground, pts, npts, radius, k, c, anchor, touching, approach, impact):
    """After a step: points that touched get an anchor under them and their approach speed (the
    downward speed they had at the start of the step, before the contact slowed them) into
    ``impact[b]`` (the largest so far); sticking points whose spring would exceed mu f_n drag
    their anchor to the cap; points that left the ground let go."""
    if ground[G_ON] == 0.0:
        return
    nx, ny, nz = ground[G_NX], ground[G_NY], ground[G_NZ]
    for b in range(npts.shape[0]):
        o = _offset(b)
        if _far(x, o, ground, radius[b]):
            for j in range(npts[b]):
                touching[b, j] = False
                approach[b, j] = np.nan  # unknown until the body comes near
            continue
        r = _rotation(x, o)
        for j in range(npts[b]):
            _, _, _, px, py, pz, vx, vy, vz = _point(x, o, r, pts[b, j])
            pen = ground[G_D] - (nx * px + ny * py + nz * pz)
            vn = nx * vx + ny * vy + nz * vz
            if pen <= 0.0:
                touching[b, j] = False
                approach[b, j] = -vn
                continue
            a = anchor[b, j]
            if not touching[b, j]:
                touching[b, j] = True
                a[0], a[1], a[2] = px, py, pz
                speed = approach[b, j] if np.isfinite(approach[b, j]) else -vn
                impact[b] = max(impact[b], speed)
                continue
            fn = max(k[b] * pen - c[b] * vn, 0.0)
            d0, d1, d2 = px - a[0], py - a[1], pz - a[2]
            dn = nx * d0 + ny * d1 + nz * d2
            d0, d1, d2 = d0 - dn * nx, d1 - dn * ny, d2 - dn * nz
            stretch = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            reach = ground[G_MU] * fn / k[b]
            if stretch > reach:
                keep = reach / stretch
                a[0], a[1], a[2] = px - keep * d0, py - keep * d1, pz - keep * d2
