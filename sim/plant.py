"""Compiled rigid-body plant: payload + N quadrotors on unilateral spring-damper cables.

Equations of motion are those of docs/MODEL.md section 2 (Newton-Euler, eqs. 5-13),
written as scalar loops over a flat state vector (see ``sim.layout``) so that one
RK4 step costs microseconds, not the ~1.6 ms a numpy-on-3-vectors version costs.

Conventions: inertial ENU, body FLU, forces from gusts in the inertial frame,
gust moments in the body frame. Rotors: thrust c_T w^2 along body z, X layout,
numbered 1 front-right, 2 front-left, 3 rear-left, 4 rear-right; rotor speed obeys
a first-order lag towards its command, which is clipped to [w_min, w_max].

Stability margin of fixed-step RK4 with the paper's 100 kN/m, 200 N s/m cables
(``sim.stability.rk4_margin``, measured at the paper's hover formation): the
limiting decaying mode is the payload bouncing on its cables, lambda ~ -94 +- 292j
1/s before the drop and -177 +- 381j 1/s after it (2.5 kg). dt could grow by
9.2x (before) and 6.4x (after) from 1 ms before RK4 goes unstable; the default
1 ms step keeps |lambda dt| < 0.43, well in RK4's accurate range.
"""

import numpy as np
from numba import njit
from quadlift.sim.contact import contact_wrenches, near_ground, update_contacts
from quadlift.sim.layout import BODY, QUAD

_RK4_SCRATCH_ROWS = 6  # k1, k2, k3, k4, stage state, spare


