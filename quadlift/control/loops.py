"""Compiled ground-side loops: payload position (eqs. 14-21) and formation (eqs. 52-57).

Each function handles one tick for all axes / vehicles so the per-tick Python
overhead stays at a few calls; the gains are integrated in place.

numba's on-disk cache (``cache=True``) is keyed on this file, not on the ``asm`` functions
compiled into these kernels: after changing ``quadlift/control/asm.py`` delete
``quadlift/control/__pycache__/*.nb[ic]`` (or touch this file), or the old law runs.
"""

import numpy as np
from numba import njit

from quadlift.control.asm import adapt, adapt_bias, bracket, weight_ratio


@njit(cache=True)
def payload_force(p, v, ref_p, ref_v, ref_a, m_hat, g, par, gains, bias, mode, dt, may_rise, e_out,
                  s_out, u_out):
    """Total cable force the payload needs: u_P = m^ (r_d'' + lam e' + k^ s + q^ sat(s) + b^ - g),
    the vertical switching term times rho.

    b^ is the adaptive bias of ``quadlift.control.asm`` (zero unless ``tau_b`` > 0; it goes on
    learning outside the boundary layer at its edge's rate). rho (``asm.weight_ratio``) is the
    true-over-nominal weight its vertical part has learnt: the vertical switching term is sized
    to the weight the loop really carries, not to the nominal one. Without it, nominal masses
    50 % high and a drop to a third left a vertical switching term of 4 g on the payload's true
    mass, and the loop chattered on slack and snapping cables (a drawn mission, 36.8 -> 13 kg at
    47 s); with -50 % the term was half of what the true weight needs. (Horizontally the same
    scaling softened the loop after the paper's drop: 0.057 -> 0.083 m at +50 %.) The
    feedforward mass adaptation (``asm.adapt_feedforward_mass``) is added to ``u_out`` by the
    caller.
    """
    rho = weight_ratio(g, par, bias[2], mode)
    for j in range(3):
        e = ref_p[j] - p[j]
        val, s = bracket(j, e, ref_v[j] - v[j], ref_a[j], par, gains, mode, rho if j == 2 else 1.0)
        if j == 2:
            val += g
        u_out[j] = m_hat * (val + bias[j])
        e_out[j] = e
        s_out[j] = s
        adapt(j, s, par, gains, dt, mode, may_rise)
        adapt_bias(j, s, par, gains, bias, dt, mode, may_rise)


@njit(cache=True)
def thrust_attitude(ux, uy, uz, yaw, max_tilt):
    """(roll, pitch, thrust) aligning body z with u for heading yaw (eqs. 56-57).

    The tilt is limited to ``max_tilt`` by shortening the horizontal part of u and a
    downward request is turned into the minimum upright one; returns whether it limited.
    """
    limited = False
    horiz = np.sqrt(ux * ux + uy * uy)
    zmin = horiz / np.tan(max_tilt)
    if uz < zmin:
        limited = True
        if uz <= 0.0:
            uz = 1e-3
        if horiz > 0.0:
            scale = uz * np.tan(max_tilt) / horiz
            ux *= scale
            uy *= scale
    c, s = np.cos(yaw), np.sin(yaw)
    a = ux * c + uy * s
    roll = np.arctan((ux * s - uy * c) / np.sqrt(a * a + uz * uz))
    pitch = np.arctan(a / uz)
    return roll, pitch, np.sqrt(ux * ux + uy * uy + uz * uz), limited


