"""The ground-side controller: payload loop, tension distribution, formation loop.

The paper's controller (and its SM and FL baselines) under the protocol every runner flies
(``quadlift.control.base``): ``update(t, payload state, vehicle states) -> targets``, called
alike by the in-process runner and the MAVLink ground station; ``self._nd`` holds the
tick's (possibly tilted) desired cable directions.
"""

import math

import numpy as np
from numba import njit

from quadlift.control.allocation import OPTIMAL, TensionAllocator, allocate
from quadlift.control.asm import MODES, adapt_feedforward_mass, initial_gains, law_params
from quadlift.control.base import GroundControl
from quadlift.control.formation import FormationPlan, directions, measured_angles
from quadlift.control.loops import (
    formation_frame,
    formation_targets,
    formation_tilt,
    payload_force,
    tilt_residual,
)
from quadlift.geometry import cable_directions
from quadlift.reference import join_path, minimum_jerk, quintic_state, reference_state

JOIN_TOL_M, JOIN_TOL_M_S = 0.02, 0.02  # a payload this close to its path (m, m/s) needs no join
FLOOR_SHARE = 0.7  # the tension floor is at most this share of a cable's part of the asked weight
HOLD_PHASE_RAD = 0.5  # the slack-cable hold's frequency times the loop delay, at most (link_delay)