@njit(cache=True)
def derivative(x, wcmd, dist, pay, quad, cab, g, dx, tension, wrench):
    """dx = f(x); also writes each cable's tension (N), zero when slack. ``wrench`` row b: the
    ground's force and moment on body b (0 the payload; ``sim.contact``), zero in the air."""
    n = quad.shape[0]
    # payload attitude (normalised on the fly: RK4 stages are not unit quaternions)
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    r00 = 1.0 - s * (qy * qy + qz * qz)
    r01 = s * (qx * qy - qw * qz)
    r02 = s * (qx * qz + qw * qy)
    r10 = s * (qx * qy + qw * qz)
    r11 = 1.0 - s * (qx * qx + qz * qz)
    r12 = s * (qy * qz - qw * qx)
    r20 = s * (qx * qz - qw * qy)
    r21 = s * (qy * qz + qw * qx)
    r22 = 1.0 - s * (qx * qx + qy * qy)
    wx, wy, wz = x[10], x[11], x[12]
    mp = pay[0]
    fx = dist[0, 0] + wrench[0, 0]
    fy = dist[0, 1] + wrench[0, 1]
    fz = dist[0, 2] + wrench[0, 2] - mp * g
    mx = dist[0, 3] + wrench[0, 3]
    my = dist[0, 4] + wrench[0, 4]
    mz = dist[0, 5] + wrench[0, 5]
    for i in range(n):
        bx, by, bz = cab[i, 0], cab[i, 1], cab[i, 2]
        # attachment point and its velocity, inertial
        ax = x[0] + r00 * bx + r01 * by + r02 * bz
        ay = x[1] + r10 * bx + r11 * by + r12 * bz
        az = x[2] + r20 * bx + r21 * by + r22 * bz
        cx = wy * bz - wz * by
        cy = wz * bx - wx * bz
        cz = wx * by - wy * bx
        avx = x[3] + r00 * cx + r01 * cy + r02 * cz
        avy = x[4] + r10 * cx + r11 * cy + r12 * cz
        avz = x[5] + r20 * cx + r21 * cy + r22 * cz
        o = BODY + QUAD * i
        ddx = x[o] - ax
        ddy = x[o + 1] - ay
        ddz = x[o + 2] - az
        length = np.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
        nx = ddx / length
        ny = ddy / length
        nz = ddz / length
        t = 0.0
        if length > cab[i, 5]:
            ldot = (x[o + 3] - avx) * nx + (x[o + 4] - avy) * ny + (x[o + 5] - avz) * nz
            t = cab[i, 3] * (length - cab[i, 5]) + cab[i, 4] * ldot
            if t < 0.0:
                t = 0.0
        tension[i] = t
        tx, ty, tz = t * nx, t * ny, t * nz
        fx += tx
        fy += ty
        fz += tz
        # cable force in payload body frame, its moment about the CoM
        tbx = r00 * tx + r10 * ty + r20 * tz
        tby = r01 * tx + r11 * ty + r21 * tz
        tbz = r02 * tx + r12 * ty + r22 * tz
        mx += by * tbz - bz * tby
        my += bz * tbx - bx * tbz
        mz += bx * tby - by * tbx

        # quadrotor i
        m = quad[i, 0]
        jx, jy, jz = quad[i, 1], quad[i, 2], quad[i, 3]
        arm, ct, cd, tau = quad[i, 4], quad[i, 5], quad[i, 6], quad[i, 7]
        w1, w2, w3, w4 = x[o + 13], x[o + 14], x[o + 15], x[o + 16]
        f1, f2, f3, f4 = ct * w1 * w1, ct * w2 * w2, ct * w3 * w3, ct * w4 * w4
        thrust = f1 + f2 + f3 + f4
        ux = arm * (f2 + f3 - f1 - f4)
        uy = arm * (f3 + f4 - f1 - f2)
        uz = cd * (w1 * w1 - w2 * w2 + w3 * w3 - w4 * w4)
        pw, px, py, pz = x[o + 6], x[o + 7], x[o + 8], x[o + 9]
        sq = 2.0 / (pw * pw + px * px + py * py + pz * pz)
        zx = sq * (px * pz + pw * py)
        zy = sq * (py * pz - pw * px)
        zz = 1.0 - sq * (px * px + py * py)
        dx[o] = x[o + 3]
        dx[o + 1] = x[o + 4]
        dx[o + 2] = x[o + 5]
        dx[o + 3] = (thrust * zx - tx + dist[i + 1, 0] + wrench[i + 1, 0]) / m
        dx[o + 4] = (thrust * zy - ty + dist[i + 1, 1] + wrench[i + 1, 1]) / m
        dx[o + 5] = (thrust * zz - tz + dist[i + 1, 2] + wrench[i + 1, 2]) / m - g
        qwx, qwy, qwz = x[o + 10], x[o + 11], x[o + 12]
        dx[o + 6] = 0.5 * (-px * qwx - py * qwy - pz * qwz)
        dx[o + 7] = 0.5 * (pw * qwx + py * qwz - pz * qwy)
        dx[o + 8] = 0.5 * (pw * qwy + pz * qwx - px * qwz)
        dx[o + 9] = 0.5 * (pw * qwz + px * qwy - py * qwx)
        dx[o + 10] = (ux + dist[i + 1, 3] + wrench[i + 1, 3] - (qwy * jz * qwz - qwz * jy * qwy)) / jx
        dx[o + 11] = (uy + dist[i + 1, 4] + wrench[i + 1, 4] - (qwz * jx * qwx - qwx * jz * qwz)) / jy
        dx[o + 12] = (uz + dist[i + 1, 5] + wrench[i + 1, 5] - (qwx * jy * qwy - qwy * jx * qwx)) / jz
        wmin, wmax = quad[i, 8], quad[i, 9]
        for j in range(4):
            c = wcmd[i, j]
            if c < wmin:
                c = wmin
            elif c > wmax:
                c = wmax
            dx[o + 13 + j] = (c - x[o + 13 + j]) / tau

    dx[0] = x[3]
    dx[1] = x[4]
    dx[2] = x[5]
    dx[3] = fx / mp
    dx[4] = fy / mp
    dx[5] = fz / mp
    dx[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    jx, jy, jz = pay[1], pay[2], pay[3]
    dx[10] = (mx - (wy * jz * wz - wz * jy * wy)) / jx
    dx[11] = (my - (wz * jx * wx - wx * jz * wz)) / jy
    dx[12] = (mz - (wx * jy * wy - wy * jx * wx)) / jz


@njit(cache=True)
def gust_eval(t, g_start, g_dur, g_amp, g_count, g_ptr, dist):
    """Sum of the active 1-cosine gust on each channel at time t (t must not decrease).

    Channel c is body c // 6 (0 payload, 1.. quadrotors), axis c % 6 (force xyz, moment xyz).
    Gusts on a channel never overlap, so |value| <= the channel's amplitude bound.
    """
    nch = g_count.shape[0]
    for c in range(nch):
        k = g_ptr[c]
        while k < g_count[c] and t >= g_start[c, k] + g_dur[c, k]:
            k += 1
        g_ptr[c] = k
        v = 0.0
        if k < g_count[c] and t >= g_start[c, k]:
            phase = (t - g_start[c, k]) / g_dur[c, k]
            v = 0.5 * g_amp[c, k] * (1.0 - np.cos(2.0 * np.pi * phase))
        dist[c // 6, c % 6] = v


@njit(cache=True)
def normalize_quaternions(x, n):
    """Project every body's quaternion back onto the unit sphere."""
    for b in range(n + 1):
        o = 6 if b == 0 else BODY + QUAD * (b - 1) + 6
        s = 1.0 / np.sqrt(x[o] ** 2 + x[o + 1] ** 2 + x[o + 2] ** 2 + x[o + 3] ** 2)
        for j in range(4):
            x[o + j] *= s


@njit(cache=True)
def rk4_step(x, t, dt, wcmd, pay, quad, cab, g, gust, g_ptr, work, dist, tension, contact):
    """Advance x in place by one classical RK4 step; gusts are sampled at each stage time.

    ``gust`` is the tuple (start, duration, amplitude, count) of ``sim.wind.GustField``;
    ``tension`` ends holding the tensions at the start of the step. ``contact``: the ground's
    arrays (``sim.contact``), its wrench evaluated at every stage while a body is near the
    ground (otherwise zero, and the contact kernels are not called: passing their arrays costs
    reference counting, +40 % of a step).
    """
    ground, pts, npts, radius, ck, cc, anchor, touching, _, wrench, _ = contact
    on = near_ground(x, ground, radius)
    if not on and ground[0] != 0.0:
        for j in range(wrench.shape[0]):
            for i in range(6):
                wrench[j, i] = 0.0
    g_start, g_dur, g_amp, g_count = gust
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    nx = x.shape[0]
    h2 = 0.5 * dt
    gust_eval(t, g_start, g_dur, g_amp, g_count, g_ptr, dist)
    if on:
        contact_wrenches(x, ground, pts, npts, radius, ck, cc, anchor, touching, wrench)
    derivative(x, wcmd, dist, pay, quad, cab, g, k1, tension, wrench)
    for j in range(nx):
        xs[j] = x[j] + h2 * k1[j]
    gust_eval(t + h2, g_start, g_dur, g_amp, g_count, g_ptr, dist)
    if on:
        contact_wrenches(xs, ground, pts, npts, radius, ck, cc, anchor, touching, wrench)
    derivative(xs, wcmd, dist, pay, quad, cab, g, k2, work[5][: quad.shape[0]], wrench)
    for j in range(nx):
        xs[j] = x[j] + h2 * k2[j]
    if on:
        contact_wrenches(xs, ground, pts, npts, radius, ck, cc, anchor, touching, wrench)
    derivative(xs, wcmd, dist, pay, quad, cab, g, k3, work[5][: quad.shape[0]], wrench)
    for j in range(nx):
        xs[j] = x[j] + dt * k3[j]
    gust_eval(t + dt, g_start, g_dur, g_amp, g_count, g_ptr, dist)
    if on:
        contact_wrenches(xs, ground, pts, npts, radius, ck, cc, anchor, touching, wrench)
    derivative(xs, wcmd, dist, pay, quad, cab, g, k4, work[5][: quad.shape[0]], wrench)
    s = dt / 6.0
    for j in range(nx):
        x[j] += s * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
    normalize_quaternions(x, quad.shape[0])


@njit(cache=True)
def count_slack(tension, taut, slack_events, slack_steps):
    """Update per-cable slack bookkeeping: a taut -> slack transition is one event."""
    for i in range(tension.shape[0]):
        if tension[i] > 0.0:
            taut[i] = True
        else:
            slack_steps[i] += 1
            if taut[i]:
                slack_events[i] += 1
            taut[i] = False


@njit(cache=True)
def physics_step(x, step, dt, wcmd, world):
    """One RK4 step of the world tuple (see ``sim.simulator.Plant.world``) at step index ``step``.

    Applies due payload events first (rows of ``events``: t, mass, Jx, Jy, Jz) and
    updates the slack counters after. Time is derived from the step index (t = k dt).
    """
    (pay, quad, cab, g, gust, g_ptr, events, ev_ptr, work, dist, tension, taut, slack_events,
     slack_steps, contact) = world
    t = step * dt
    while ev_ptr[0] < events.shape[0] and events[ev_ptr[0], 0] <= t + 0.5 * dt:
        e = ev_ptr[0]
        for j in range(4):
            pay[j] = events[e, 1 + j]
        ev_ptr[0] = e + 1
    rk4_step(x, t, dt, wcmd, pay, quad, cab, g, gust, g_ptr, work, dist, tension, contact)
    count_slack(tension, taut, slack_events, slack_steps)
    ground, pts, npts, radius, ck, cc, anchor, touching, approach, _, impact = contact
    if near_ground(x, ground, radius):
        update_contacts(x, ground, pts, npts, radius, ck, cc, anchor, touching, approach, impact)


@njit(cache=True)
def advance(x, step0, n_steps, dt, wcmd, world):
    """Run n_steps physics steps with the rotor commands held; returns the new step index."""
    for k in range(n_steps):
        physics_step(x, step0 + k, dt, wcmd, world)
    return step0 + n_steps


def new_work(n: int) -> np.ndarray:
    """Scratch rows for ``rk4_step`` (k1..k4, stage state, stage tensions)."""
    return np.zeros((_RK4_SCRATCH_ROWS, BODY + QUAD * n))