@njit(cache=True)
def formation_targets(p_p, v_p, a_pd, r_p, attach, level_attach, lvl_dot, lvl_ddot, nd, nd_dot, nd_ddot,
                      quad_p, quad_v, t_d, residual, m_hat, g, yaw, max_tilt, t_max, par, gains, bias, mode,
                      dt, may_rise, targets, e_out, u_out, limited, rest_length, hold_w):
    """Attitude/thrust targets (roll, pitch, yaw, thrust) of every vehicle for one ground tick.

    Desired quadrotor position (eq. 52): r_Qd = r_P + Rz(psi_P) b_i + L_i n_di, i.e. the
    attachment point of a *level* payload with the measured heading (``level_attach``),
    not of the measured tilted one: with R_P the quadrotors chase the payload's tilt
    and cancel the cables' restoring moment (docs/DEVIATIONS.md, finding 2). L_i is the measured
    cable length (from ``attach`` = R_P b_i). Its derivatives: r_Qd' = r_P' + (Rz b_i)' + L_i n_di'
    and r_Qd'' = r_Pd'' + (Rz b_i)'' + L_i n_di'' (the length rate and the heading's rotation are
    neglected: the cables are stiff; ``lvl_dot``/``lvl_ddot`` and ``nd_dot``/``nd_ddot`` are the
    tilting formation's derivatives (``formation_tilt``), zero for the paper's fixed formation).
    u_Qi = m^_Q (r_Qd'' + lam e' + k^ s + q^ sat(s) - g) + T_di n_i + r / N, with n_i
    measured. r = u_P - D_d T_d is the part of the payload's force request the bounded
    tensions cannot carry (saturation-aware allocation): an equal share of it on every
    vehicle reaches the payload through the taut, stiff cables.

    ``a_pd`` is the formation's feedforward acceleration (the caller passes r_Pd'' plus the
    payload loop's commanded feedback acceleration, see ``GroundController``).

    Slack-cable hold (``hold_w`` > 0, rad/s; ``rest_length`` = L0): a cable measured shorter
    than its rest length is slack (taut it is longer: L0 + T / k_C). Along the cable the
    formation loop has no position error (the measured length is used), so nothing brings
    a vehicle that has drifted toward the payload back out. While slack, the desired
    position uses L0 and the vehicle adds an outward push along the cable,
    m^_Q (w^2 (L0 - L) - 2 w L'), never inward; a taut cable is not touched.
    """
    n = quad_p.shape[0]
    u = np.empty(3)
    s_vec = np.empty(3)
    for i in range(n):
        dx = quad_p[i, 0] - (p_p[0] + attach[i, 0])
        dy = quad_p[i, 1] - (p_p[1] + attach[i, 1])
        dz = quad_p[i, 2] - (p_p[2] + attach[i, 2])
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        slack = hold_w > 0.0 and length < rest_length
        l_ref = rest_length if slack else length
        for j in range(3):
            rqd = p_p[j] + level_attach[i, j] + l_ref * nd[i, j]
            e = rqd - quad_p[i, j]
            val, s = bracket(j, e, v_p[j] + lvl_dot[i, j] + l_ref * nd_dot[i, j] - quad_v[i, j],
                             a_pd[j] + lvl_ddot[i, j] + l_ref * nd_ddot[i, j], par, gains[i], mode, 1.0)
            if j == 2:
                val += g
            cable = (dx, dy, dz)[j] / length
            u[j] = m_hat[i] * (val + bias[i, j]) + t_d[i] * cable + residual[j] / n
            e_out[i, j] = e
            s_vec[j] = s
            adapt(j, s, par, gains[i], dt, mode, may_rise[i])
        if slack:
            ldot = ((quad_v[i, 0] - v_p[0]) * dx + (quad_v[i, 1] - v_p[1]) * dy
                    + (quad_v[i, 2] - v_p[2]) * dz) / length
            push = m_hat[i] * (hold_w * hold_w * (rest_length - length) - 2.0 * hold_w * ldot)
            if push > 0.0:
                u[0] += push * dx / length
                u[1] += push * dy / length
                u[2] += push * dz / length
        # The bias learns only across the cable: along it the quadrotor's force balance is
        # the tension's (the payload loop's), and the measured length leaves no error there.
        sn = (s_vec[0] * dx + s_vec[1] * dy + s_vec[2] * dz) / (length * length)
        s_vec[0] -= sn * dx
        s_vec[1] -= sn * dy
        s_vec[2] -= sn * dz
        for j in range(3):
            adapt_bias(j, s_vec[j], par, gains[i], bias[i], dt, mode, may_rise[i])
        roll, pitch, thrust, lim = thrust_attitude(u[0], u[1], u[2], yaw, max_tilt)
        if thrust > t_max:
            thrust, lim = t_max, True
        limited[i] = lim
        targets[i, 0], targets[i, 1], targets[i, 2], targets[i, 3] = roll, pitch, yaw, thrust
        u_out[i, 0], u_out[i, 1], u_out[i, 2] = u[0], u[1], u[2]