class GroundController(GroundControl):
    """Adaptive sliding-mode payload and formation control with QP tension distribution.

    ``kind`` is "asm", "sm" or "fl" (see ``quadlift.control.asm``). Nominal masses
    come from the mission's true ones times its nominal error factor.
    """

    def __init__(self, mission, kind: str | None = None):
        ctl = mission.controller
        super().__init__(mission, kind or ctl.kind)
        self.mode = MODES[self.kind]
        n = self.n
        self.yaw = float(ctl.yaw_rad)
        self.max_tilt = np.radians(mission.controller.max_tilt_deg)
        self.max_thrust = mission.vehicle.max_thrust_n
        self.par_p = law_params(ctl.payload)
        self.par_f = law_params(ctl.formation)
        self.gains_p = initial_gains(self.par_p)
        # learned ratio theta of the payload loop's feedforward mass (m^ (1 + theta) r_d'', x/y)
        self.ff_mass = np.zeros(1)
        self._ff_tau = float(ctl.feedforward_mass_tau_s)
        self.gains_f = np.stack([initial_gains(self.par_f) for _ in range(n)])
        f = mission.formation
        self._d_body = cable_directions(f.desired_roll_rad, f.desired_pitch_rad)
        self._nd_body = self._d_body.T.copy()
        self._nd_body_dot = np.zeros((n, 3))  # their rates while the formation moves
        self._nd_body_ddot = np.zeros((n, 3))
        # The formation moves, never steps (quadlift.control.formation): from the one the vehicles
        # fly at the first update to the mission's desired angles, then to each of its
        # [[formation.changes]] and an operator's scale of them (set_cable_scale).
        self._goal = np.array([f.desired_roll_rad, f.desired_pitch_rad], float)  # the mission's now
        self._changes = list(f.changes)
        self._cable_scale = 1.0
        self._plan: FormationPlan | None = None
        self._formation_rate = math.radians(ctl.formation_rate_deg_s)
        self._t = 0.0  # the last update's time
        # The join (``join_path``): a payload that is not on its path when control begins (a start
        # away from the reference, at rest on a moving one, a take-over) flies a correction that
        # starts where it is, as it moves, and fades into the path within the speed and
        # acceleration limits; (t0, duration, coefficients), or None. 0 = off: the raw step.
        self._join_limits = (float(ctl.join_speed_m_s), float(ctl.join_accel_m_s2))
        self._join = None
        self.join_s = 0.0  # how long the join takes (0: none was needed)
        cab = mission.cables
        self.allocator = TensionAllocator(n, cab.tension_max_n, cab.tension_min_n,
                                          row_weights=(1.0, 1.0, ctl.fallback_vertical_weight))
        ref = mission.reference
        self._ref = ref
        self._blend_s = float(ref.takeoff_blend_s)
        self._clock_rate = (1.0, 0.0)  # d(mission time)/d(sim time) and its derivative (clock_rate)
        self._start_offset = np.asarray(mission.initial.payload_position_m, float) - reference_state(
            ref, 0.0)[0]
        # The formation's feedforward acceleration: r_Pd'' plus ``formation_command_feedforward``
        # times the payload loop's feedback acceleration (x, y; see ``update``).
        self._cmd_ff = float(ctl.formation_command_feedforward)
        self._a_form = np.zeros(3)
        self._bias_prev = np.zeros(3)
        # Slack-cable hold (``controller.cable_hold_omega_rad_s``; see loops.formation_targets).
        self._rest_length = float(cab.rest_length_m)
        self._hold_w = float(ctl.cable_hold_omega_rad_s)
        self._hold_w_set = self._hold_w  # the mission's; lowered over a delayed link (link_delay)
        # The formation is laid out in the payload's heading (no twist, psi_C = psi_P), low-pass
        # filtered (``controller.formation_heading_tau_s``; 0 = no filter): following the
        # measured heading tick by tick couples the payload's fast yaw swings straight into
        # the desired quadrotor positions (1.77 m from the centre), and with -50 % parameters
        # that loop sustains a ~1.9 Hz yaw/cable-angle oscillation.
        self._heading_tau = float(ctl.formation_heading_tau_s)
        self._heading = np.zeros(2)  # [initialised, filtered heading]
        self._r_p = np.eye(3)
        self._att_w = np.zeros((n, 3))
        self._lvl_w = np.zeros((n, 3))
        self._u_local = np.zeros(3)
        # Tilting formation (``controller.formation_tilt``; loops.formation_tilt; docs/DEVIATIONS.md
        # 14): the desired cable directions and the level attachment points are rotated by R_T,
        # the vertical turned toward the payload's reference acceleration minus gravity,
        # r_Pd'' - g (mass-free: the direction of the cable force the payload needs to follow its
        # reference without wind), through a critically damped filter with lead. Not u_P: the
        # realised tensions are the desired ones plus a common offset set by the vertical balance
        # (the quadrotors' mass error reaches the payload along the cables), so u_P's direction is
        # not the cable force's (after the drop with +50 % it points *down*, 130-170 deg from
        # vertical). Not the payload loop's feedback either: through that offset it closes a loop
        # (diverged on a circle with a 0.05 s filter; half of it with 0.5 s raised the slack after
        # the drop from 3.7 / 2.0 s to 6.7 / 5.3 s, +50 %, seeds 1 / 2). Off: R_T = I and the
        # derivatives of the desired positions stay zero (the paper's fixed formation).
        self._tilt = bool(ctl.formation_tilt)
        self._tilt_omega = 1.0 / float(ctl.formation_tilt_tau_s)
        self._tilt_max = np.radians(ctl.formation_tilt_max_deg)
        self._tilt_state = np.zeros(14)
        # its disturbance correction (``controller.formation_tilt_disturbance_gain`` / ``_tau_s``):
        # the target turns against the payload's filtered unexplained acceleration, measured
        # dv/dt - r_Pd'' (loops.formation_tilt; 0 = off)
        self._tilt_dist_gain = float(ctl.formation_tilt_disturbance_gain)
        self._tilt_dist_tau = float(ctl.formation_tilt_disturbance_tau_s)
        self._v_meas = np.zeros(3)
        # applied only while the tension QP is infeasible (u_P outside the tension cone, judged on
        # the previous tick: the ground station's own state), unless
        # ``formation_tilt_disturbance_infeasible_only`` is false
        self._tilt_dist_gated = bool(ctl.formation_tilt_disturbance_infeasible_only)
        # [payload loop may raise its gains (no vehicle was limited), last distribution fell back]
        self._flags = np.array([True, False])
        self._tilt_rot = np.eye(3)
        self._nd_dot = np.zeros((n, 3))
        self._lvl_dot = np.zeros((n, 3))
        self._lvl_ddot = np.zeros((n, 3))
        self._nd_ddot = np.zeros((n, 3))
        self._u_bal = np.zeros(3)
        self.tick.tension_d[:] = np.clip(0.0, cab.tension_min_n, cab.tension_max_n)  # held until a solve
        self._active = np.ones(n, dtype=np.bool_)  # False: the vehicle was dropped (drop_vehicle)
        # The tick runs as one compiled call (``_tick``); its state and parameters, in its order.
        k = self.tick
        self._pre = (self.m_p_hat, self.g, self.par_p, self.gains_p, self.bias_p, self._bias_prev,
                     self.mode, k.error, k.s, k.force, self._a_form, self._cmd_ff, self.ff_mass,
                     self._ff_tau, self.attach_body, self._nd_body, self._nd_body_dot, self._nd_body_ddot,
                     self._heading, self._heading_tau,
                     self._r_p, self._att_w, self._lvl_w, self._nd, self._u_local, self._tilt,
                     self._tilt_state, self._tilt_omega, self._tilt_max, self._lvl_dot, self._lvl_ddot,
                     self._nd_dot, self._nd_ddot, self._tilt_rot, self._u_bal, self._v_meas,
                     self._tilt_dist_gain, self._tilt_dist_tau, self._tilt_dist_gated, self._d_body,
                     *self.allocator.kernel_args, k.tension_d, k.residual, self.m_q_hat, self.yaw,
                     self.max_tilt, self.max_thrust, self.par_f, self.gains_f, self.bias_f, k.targets,
                     k.formation_error, k.thrust_vector, k.limited, self._active, self._rest_length,
                     self._hold_w, float(cab.tension_min_n))

    def reference(self, t: float):
        """(p, v, a) the payload loop tracks: the mission's reference, blended in from the start.

        With ``takeoff_blend_s`` > 0 the offset between the payload's initial position
        and the reference's first point fades out along a quintic minimum-jerk law, so
        the start is a feasible climb rather than a 16 m step (see docs/DEVIATIONS.md).
        """
        p, v, a = self._route(t)
        if self._join is not None:
            elapsed, duration, coeffs = self._join
            dp, dv, da = quintic_state(coeffs, duration, elapsed)
            p, v, a = p + dp, v + dv, a + da
        return p, v, a

    def _route(self, t: float):
        """The path at mission time t, its rates on the mission clock's (eased) rate."""
        p, v, a = self.path_at(t)
        rate, rate_dot = self._clock_rate
        if rate != 1.0 or rate_dot != 0.0:
            v, a = v * rate, a * rate * rate + v * rate_dot
        return p, v, a

    def path_at(self, t: float):
        """(p, v, a) of the path itself: the operation's, or the mission's reference (blended)."""
        if self.path is not None:
            p, v, a = self.path(t)
        else:
            p, v, a = reference_state(self._ref, t)
            if t < self._blend_s:
                s, ds, dds = minimum_jerk(t / self._blend_s)
                p = p + (1.0 - s) * self._start_offset
                v = v - ds / self._blend_s * self._start_offset
                a = a - dds / self._blend_s**2 * self._start_offset
        return p, v, a

    def _plan_join(self, t: float, p_p, v_p) -> None:
        """At the first update: the join from the payload's state onto its path, if it is off it."""
        v_max, a_max = self._join_limits
        if v_max <= 0.0 or a_max <= 0.0:
            return
        p, v, a = self._route(t)
        dp, dv = np.asarray(p_p, float) - p, np.asarray(v_p, float) - v
        if np.linalg.norm(dp) < JOIN_TOL_M and np.linalg.norm(dv) < JOIN_TOL_M_S:
            return
        self.join_s, coeffs = join_path(dp, dv, -a, v_max, a_max)
        self._join = [0.0, self.join_s, coeffs]  # (sim seconds into it, duration, coefficients)

    def clock_rate(self, rate: float, rate_dot: float) -> None:
        self._clock_rate = (float(rate), float(rate_dot))

    def update(self, t, p_p, v_p, q_p, quad_p, quad_v, dt: float | None = None) -> np.ndarray:
        """Targets (N, 4): roll, pitch, yaw (rad), thrust (N) for each vehicle at time t.

        ``dt``: the time since the previous update when it is not one ground tick (a ground
        station that missed ticks integrates its adaptive laws over the real interval)."""
        if dt is not None:
            self.dt = dt
        self._t = t
        if self._plan is None:
            self._plan_join(t, p_p, v_p)
            self._plan = FormationPlan(*measured_angles(quad_p, p_p, _yaw(q_p), self.attach_body),
                                       self._formation_rate)
            self._plan.move_to(t, *(self._goal * self._cable_scale))
        while self._changes and self._changes[0].t_s <= t:
            c = self._changes.pop(0)
            self._goal = np.array([c.desired_roll_rad, c.desired_pitch_rad], float)
            self._plan.move_to(t, *(self._goal * self._cable_scale))
        if self._plan.moving:
            self._step_formation(t)
        ref_p, ref_v, ref_a = self.reference(t)
        if self._join is not None:  # (on sim time: the mission's clock may be easing in)
            self._join[0] += self.dt
            if self._join[0] >= self._join[1]:
                self._join = None
        self.tick.ref[:] = ref_p
        self.allocator.account(_tick(p_p, v_p, np.asarray(q_p, dtype=float), quad_p, quad_v, ref_p, ref_v,
                                     ref_a, self.dt, self._flags, *self._pre))
        return self.tick.targets

    def set_cable_scale(self, scale: float) -> bool:
        self._cable_scale = float(scale)
        if self._plan is not None:
            self._plan.move_to(self._t, *(self._goal * self._cable_scale))
        return True

    def _step_formation(self, t: float) -> None:
        """The formation move's directions at t, with their rates for the formation loop."""
        now = self._plan.at(t)
        if now is not None:
            n, n_dot, n_ddot = directions(*now)
            self._nd_body[:], self._nd_body_dot[:], self._nd_body_ddot[:] = n, n_dot, n_ddot
            self._d_body[:] = n.T

    def engage(self, thrust_n: np.ndarray, quad_q: np.ndarray) -> None:
        """Bumpless take-over (ours; ASM only): start the adaptive biases from the load the
        vehicles carry. Their thrusts' vertical parts hold up the whole formation, so their sum
        over the nominal total weight, rho = sum T_i (R_i e3)_z / ((sum m^_Q + m^_P) g), is the
        true-over-nominal mass ratio (exact for the missions' uniform nominal error; the cables
        are internal forces), and b^_z = g (rho - 1) makes the first command hold what is held
        (m^ (g + b^_z) = rho m^ g), where the nominal masses alone are 50 % off: measured on
        missions/hover.toml without wind, the first 10 s moved the payload 4.71 m (+50 %) and
        11.42 m (-50 %) before, 0.000 m after. The SM and FL baselines keep the paper's
        nominal-mass start (they have no adaptation to hand the estimate to)."""
        if self.kind != "asm":
            return
        q = np.asarray(quad_q, dtype=float)
        bz = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # (R e3)_z of each (unit) quaternion
        held = float(np.sum(np.asarray(thrust_n, dtype=float) * bz))
        rho = held / ((float(self.m_q_hat.sum()) + self.m_p_hat) * self.g)
        if not (math.isfinite(rho) and 0.1 <= rho <= 10.0):
            return  # no trustworthy measurement: the nominal start
        self.bias_p[2] = self.bias_f[:, 2] = self.g * (rho - 1.0)

    def engage_masses(self, payload_ratio: float, vehicle_ratios: np.ndarray) -> None:
        """Start from true-over-nominal mass ratios rho measured body by body (an [operation]'s
        pickup): the nominal masses become rho m^ (ASM only, as ``engage``). Masses, not
        biases as ``engage`` gives (which keeps the paper's runs on their nominal masses): a
        climb from the ground accelerates, and a bias holds the weight but feeds the climb's
        acceleration forward on the nominal mass. Measured, missions/lift.toml in process, -50 %,
        gusts, seeds 1-3, largest error in the 10 s after lift-off: biases 0.96 / 0.80 / 1.39 m,
        masses 0.37 / 0.47 / 0.36 m."""
        if self.kind != "asm":
            return
        self.m_p_hat *= float(payload_ratio)
        self.m_q_hat *= np.asarray(vehicle_ratios, float)
        self._pre = (self.m_p_hat,) + self._pre[1:]

    def link_delay(self, delay_s: float) -> None:
        """Keep the slack-cable hold inside its phase margin over a delayed link: omega tau <=
        HOLD_PHASE_RAD (0.5 rad, 29 deg of lag at the hold's own frequency). The hold is a
        stiff spring-damper on the cable length (20 rad/s): behind the 55-60 ms of a 25 +- 5 ms
        one-way link it is lagged 1.1 rad and pumps the light payload after the drop. Measured,
        campaigns/link-grid.toml cell 25 ms, 10 % loss, -50 %, seed 1, RMS after the drop:
        0.152 m at 20 rad/s, 0.144 m at 10 rad/s (formation lam 14 instead of 20: 0.168 m; 10:
        diverged). Up to ~25 ms of loop delay the mission's value stands (a perfect link and
        in process: unchanged, bit for bit)."""
        w = self._hold_w_set
        if delay_s > 0.0 and math.isfinite(delay_s):
            w = min(w, HOLD_PHASE_RAD / delay_s)
        if w != self._hold_w:
            self._hold_w = w
            self._pre = self._pre[:-2] + (w, self._pre[-1])

    def accelerations(self, p_p: np.ndarray, quad_p: np.ndarray) -> np.ndarray:
        """(1 + N, 3) the acceleration the last targets give the payload (row 0) and each
        vehicle, as this controller models the bodies: for a Smith predictor (``p_p``/``quad_p``
        the positions the last update flew on).

        A body's force is what the law commanded of it: u_P for the payload; for a vehicle its
        thrust along the commanded body z (after the tilt and thrust limits), less its cable's
        desired tension and the residual share meant for the payload. Over the nominal mass,
        less gravity and the adaptive bias (it stands for the weight the nominal mass gets
        wrong, not for motion), that is the acceleration the law asked for. A vehicle realises
        it scaled by m^ / m, which its vertical bias measures once settled: m^ (b_z + g) = m g,
        so m^ / m = g / (g + b_z) (bounded to [0.1, 10]; 1 without a bias, as for the "sm" and
        "fl" laws). The payload's is left unscaled: its vertical bias also carries the
        vehicles' weight error along the cables (the tension the vehicles fail to add), so the
        same formula misjudges it threefold after the drop. Measured, -50 %, after the drop, 25 ms
        +- 5 ms one way: both scaled 0.216 m RMS (no loss); vehicles scaled, payload not, 0.177 m
        (10 % loss, campaigns/link-grid.toml); neither scaled 0.278 m (no loss)."""
        k = self.tick
        out = np.empty((self.n + 1, 3))
        out[0] = k.force / self.m_p_hat - self.bias_p
        out[0, 2] -= self.g
        roll, pitch, yaw, thrust = k.targets.T
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        cy, sy = np.cos(yaw), np.sin(yaw)
        z = np.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], axis=1)
        cable = quad_p - (p_p + self._att_w)
        length = np.linalg.norm(cable, axis=1)
        f = thrust[:, None] * z - (k.tension_d / length)[:, None] * cable - k.residual / self.n
        out[1:] = f / self.m_q_hat[:, None] - self.bias_f
        out[1:, 2] -= self.g
        out[1:] *= np.clip(self.g / np.maximum(self.g + self.bias_f[:, 2], 1e-9), 0.1, 10.0)[:, None]
        return out

    def drop_vehicle(self, i: int) -> bool:
        """Fly on without vehicle i (its cable released, quadlift.control.loss): its cable's
        tension bounds become 0, so the distribution spreads u_P over the others at their
        desired directions, and its saturation no longer freezes the payload loop's gains.
        The formation keeps its slots (no re-layout), and the tension distribution balances
        forces, not moments: the payload tilts until the cables left balance it."""
        lo, hi = self.allocator.kernel_args[4:6]
        lo[i] = hi[i] = 0.0
        self._active[i] = False
        return True

    @property
    def hold_omega(self) -> float:
        """The slack-cable hold's frequency now (rad/s; link_delay may have lowered it)."""
        return self._hold_w

    @property
    def qp_fallbacks(self) -> int:
        return self.allocator.fallbacks


