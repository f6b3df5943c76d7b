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


@njit(cache=True)
def _offset(b):
    return 0 if b == 0 else BODY + QUAD * (b - 1)


@njit(cache=True)
def _rotation(x, o, r):
    """Body -> world rotation of the (not necessarily unit) quaternion at x[o+6:o+10] into r."""
    qw, qx, qy, qz = x[o + 6], x[o + 7], x[o + 8], x[o + 9]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    r[0, 0] = 1.0 - s * (qy * qy + qz * qz)
    r[0, 1] = s * (qx * qy - qw * qz)
    r[0, 2] = s * (qx * qz + qw * qy)
    r[1, 0] = s * (qx * qy + qw * qz)
    r[1, 1] = 1.0 - s * (qx * qx + qz * qz)
    r[1, 2] = s * (qy * qz - qw * qx)
    r[2, 0] = s * (qx * qz - qw * qy)
    r[2, 1] = s * (qy * qz + qw * qx)
    r[2, 2] = 1.0 - s * (qx * qx + qy * qy)


@njit(cache=True)
def _point(x, o, r, pt, p, v):
    """World position p and velocity v of body point pt (body frame); returns the world offset."""
    ox = r[0, 0] * pt[0] + r[0, 1] * pt[1] + r[0, 2] * pt[2]
    oy = r[1, 0] * pt[0] + r[1, 1] * pt[1] + r[1, 2] * pt[2]
    oz = r[2, 0] * pt[0] + r[2, 1] * pt[1] + r[2, 2] * pt[2]
    wx, wy, wz = x[o + 10], x[o + 11], x[o + 12]
    cx, cy, cz = wy * pt[2] - wz * pt[1], wz * pt[0] - wx * pt[2], wx * pt[1] - wy * pt[0]
    p[0], p[1], p[2] = x[o] + ox, x[o + 1] + oy, x[o + 2] + oz
    v[0] = x[o + 3] + r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz
    v[1] = x[o + 4] + r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz
    v[2] = x[o + 5] + r[2, 0] * cx + r[2, 1] * cy + r[2, 2] * cz
    return ox, oy, oz


@njit(cache=True)
def _far(x, o, ground, radius):
    """Whether every point of the body is above the plane (its centre farther than its radius)."""
    return (ground[G_NX] * x[o] + ground[G_NY] * x[o + 1] + ground[G_NZ] * x[o + 2] - ground[G_D]
            > radius)


@njit(cache=True)
def _force(ground, k, c, pen, v, p, anchor, touching, f):
    """The contact force f (world) of one point pen below the plane; False if it pulls (none)."""
    nx, ny, nz = ground[G_NX], ground[G_NY], ground[G_NZ]
    vn = nx * v[0] + ny * v[1] + nz * v[2]
    fn = k * pen - c * vn
    if fn <= 0.0:
        return False
    d0, d1, d2 = (p[0] - anchor[0], p[1] - anchor[1], p[2] - anchor[2]) if touching else (0.0, 0.0, 0.0)
    t0 = -k * d0 - c * (v[0] - vn * nx)
    t1 = -k * d1 - c * (v[1] - vn * ny)
    t2 = -k * d2 - c * (v[2] - vn * nz)
    tn = nx * t0 + ny * t1 + nz * t2  # keep it in the plane (the anchor may lie slightly off it)
    t0, t1, t2 = t0 - tn * nx, t1 - tn * ny, t2 - tn * nz
    mag = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    cap = ground[G_MU] * fn
    scale = cap / mag if mag > cap else 1.0
    f[0] = fn * nx + scale * t0
    f[1] = fn * ny + scale * t1
    f[2] = fn * nz + scale * t2
    return True


@njit(cache=True)
def contact_wrenches(x, ground, pts, npts, radius, k, c, anchor, touching, wrench):
    """Each body's ground force (world, wrench[b, :3]) and moment (body frame, wrench[b, 3:])."""
    if ground[G_ON] == 0.0:
        return
    r = np.empty((3, 3))
    p = np.empty(3)
    v = np.empty(3)
    f = np.empty(3)
    for b in range(npts.shape[0]):
        for j in range(6):
            wrench[b, j] = 0.0
        o = _offset(b)
        if _far(x, o, ground, radius[b]):
            continue
        _rotation(x, o, r)
        for j in range(npts[b]):
            ox, oy, oz = _point(x, o, r, pts[b, j], p, v)
            pen = ground[G_D] - (ground[G_NX] * p[0] + ground[G_NY] * p[1] + ground[G_NZ] * p[2])
            if pen <= 0.0 or not _force(ground, k[b], c[b], pen, v, p, anchor[b, j], touching[b, j], f):
                continue
            wrench[b, 0] += f[0]
            wrench[b, 1] += f[1]
            wrench[b, 2] += f[2]
            mx, my, mz = oy * f[2] - oz * f[1], oz * f[0] - ox * f[2], ox * f[1] - oy * f[0]
            wrench[b, 3] += r[0, 0] * mx + r[1, 0] * my + r[2, 0] * mz
            wrench[b, 4] += r[0, 1] * mx + r[1, 1] * my + r[2, 1] * mz
            wrench[b, 5] += r[0, 2] * mx + r[1, 2] * my + r[2, 2] * mz


@njit(cache=True)
def update_contacts(x, ground, pts, npts, radius, k, c, anchor, touching, approach, impact):
    """After a step: points that touched get an anchor under them and their approach speed (the
    downward speed they had at the start of the step, before the contact slowed them) into
    ``impact[b]`` (the largest so far); sticking points whose spring would exceed mu f_n drag
    their anchor to the cap; points that left the ground let go."""
    if ground[G_ON] == 0.0:
        return
    r = np.empty((3, 3))
    p = np.empty(3)
    v = np.empty(3)
    nx, ny, nz = ground[G_NX], ground[G_NY], ground[G_NZ]
    for b in range(npts.shape[0]):
        o = _offset(b)
        if _far(x, o, ground, radius[b]):
            for j in range(npts[b]):
                touching[b, j] = False
                approach[b, j] = np.nan  # unknown until the body comes near
            continue
        _rotation(x, o, r)
        for j in range(npts[b]):
            _point(x, o, r, pts[b, j], p, v)
            pen = ground[G_D] - (nx * p[0] + ny * p[1] + nz * p[2])
            vn = nx * v[0] + ny * v[1] + nz * v[2]
            if pen <= 0.0:
                touching[b, j] = False
                approach[b, j] = -vn
                continue
            a = anchor[b, j]
            if not touching[b, j]:
                touching[b, j] = True
                for i in range(3):
                    a[i] = p[i]
                speed = approach[b, j] if np.isfinite(approach[b, j]) else -vn
                impact[b] = max(impact[b], speed)
                continue
            fn = max(k[b] * pen - c[b] * vn, 0.0)
            d0, d1, d2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
            dn = nx * d0 + ny * d1 + nz * d2
            d0, d1, d2 = d0 - dn * nx, d1 - dn * ny, d2 - dn * nz
            stretch = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            reach = ground[G_MU] * fn / k[b]
            if stretch > reach:
                keep = reach / stretch
                a[0], a[1], a[2] = p[0] - keep * d0, p[1] - keep * d1, p[2] - keep * d2