@njit(cache=True)
def formation_frame(q, attach_body, nd_body, nd_body_dot, nd_body_ddot, heading, tau, dt, force, r_p, att_w,
                    lvl_w, nd, nd_dot, nd_ddot, lvl_dot, lvl_ddot, u_local):
    """Frames of one ground tick, compiled (the per-tick Python overhead matters).

    From the payload quaternion ``q`` (scalar first): ``r_p`` = R_P; the formation heading
    (the payload's yaw through a first-order filter of time constant ``tau``, state in
    ``heading`` = [initialised flag, value]; ``tau`` <= 0: no filter); ``att_w`` = R_P b_i,
    ``lvl_w`` = Rz b_i, ``nd`` = Rz n_di (rows) and ``nd_dot``, ``nd_ddot`` its rates in a formation
    move (``nd_body_dot``, ``nd_body_ddot``: quadlift.control.formation; zero otherwise), ``lvl_dot``,
    ``lvl_ddot`` zero (the tilt adds its own rates); ``u_local`` = Rz^T ``force``. Returns the
    heading's cosine and sine.
    """
    w, x, y, z = q[0], q[1], q[2], q[3]
    inv = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * inv, x * inv, y * inv, z * inv
    r_p[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r_p[0, 1] = 2.0 * (x * y - w * z)
    r_p[0, 2] = 2.0 * (x * z + w * y)
    r_p[1, 0] = 2.0 * (x * y + w * z)
    r_p[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r_p[1, 2] = 2.0 * (y * z - w * x)
    r_p[2, 0] = 2.0 * (x * z - w * y)
    r_p[2, 1] = 2.0 * (y * z + w * x)
    r_p[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    psi = np.arctan2(r_p[1, 0], r_p[0, 0])
    if tau > 0.0:
        if heading[0] == 0.0:
            heading[0], heading[1] = 1.0, psi
        d = (psi - heading[1] + np.pi) % (2.0 * np.pi) - np.pi
        heading[1] += d * min(1.0, dt / tau)
        psi = heading[1]
    c, s = np.cos(psi), np.sin(psi)
    for i in range(attach_body.shape[0]):
        bx, by, bz = attach_body[i, 0], attach_body[i, 1], attach_body[i, 2]
        for j in range(3):
            att_w[i, j] = r_p[j, 0] * bx + r_p[j, 1] * by + r_p[j, 2] * bz
        lvl_w[i, 0], lvl_w[i, 1], lvl_w[i, 2] = c * bx - s * by, s * bx + c * by, bz
        nx, ny, nz = nd_body[i, 0], nd_body[i, 1], nd_body[i, 2]
        nd[i, 0], nd[i, 1], nd[i, 2] = c * nx - s * ny, s * nx + c * ny, nz
        nx, ny, nz = nd_body_dot[i, 0], nd_body_dot[i, 1], nd_body_dot[i, 2]
        nd_dot[i, 0], nd_dot[i, 1], nd_dot[i, 2] = c * nx - s * ny, s * nx + c * ny, nz
        nx, ny, nz = nd_body_ddot[i, 0], nd_body_ddot[i, 1], nd_body_ddot[i, 2]
        nd_ddot[i, 0], nd_ddot[i, 1], nd_ddot[i, 2] = c * nx - s * ny, s * nx + c * ny, nz
        for j in range(3):
            lvl_dot[i, j] = 0.0
            lvl_ddot[i, j] = 0.0
    u_local[0] = c * force[0] + s * force[1]
    u_local[1] = -s * force[0] + c * force[1]
    u_local[2] = force[2]
    return c, s


@njit(cache=True)
def formation_tilt(acc, g, force, state, omega, max_tilt, dt, lvl, lvl_dot, lvl_ddot, nd, nd_dot, nd_ddot,
                   rot, c, s, u_bal, v_meas, dist_gain, dist_tau, dist_on):
    """Tilt the formation's desired directions and attachment points toward r_Pd'' - g (one tick).

    The fixed square formation makes sideways force only by tension *differences*; tilting
    the whole set of desired directions by R_T, so that its axis lies along the cable force
    the payload needs, lets the min-norm tension distribution share it (near) equally.

    R_T = Ry(theta_T) Rx(phi_T) (world frame; its z axis is the cable-direction formula of
    the desired angles, [cos phi sin theta, -sin phi, cos phi cos theta]). The target
    angles are those of the target ``acc`` + [0, 0, ``g``] (the caller passes the payload's
    reference acceleration, so the target is r_Pd'' - gravity), its tilt bounded to
    ``max_tilt`` (rad; the horizontal part shortened; the filter's lead may pass the bound
    briefly while the target moves along it); a target with z <= 0 keeps the previous one.
    ``force`` = u_P.
    Each angle follows its target through a critically damped second-order filter of natural
    frequency ``omega`` (1 / tilt_tau_s) with a lead that cancels its lag of 2 / omega,
    x'' = omega^2 (x_t + (2 / omega) x_t' - x) - 2 omega x' (x_t' by difference of successive
    targets: the caller's target is smooth), whose states give the tilt rate and
    acceleration analytically (semi-implicit Euler, this tick's outputs from the states
    before the step). Without the lead the 0.1 s filter's lag on a 1.2 m/s^2, 10 s circle
    left a 9 % tension spread. ``state`` = [phi, phi', theta, theta', phi_t, theta_t,
    initialised, phi_t', theta_t', observer initialised, v_x, v_y (previous measured velocity),
    d_x, d_y].

    Disturbance correction (``dist_gain`` > 0; ``tilt_disturbance_gain``): d is the payload's
    unexplained horizontal acceleration, the difference quotient of the measured velocity
    ``v_meas`` minus the reference acceleration ``acc``, through a first-order low-pass of time
    constant ``dist_tau``; the target becomes that of ``acc`` - ``dist_gain`` d (a gust pushing the
    payload turns the formation against it). Mass-free and kinematic (no tensions, no u_P: the
    loop through the tension offset of the payload loop's force stays open). The correction
    bypasses the lead (with the lead, or with a 0.3 s filter, -50 % runs oscillated at the cable
    modes: cable-angle RMS up to 3.4 deg). The observer runs whenever ``dist_gain`` > 0; the
    correction is applied only while ``dist_on`` (the caller: the tension QP was infeasible on
    the previous tick, unless ``tilt_disturbance_infeasible_only`` is false).

    In: ``nd`` rows Rz(psi) n_di (the untilted desired directions, world; ``nd_dot``, ``nd_ddot``
    their rates in a formation move) and ``lvl`` rows Rz(psi) b_i (the level payload's attachment
    points; ``lvl_dot``, ``lvl_ddot`` zero). Out: both rotated by R_T, with their
    first and second time derivatives (``*_dot``, ``*_ddot``; the formation heading's rotation
    neglected, as in ``formation_targets``): the desired configuration is the hovering one
    turned as a whole, payload attachments included (with the level attachments untilted the
    payload's torque balance leaves the tensions unequal: 12.7 % median spread on a 1.2 m/s^2
    circle against 9.2 %, both without the lead; 2.3 % with both); ``rot`` = R_T;
    ``u_bal`` = Rz^T R_T^T u_P: with D the untilted desired directions in the heading frame,
    R_T Rz D f = u_P iff D f = ``u_bal``, so the tension QP keeps its fixed D.
    """
    fz = acc[2] + g
    ok, phi_t, th_t = tilt_angles(acc[0], acc[1], fz, max_tilt)
    if ok:
        if state[6] != 0.0:  # the target's rate, for the lead (none on the first tick)
            state[7], state[8] = (phi_t - state[4]) / dt, (th_t - state[5]) / dt
        else:  # the first tick: the filter starts on its target (a step from level kicked the vehicles)
            state[0], state[2] = phi_t, th_t
        state[4], state[5], state[6] = phi_t, th_t, 1.0
    else:
        state[7], state[8] = 0.0, 0.0
    # disturbance correction: the target of acc - dist_gain d minus that of acc (no lead)
    dphi_c, dth_c = 0.0, 0.0
    if dist_gain > 0.0:
        if state[9] == 0.0:
            state[9], state[10], state[11] = 1.0, v_meas[0], v_meas[1]
        k = min(1.0, dt / dist_tau)
        for j in range(2):
            a = (v_meas[j] - state[10 + j]) / dt
            state[10 + j] = v_meas[j]
            state[12 + j] += (a - acc[j] - state[12 + j]) * k
        ok, phi_c, th_c = tilt_angles(acc[0] - dist_gain * state[12], acc[1] - dist_gain * state[13], fz,
                                       max_tilt)
        if dist_on and ok and state[6] != 0.0:
            dphi_c, dth_c = phi_c - state[4], th_c - state[5]
    w2 = omega * omega
    lead = 2.0 / omega
    phi, dphi, th, dth = state[0], state[1], state[2], state[3]
    ddphi = w2 * (state[4] + dphi_c + lead * state[7] - phi) - 2.0 * omega * dphi
    ddth = w2 * (state[5] + dth_c + lead * state[8] - th) - 2.0 * omega * dth
    state[1] = dphi + dt * ddphi
    state[0] = phi + dt * state[1]
    state[3] = dth + dt * ddth
    state[2] = th + dt * state[3]
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    # R_T = Ry(theta) Rx(phi)
    rot[0, 0], rot[0, 1], rot[0, 2] = ct, st * sp, st * cp
    rot[1, 0], rot[1, 1], rot[1, 2] = 0.0, cp, -sp
    rot[2, 0], rot[2, 1], rot[2, 2] = -st, ct * sp, ct * cp
    _tilt_rows(nd, nd_dot, nd_ddot, cp, sp, ct, st, dphi, ddphi, dth, ddth)
    _tilt_rows(lvl, lvl_dot, lvl_ddot, cp, sp, ct, st, dphi, ddphi, dth, ddth)
    # u_bal = Rz^T R_T^T u_P
    fx, fy, fz = force[0], force[1], force[2]
    vx = rot[0, 0] * fx + rot[1, 0] * fy + rot[2, 0] * fz
    vy = rot[0, 1] * fx + rot[1, 1] * fy + rot[2, 1] * fz
    vz = rot[0, 2] * fx + rot[1, 2] * fy + rot[2, 2] * fz
    u_bal[0] = c * vx + s * vy
    u_bal[1] = -s * vx + c * vy
    u_bal[2] = vz


@njit(cache=True)
def tilt_angles(fx, fy, fz, max_tilt):
    """(usable, phi, theta) of the direction (fx, fy, fz), its tilt bounded to ``max_tilt``
    (the horizontal part shortened); not usable when zero or not pointing up."""
    norm = np.sqrt(fx * fx + fy * fy + fz * fz)
    if not (norm > 0.0 and fz > 0.0):
        return False, 0.0, 0.0
    wx, wy, wz = fx / norm, fy / norm, fz / norm
    h = np.sqrt(wx * wx + wy * wy)
    smax = np.sin(max_tilt)
    if h > smax:
        wx, wy, wz = smax * wx / h, smax * wy / h, np.cos(max_tilt)
    return True, -np.arcsin(wy), np.arctan2(wx, wz)


@njit(cache=True)
def _tilt_rows(v, v_dot, v_ddot, cp, sp, ct, st, dphi, ddphi, dth, ddth):
    """Rows m of ``v`` (with their own rates m', m'' in ``v_dot``, ``v_ddot``: a formation move)
    turned in place by R = Ry(theta) Rx(phi): R m, R' m + R m', R'' m + 2 R' m' + R m''."""
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    rx1 = np.array([[0.0, 0.0, 0.0], [0.0, -sp, -cp], [0.0, cp, -sp]])  # d Rx / d phi
    rx2 = np.array([[0.0, 0.0, 0.0], [0.0, -cp, sp], [0.0, -sp, -cp]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    ry1 = np.array([[-st, 0.0, ct], [0.0, 0.0, 0.0], [-ct, 0.0, -st]])  # d Ry / d theta
    ry2 = np.array([[-ct, 0.0, -st], [0.0, 0.0, 0.0], [st, 0.0, -ct]])
    r = ry @ rx
    r1 = dth * (ry1 @ rx) + dphi * (ry @ rx1)
    r2 = ((dth * dth) * ry2 + ddth * ry1) @ rx + (2.0 * dth * dphi) * (ry1 @ rx1) \
        + ry @ ((dphi * dphi) * rx2 + ddphi * rx1)
    for i in range(v.shape[0]):
        m0, m1, m2 = v[i, 0], v[i, 1], v[i, 2]
        d0, d1, d2 = v_dot[i, 0], v_dot[i, 1], v_dot[i, 2]
        e0, e1, e2 = v_ddot[i, 0], v_ddot[i, 1], v_ddot[i, 2]
        for j in range(3):
            v[i, j] = r[j, 0] * m0 + r[j, 1] * m1 + r[j, 2] * m2
            v_dot[i, j] = (r1[j, 0] * m0 + r1[j, 1] * m1 + r1[j, 2] * m2
                           + r[j, 0] * d0 + r[j, 1] * d1 + r[j, 2] * d2)
            v_ddot[i, j] = (r2[j, 0] * m0 + r2[j, 1] * m1 + r2[j, 2] * m2
                            + 2.0 * (r1[j, 0] * d0 + r1[j, 1] * d1 + r1[j, 2] * d2)
                            + r[j, 0] * e0 + r[j, 1] * e1 + r[j, 2] * e2)


@njit(cache=True)
def tilt_residual(u_bal, d, t_d, c, s, rot, out):
    """World residual R_T Rz (u_bal - D t_d) of the tilted formation's tension distribution."""
    r = np.empty(3)
    for j in range(3):
        acc = u_bal[j]
        for i in range(t_d.shape[0]):
            acc -= d[j, i] * t_d[i]
        r[j] = acc
    hx, hy = c * r[0] - s * r[1], s * r[0] + c * r[1]
    for j in range(3):
        out[j] = rot[j, 0] * hx + rot[j, 1] * hy + rot[j, 2] * r[2]