def _yaw(q) -> float:
    """Heading of the (w, x, y, z) quaternion ``q``."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@njit(cache=True)
def _tick(p_p, v_p, q_p, quad_p, quad_v, ref_p, ref_v, ref_a, dt, flags,
          m_p_hat, g, par_p, gains_p, bias_p, bias_prev, mode, error, s_p, force, a_f, cmd_ff, ff_mass,
          ff_tau, attach_body, nd_body, nd_body_dot, nd_body_ddot, heading, heading_tau, r_p, att_w, lvl_w,
          nd, u_local, tilt,
          tilt_state, tilt_omega, tilt_max, lvl_dot, lvl_ddot, nd_dot, nd_ddot, tilt_rot, u_bal, v_meas,
          dist_gain, dist_tau, dist_gated, d_body, row_w, ls_m, ls_rhs, weights, lo, hi, x_ls, resid,
          tension_d, residual, m_q_hat, yaw, max_tilt, max_thrust, par_f, gains_f, bias_f, targets,
          formation_error, thrust_vector, limited, active, rest_length, hold_w, lo0):
    """One ground tick of ``GroundController`` in one compiled call (the per-tick cost of
    several kernel calls and their Python glue was a third of the in-process loop). Returns
    the tension distribution's outcome code."""
    payload_ok = flags[0]
    bias_prev[:] = bias_p
    payload_force(p_p, v_p, ref_p, ref_v, ref_a, m_p_hat, g, par_p, gains_p, bias_p, mode, dt, payload_ok,
                  error, s_p, force)
    # The quadrotors accelerate with the payload the payload loop commands, not only with its
    # reference: horizontally the formation's feedforward is r_Pd'' + c (lam e' + k^ s +
    # q^ sat(s)), the payload loop's bracket (u_P / m^_P - b^; without the bias and the
    # learned feedforward mass, which correct forces, not the motion). Along a cable the
    # formation loop has no position error, so with r_Pd'' alone the vehicles were dragged
    # along by the cable tensions whenever the payload moved off its reference (gusts,
    # corrections): the payload loop then had to ask for tension spreads far beyond what the
    # 2.5 kg payload's weight can hold taut, and the cables on the other side went slack.
    a_f[2] = ref_a[2]
    for j in range(2):
        a_f[j] = ref_a[j] + cmd_ff * (force[j] / m_p_hat - bias_prev[j] - ref_a[j])
    if ff_tau > 0.0:
        adapt_feedforward_mass(ref_a, s_p, par_p, gains_p, ff_mass, m_p_hat, ff_tau, dt, mode, payload_ok,
                               force)
    c, s = formation_frame(q_p, attach_body, nd_body, nd_body_dot, nd_body_ddot, heading, heading_tau, dt,
                           force, r_p, att_w, lvl_w, nd, nd_dot, nd_ddot, lvl_dot, lvl_ddot, u_local)
    # solved in the formation-heading frame, where the desired directions never change (tensions
    # are frame-free); a tilted formation R_T Rz D is solved as D f = Rz^T R_T^T u_P (the same D).
    u = u_local
    if tilt:
        v_meas[:] = v_p
        formation_tilt(ref_a, g, force, tilt_state, tilt_omega, tilt_max, dt, lvl_w, lvl_dot, lvl_ddot,
                       nd, nd_dot, nd_ddot, tilt_rot, c, s, u_bal, v_meas, dist_gain, dist_tau,
                       flags[1] or not dist_gated)
        u = u_bal
    # The tension floor keeps the cables taut, but not above a share of what each carries: on a
    # light payload it is the load's (2 kg on 12 cables: 1.6 N each, where a 5 N floor asked 2.5x
    # the weight of every tick's solution, and the surplus, thrown to the vehicles' thrust, set
    # the formation bouncing on slack cables; docs/DEVIATIONS.md).
    nz = 0.0
    for i in range(active.shape[0]):
        if active[i]:
            nz += d_body[2, i]
    floor = min(lo0, max(FLOOR_SHARE * u[2] / nz, 0.0)) if nz > 0.0 else lo0
    for i in range(active.shape[0]):
        if active[i]:
            lo[i] = floor
    code = allocate(d_body, u, row_w, ls_m, ls_rhs, weights, lo, hi, x_ls, resid, tension_d)
    flags[1] = code != OPTIMAL
    if tilt:
        tilt_residual(u, d_body, tension_d, c, s, tilt_rot, residual)
    else:
        r = u - d_body @ tension_d
        residual[0], residual[1], residual[2] = c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]
    may_rise = ~limited
    formation_targets(p_p, v_p, a_f, r_p, att_w, lvl_w, lvl_dot, lvl_ddot, nd, nd_dot, nd_ddot, quad_p,
                      quad_v, tension_d, residual, m_q_hat, g, yaw, max_tilt, max_thrust, par_f, gains_f,
                      bias_f, mode, dt, may_rise, targets, formation_error, thrust_vector, limited,
                      rest_length, hold_w)
    # Anti-windup of the payload loop: its force reaches the payload through the tensions and,
    # for what bounded tensions cannot carry, through the residual thrust; it is saturated only
    # when the vehicles are (tilt or thrust limit).
    flags[0] = not (limited & active).any()
    return code
