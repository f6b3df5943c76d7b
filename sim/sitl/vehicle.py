"""One emulated PX4-style vehicle's firmware: modes, arming, failsafe, commands, parameters,
setpoints and telemetry scheduling. No sockets and no clock of its own.

The fleet process owns the I/O: it calls :meth:`Vehicle.handle` for each received
message (with the index of the link it came on), :meth:`Vehicle.update` once per ground
tick with the vehicle's plant state, and :meth:`Vehicle.emit_telemetry` to send what is
due. Replies go out through ``links[k].send(msg)``; any object with a ``send`` method
works (tests use lists).

The vehicle writes its onboard-loop inputs into rows of the fleet's arrays:
``targets[i]`` = (roll, pitch, yaw [rad, ENU/FLU Z-Y-X], thrust [N]), ``rate_ff[i]``
(body FLU, rad/s), ``armed[i]`` and ``att_par[i]`` (the attitude-loop gains, which are
parameters).

Rules (PX4-like, see docs/SITL.md):

* starts armed, in the air, in Hold (AUTO.LOITER) flying :class:`sim.hold.PositionHold`;
* OFFBOARD is accepted only while SET_ATTITUDE_TARGET already streams faster than 2 Hz
  (the last valid setpoint < 0.5 s old, sim time; PX4 judges it the same way);
* in OFFBOARD, no valid setpoint for COM_OF_LOSS_T s -> Hold (failsafe), with a STATUSTEXT;
* disarming in the air is denied unless forced (param2 = 21196); a disarmed vehicle's
  rotors go to minimum speed;
* a land detector (slow, under 30 % of hover thrust, for 0.35 s) says ON_GROUND in
  EXTENDED_SYS_STATE;
  armed on the ground in Hold the rotors idle; MAV_CMD_NAV_TAKEOFF (AUTO.TAKEOFF) climbs at
  MPC_TKO_SPEED to param7 (AMSL; NaN: MIS_TAKEOFF_ALT over home), then Hold; MAV_CMD_NAV_LAND
  (AUTO.LAND) descends at MPC_LAND_SPEED until the detector says landed; landed and armed
  for COM_DISARM_LAND s disarms (0: never), as PX4 does;
* bad input (NaN, non-unit quaternions, thrust outside [0, 1], NaN command params,
  unknown names) is counted in ``counters`` and never reaches the rotors.
"""

import math
import time
from collections import Counter, deque

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from quadlift.mavlink_bridge import frames, ftp, px4
from quadlift.mavlink_bridge.params import INT32, REAL32, ParamTable
from quadlift.sim.hold import PositionHold
from quadlift.sim.sitl import telemetry as tm
from quadlift.sim.sitl.failures import Failures

M = mavlink
FORCE_DISARM = 21196
GAIN_ROWS = ("LAM", "GQ", "GK", "EPS", "MU", "Q0", "K0", "QMAX", "KMAX")
AXES = "RPY"
HOLD_MODES = (px4.HOLD, px4.POSCTL_MODE)
TAKEOFF_MODE = px4.custom_mode(px4.AUTO, px4.AUTO_TAKEOFF)
LAND_MODE = px4.custom_mode(px4.AUTO, px4.AUTO_LAND)
# the land detector (PX4's multicopter one, simplified): slower than these, and asking for less
# than LAND_THRUST of the nominal hover thrust (or disarmed), for LAND_TRIGGER_S of sim time =
# landed. 0.3: a vehicle hovering alone on a slack cable asks for its true weight, which is
# 0.67 of a nominal hover that overestimates its mass by 50 % (0.7 read that as landed)
LAND_VZ, LAND_VXY, LAND_THRUST, LAND_TRIGGER_S = 0.3, 0.5, 0.3, 0.35
TAKEOFF_REACHED_M = 0.2  # AUTO.TAKEOFF hands over to Hold this close to its altitude
STREAM_MIN_HZ = 2.0
THRUST_BODY_SET = 32  # ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET (not in pymavlink 2.4.50)


ARM_THRUST_MARGIN = 1.2  # arming needs QL_MAX_THRUST >= this times the nominal hover thrust


def _f(x) -> float:
    return float(x)


class Vehicle:
    def __init__(self, index: int, mission, arrays, links, origin=(47.397742, 8.545594, 488.0),
                 log=None, unix_start_us: int | None = None):
        """``arrays``: object with ``targets``, ``rate_ff``, ``armed``, ``att_par`` (fleet rows)."""
        self.index = index
        self.sysid = index + 1
        self.compid = 1
        self.ident = px4.Identity(self.sysid)
        self.links = links
        self.origin = tuple(origin)
        self.log = log
        self.unix_start_us = int(time.time() * 1e6) if unix_start_us is None else unix_start_us
        self.arr = arrays
        self.counters: Counter = Counter()
        self.mode = px4.HOLD
        self.now_us = 0
        self.snap: tm.Snapshot | None = None
        self.home_ned = (0.0, 0.0, 0.0)
        self.home_geo = origin
        self.state = None  # (pos, vel, q, rate) ENU/FLU arrays of the last update
        self.rotor_speeds = np.zeros(4)  # rad/s, set by the fleet process each tick
        self.sp_times: deque = deque(maxlen=5)
        self.sp_attitude = None  # (roll, pitch, yaw) ENU
        self.sp_q_ned = (1.0, 0.0, 0.0, 0.0)
        self.sp_thrust = 0.0  # normalised
        self.sp_rates = np.zeros(3)
        self.sp_type_mask = 0
        self.last_sp_boot_ms = -1  # time_boot_ms of the last valid setpoint (lockstep)
        self.landed = bool(mission.initial.on_ground)  # the land detector's verdict
        if mission.initial.on_ground:  # PX4 starts on the ground, disarmed
            arrays.armed[index] = False
        self._calm_since_us = None  # since when the detector's conditions hold
        self._disarm_param = "COM_DISARM_LAND"  # which delay the auto-disarm waits
        self._takeoff_z = math.nan  # AUTO.TAKEOFF's target altitude (ENU z)
        self.hover_n = mission.nominal_vehicle()[0] * mission.gravity_m_s2
        self.params = self._make_params(mission)
        self.schedules = [tm.Schedule(self.params) for _ in links]
        self.failures = Failures(index, arrays.motor_scale, links)
        self.cable_released = False  # MAV_CMD_DO_GRIPPER released the cable's hook
        self.hold = PositionHold(mission.nominal_vehicle()[0], self.params["QL_MAX_THRUST"],
                                 self.params["QL_HOLD_KP"], self.params["QL_HOLD_KD"],
                                 self.params["QL_HOLD_KI"], math.radians(self.params["QL_HOLD_TILT"]))

    # ------------------------------------------------------------------ parameters
    def _make_params(self, mission) -> ParamTable:
        t = ParamTable()
        t.add("MAV_SYS_ID", INT32, self.sysid, 1, 250, "system id (read-only here)", readonly=True)
        t.add("MAV_TYPE", INT32, M.MAV_TYPE_QUADROTOR, doc="vehicle type", readonly=True)
        t.add("SYS_AUTOSTART", INT32, 4001, doc="airframe id (generic quadrotor x)", readonly=True)
        t.add("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "offboard loss timeout, s")
        t.add("COM_DISARM_LAND", REAL32, 2.0, 0.0, 20.0, "auto-disarm after landing, s (0: never)")
        t.add("COM_DISARM_PRFLT", REAL32, 10.0, 0.0, 60.0,
              "auto-disarm after arming on the ground without a take-off, s (0: never)")
        t.add("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 100.0, "take-off altitude over home, m")
        t.add("MPC_TKO_SPEED", REAL32, 1.5, 0.1, 5.0, "take-off climb speed, m/s")
        t.add("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 3.0, "landing descent speed, m/s")
        t.add("SYS_FAILURE_EN", INT32, 0, 0, 1, "failure injection (MAV_CMD_INJECT_FAILURE) allowed")
        t.add("QL_FAIL_MOT_EFF", REAL32, 0.5, 0.0, 1.0,
              "thrust fraction of a motor degraded by MAV_CMD_INJECT_FAILURE (FAILURE_TYPE_SLOW)")
        t.add("QL_MAX_THRUST", REAL32, mission.vehicle.max_thrust_n, 1.0, 1e5,
              "collective thrust (N) meant by SET_ATTITUDE_TARGET thrust = 1.0",
              on_set=lambda v: setattr(self.hold, "thrust_max", v))
        h = PositionHold(1.0, 1.0)
        t.add("QL_HOLD_KP", REAL32, h.kp, 0.0, 1e3, "hold position gain, 1/s^2",
              on_set=lambda v: setattr(self.hold, "kp", v))
        t.add("QL_HOLD_KD", REAL32, h.kd, 0.0, 1e3, "hold velocity gain, 1/s",
              on_set=lambda v: setattr(self.hold, "kd", v))
        t.add("QL_HOLD_KI", REAL32, h.ki, 0.0, 1e3, "hold integral gain, 1/s^3",
              on_set=lambda v: setattr(self.hold, "ki", v))
        t.add("QL_HOLD_TILT", REAL32, math.degrees(h.tilt_max), 1.0, 80.0, "hold tilt limit, deg",
              on_set=lambda v: setattr(self.hold, "tilt_max", math.radians(v)))
        par = self.arr.par[self.index]
        for r, row in enumerate(GAIN_ROWS):
            for a, ax in enumerate(AXES):
                lo = 1e-9 if row in ("LAM", "MU") else 0.0
                t.add(f"QL_ATT_{ax}_{row}", REAL32, float(par[r, a]), lo, 1e9,
                      f"onboard ASM attitude loop {row.lower()}, axis {ax}",
                      on_set=self._gain_setter(r, a))
        for name, (_mid, pname, hz) in tm.STREAMS.items():
            t.add(pname, REAL32, hz, 0.0, 1000.0, f"default rate of {name}, Hz (0 = off)")
        return t

    def _gain_setter(self, r, a):
        def set_gain(v):
            self.arr.par[self.index][r, a] = v
        return set_gain

    # ------------------------------------------------------------------ state
    @property
    def armed(self) -> bool:
        return bool(self.arr.armed[self.index])

    def set_home(self, pos_enu) -> None:
        self.home_ned = (float(pos_enu[1]), float(pos_enu[0]), -float(pos_enu[2]))
        self.home_geo = frames.ned_to_geodetic(self.home_ned, *self.origin)

    def start_hold(self, pos, q, reason: str = "") -> None:
        """Enter Hold at the current state (PositionHold captures point, heading, load)."""
        self.mode = px4.HOLD
        self.hold.engage(pos, q, float(self.arr.targets[self.index, 3]))
        if reason:
            self.statustext(M.MAV_SEVERITY_WARNING, reason)

    def update(self, now_us: int, pos, vel, q, rate, dt: float) -> None:
        """Once per ground tick: failsafe, then write the onboard-loop targets."""
        self.now_us = int(now_us)
        self.state = (pos, vel, q, rate)
        self.snap = None
        i = self.index
        if self.mode == px4.OFFBOARD_MODE:
            if not self.sp_times or (now_us - self.sp_times[-1]) > self.params["COM_OF_LOSS_T"] * 1e6:
                self.counters["offboard_loss"] += 1
                # hold where the coast ended, as PX4 does: the last setpoint's tilt carried the
                # formation on along its path's curve; flying back to where the setpoints stopped
                # reversed the vehicles and set the payload swinging (docs/SITL.md, Failsafe)
                self.start_hold(pos, q, "Failsafe: offboard lost, holding position")
                self._log(f"vehicle {self.sysid}: offboard lost -> Hold")
        if self.mode == px4.OFFBOARD_MODE:
            tgt = self.arr.targets[i]
            if self.sp_attitude is not None:
                tgt[0], tgt[1], tgt[2] = self.sp_attitude
            tgt[3] = self.sp_thrust * self.params["QL_MAX_THRUST"]
            self.arr.rate_ff[i, :] = self.sp_rates
        else:
            self.arr.targets[i, :] = self.hold.update(dt, pos, vel, self._climb(pos))
            self.arr.rate_ff[i, :] = 0.0
            if self.landed and self.mode != TAKEOFF_MODE:  # on the ground: rotors idle
                self.arr.targets[i, :] = (0.0, 0.0, self.hold.yaw, 0.0)
                self.hold.engage(pos, q, 0.0)
        self._detect_landing(vel)

    def _climb(self, pos) -> float:
        """The hold point's vertical speed in AUTO.TAKEOFF and AUTO.LAND (m/s, up), 0 otherwise;
        hands a take-off that reached its altitude over to Hold."""
        if self.mode == TAKEOFF_MODE:
            if pos[2] > self._takeoff_z - TAKEOFF_REACHED_M:
                self.hold.p_hold[2] = self._takeoff_z
                self.mode = px4.HOLD
                self._log(f"vehicle {self.sysid}: take-off done -> Hold")
                return 0.0
            return self.params["MPC_TKO_SPEED"] if self.hold.p_hold[2] < self._takeoff_z else 0.0
        if self.mode == LAND_MODE and not self.landed:
            return -self.params["MPC_LAND_SPEED"]
        return 0.0

    def _detect_landing(self, vel) -> None:
        """PX4's idea, simplified: slow and asking for little thrust (or disarmed) for a while is
        landed; a climb or a thrust near hover is not. Landed and armed long enough disarms. Not
        in OFFBOARD: there the ground station owns the thrust (a brief low-thrust command in the
        air must never read as landed, and landed would let the vehicle disarm)."""
        thrust = float(self.arr.targets[self.index, 3]) if self.armed else 0.0
        calm = (self.mode != px4.OFFBOARD_MODE and abs(vel[2]) < LAND_VZ
                and math.hypot(vel[0], vel[1]) < LAND_VXY and thrust < LAND_THRUST * self.hover_n)
        if not calm:
            self._calm_since_us = None
            if self.landed and (thrust >= LAND_THRUST * self.hover_n or abs(vel[2]) >= LAND_VZ):
                self.landed = False
                self._disarm_param = "COM_DISARM_LAND"
                self.statustext(M.MAV_SEVERITY_INFO, "Takeoff detected")
            return
        if self._calm_since_us is None:
            self._calm_since_us = self.now_us
        since = (self.now_us - self._calm_since_us) * 1e-6
        if not self.landed and since >= LAND_TRIGGER_S:
            self.landed = True
            self.statustext(M.MAV_SEVERITY_INFO, "Landing detected")
            if self.mode == LAND_MODE:
                self.mode = px4.HOLD
        delay = self.params[self._disarm_param]
        if self.landed and self.armed and delay > 0.0 and since >= LAND_TRIGGER_S + delay:
            self.arr.armed[self.index] = False
            self.statustext(M.MAV_SEVERITY_INFO, "Disarmed by landing")
            self._log(f"vehicle {self.sysid}: landed, disarmed")

    def landed_state(self) -> int:
        """MAV_LANDED_STATE for EXTENDED_SYS_STATE, from the land detector and the mode."""
        if self.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.mode == TAKEOFF_MODE:
            return M.MAV_LANDED_STATE_TAKEOFF
        if self.mode == LAND_MODE:
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def snapshot(self) -> tm.Snapshot:
        if self.snap is None:
            pos, vel, q, rate = self.state
            self.snap = tm.Snapshot(self.now_us, pos, vel, q, rate, self.origin)
        return self.snap

    def bad_total(self) -> int:
        c = self.counters
        return sum(c[k] for k in ("bad_setpoint", "bad_command", "bad_param", "bad_message"))

    # ------------------------------------------------------------------ messages built here
    def heartbeat_msg(self):
        base = px4.CUSTOM_MODE_ENABLED | (px4.SAFETY_ARMED if self.armed else 0)
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           self.mode, status, 3)

    def home_msg(self, s):
        lat, lon, alt = self.home_geo
        return M.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), *self.home_ned,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, s.t_us)

    def attitude_target_msg(self, s):
        i = self.index
        tgt = self.arr.targets[i]
        if self.mode == px4.OFFBOARD_MODE and self.sp_attitude is not None:
            q = self.sp_q_ned
        else:
            q = frames.quat_enu_flu_to_ned_frd(frames.euler_to_quat(tgt[0], tgt[1], tgt[2]))
        rff = self.arr.rate_ff[i]
        thr = float(tgt[3]) / self.params["QL_MAX_THRUST"]
        return M.MAVLink_attitude_target_message(s.boot_ms, 0, [float(c) for c in q],
                                                 float(rff[0]), -float(rff[1]), -float(rff[2]), thr)

    def autopilot_version_msg(self):
        return M.MAVLink_autopilot_version_message(
            px4.CAPABILITIES, px4.FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209,
            0x5155, self.ident.uid, [0] * 18)

    def statustext(self, severity: int, text: str) -> None:
        self.send_all(M.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    # ------------------------------------------------------------------ output
    def send_all(self, msg) -> None:
        for link in self.links:
            link.send(msg)

    def emit_telemetry(self, now_us: int | None = None, links=None) -> int:
        """Send every stream due at ``now_us`` on the links (indices; default all); returns the count."""
        now = self.now_us if now_us is None else now_us
        sent = 0
        for k in range(len(self.links)) if links is None else links:
            link, sched = self.links[k], self.schedules[k]
            names = sched.due(now)
            if not names:
                continue
            link.begin_batch()  # one datagram per link and tick
            for name, s in self.failures.telemetry(names, self.snapshot()):
                link.send(tm.build(name, self, s))
                sent += 1
            link.end_batch()
        return sent

    def _log(self, text: str) -> None:
        if self.log is not None:
            self.log.info(text)

    # ------------------------------------------------------------------ input
    def _for_me(self, sysid, compid=0) -> bool:
        return sysid in (0, self.sysid) and compid in (0, self.compid)

    def handle(self, msg, link: int = 0) -> None:
        """Act on one received message; never raises (bad input is counted and dropped)."""
        try:
            self._dispatch(msg, link)
        except Exception as e:  # noqa: BLE001  one bad packet must not kill the flight
            self.counters["bad_message"] += 1
            self._log(f"vehicle {self.sysid}: dropped {msg.get_type()}: {type(e).__name__}: {e}")

    def _dispatch(self, msg, link: int) -> None:
        t = msg.get_type()
        h = self._handlers.get(t)
        if h is None:
            self.counters["ignored"] += 1
            return
        h(self, msg, link)

    def _reply(self, link: int, msg) -> None:
        self.links[link].send(msg)

    # ---- setpoints
    def _on_set_attitude_target(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        mask = int(msg.type_mask)
        w, x, y, z = (_f(c) for c in msg.q)
        rates = (_f(msg.body_roll_rate), _f(msg.body_pitch_rate), _f(msg.body_yaw_rate))
        thrust = _f(msg.thrust)
        if mask & THRUST_BODY_SET and hasattr(msg, "thrust_body"):  # newer dialects only
            thrust = -_f(msg.thrust_body[2])
        use_att = not (mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
        use_thr = not (mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
        # NaN and inf fail every comparison below: one test covers "finite" and "in range"
        nq = math.sqrt(w * w + x * x + y * y + z * z)
        if use_att and not (abs(nq - 1.0) < 1e-2):
            self.counters["bad_setpoint"] += 1
            return
        if use_thr and not (0.0 <= thrust <= 1.0):
            self.counters["bad_setpoint"] += 1
            return
        if not (abs(rates[0]) < 50.0 and abs(rates[1]) < 50.0 and abs(rates[2]) < 50.0):
            self.counters["bad_setpoint"] += 1
            return
        if use_att:
            qn = (w / nq, x / nq, y / nq, z / nq)
            self.sp_q_ned = qn
            self.sp_attitude = frames.euler_ned_to_enu(*frames.quat_to_euler(qn))
        if use_thr:
            self.sp_thrust = thrust
        r = self.sp_rates
        r[0] = 0.0 if mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE else rates[0]
        r[1] = 0.0 if mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE else -rates[1]
        r[2] = 0.0 if mask & M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE else -rates[2]
        self.sp_type_mask = mask
        self.sp_times.append(self.now_us)
        self.last_sp_boot_ms = int(msg.time_boot_ms)
        self.counters["setpoints"] += 1

    def stream_ok(self) -> bool:
        """Is a setpoint stream of > 2 Hz running? Judged like PX4: by the age of the last valid
        setpoint alone (< 0.5 s). A count of earlier setpoints is not required: MAVSDK's
        ``set_attitude(); start()`` sends one setpoint and the mode request right after it."""
        ts = self.sp_times
        if not ts or self.sp_attitude is None:
            return False
        return self.now_us - ts[-1] < 1e6 / STREAM_MIN_HZ

    # ---- modes
    def set_mode(self, main: int, sub: int) -> int:
        """Switch flight mode; returns a MAV_RESULT."""
        want = px4.custom_mode(main, sub if main == px4.AUTO else 0)
        if want == self.mode:
            return M.MAV_RESULT_ACCEPTED
        if want == px4.OFFBOARD_MODE:
            if not self.stream_ok():
                self.counters["offboard_refused"] += 1
                self.statustext(M.MAV_SEVERITY_CRITICAL,
                                "Switching to Offboard is currently not available")
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            self.mode = want
            self._log(f"vehicle {self.sysid}: -> OFFBOARD")
            return M.MAV_RESULT_ACCEPTED
        if want in (TAKEOFF_MODE, LAND_MODE):
            return self._takeoff(math.nan) if want == TAKEOFF_MODE else self._land()
        if want in HOLD_MODES:
            was_hold = self.mode in HOLD_MODES
            if not was_hold and self.state is not None:
                self.start_hold(self.state[0], self.state[2])
            self.mode = want
            self._log(f"vehicle {self.sysid}: -> {px4.mode_name(want)}")
            return M.MAV_RESULT_ACCEPTED
        self.counters["mode_denied"] += 1
        return M.MAV_RESULT_DENIED

    def _on_set_mode(self, msg, link):
        if msg.target_system != self.sysid:
            self.counters["other_system"] += 1
            return
        if not (int(msg.base_mode) & px4.CUSTOM_MODE_ENABLED):
            self.counters["mode_denied"] += 1
            return
        main, sub = px4.split_custom_mode(msg.custom_mode)
        self.set_mode(main, sub)

    # ---- commands
    def _on_command(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        cmd = int(msg.command)
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_LONG":
            p += [msg.param5, msg.param6, msg.param7]
        else:
            p += [float(msg.x), float(msg.y), float(msg.z)]
        follow = []
        self._cur_link = link
        try:
            result = self._command(cmd, [float(v) for v in p], follow)
        except (ValueError, OverflowError, TypeError):
            self.counters["bad_command"] += 1
            result, follow = M.MAV_RESULT_DENIED, []
        self.counters["commands"] += 1
        self._reply(link, M.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()))
        for m in follow:
            self._reply(link, m)

    def _command(self, cmd: int, p: list, follow: list) -> int:
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            m = self._message_by_id(_int(p[0]))
            if m is None:
                return M.MAV_RESULT_UNSUPPORTED
            follow.append(m)
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            follow.append(self.autopilot_version_msg())
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = tm.ID_TO_STREAM.get(_int(p[0]))
            if name is None:
                return M.MAV_RESULT_UNSUPPORTED
            iv = p[1]
            if not math.isfinite(iv):
                raise ValueError("interval is not finite")
            sched = self.schedules[self._cur_link]
            sched.set_interval(name, None if iv == 0 else (0 if iv < 0 else int(iv)))
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = _int(p[0])
            name = tm.ID_TO_STREAM.get(mid)
            if name is None:
                return M.MAV_RESULT_UNSUPPORTED
            iv = self.schedules[self._cur_link].interval_us(name)
            follow.append(M.MAVLink_message_interval_message(mid, iv if iv > 0 else -1))
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0], p[1])
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(p[6])
        if cmd == M.MAV_CMD_NAV_LAND:
            return self._land()
        if cmd == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(p)
        if cmd == M.MAV_CMD_DO_GRIPPER:
            return self._gripper(p)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            base = _int(p[0])
            if not base & px4.CUSTOM_MODE_ENABLED:
                return M.MAV_RESULT_DENIED
            return self.set_mode(_int(p[1]), _int(p[2]))
        self.counters["unsupported_command"] += 1
        return M.MAV_RESULT_UNSUPPORTED

    def _gripper(self, p) -> int:
        """MAV_CMD_DO_GRIPPER on the cable's hook (instance 1 or 0 = all): release lets the
        cable go (the fleet process cuts it in the plant); a released hook cannot grab again
        in flight."""
        if _int(p[0]) not in (0, 1):
            return M.MAV_RESULT_DENIED
        action = _int(p[1])
        if action == M.GRIPPER_ACTION_RELEASE:
            if not self.cable_released:
                self.cable_released = True
                self.statustext(M.MAV_SEVERITY_WARNING, "Gripper released: cable let go")
            return M.MAV_RESULT_ACCEPTED
        if action == M.GRIPPER_ACTION_GRAB:
            return M.MAV_RESULT_ACCEPTED if not self.cable_released else M.MAV_RESULT_DENIED
        return M.MAV_RESULT_DENIED

    def _inject_failure(self, p) -> int:
        """MAV_CMD_INJECT_FAILURE (sim/sitl/failures.py); refused unless SYS_FAILURE_EN = 1, as PX4."""
        if int(self.params["SYS_FAILURE_EN"]) != 1:
            self.counters["failure_refused"] += 1
            self.statustext(M.MAV_SEVERITY_WARNING, "Failure injection disabled (SYS_FAILURE_EN)")
            return M.MAV_RESULT_DENIED
        snap = self.snapshot() if self.state is not None else None
        result, text = self.failures.inject(_int(p[0]), _int(p[1]), _int(p[2]), self.now_us,
                                            self.params["QL_FAIL_MOT_EFF"], snap)
        if text:
            self.statustext(M.MAV_SEVERITY_CRITICAL, text)
            self._log(f"vehicle {self.sysid}: {text}")
        return result

    def _takeoff(self, alt_amsl: float) -> int:
        """AUTO.TAKEOFF to ``alt_amsl`` (m above mean sea level, as PX4 takes param7; NaN:
        MIS_TAKEOFF_ALT over home). Needs the vehicle armed, as PX4 does."""
        if not self.armed or self.state is None:
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        home_z = -self.home_ned[2]
        z = (home_z + self.params["MIS_TAKEOFF_ALT"] if math.isnan(alt_amsl)
             else alt_amsl - self.origin[2])
        if not math.isfinite(z):
            raise ValueError("take-off altitude is not finite")
        pos, _, q, _ = self.state
        if z <= pos[2]:
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Takeoff denied: altitude below the vehicle")
            return M.MAV_RESULT_DENIED
        self.hold.engage(pos, q, float(self.arr.targets[self.index, 3]))
        self.hold.f0 = np.array([0.0, 0.0, self.hover_n])  # from the ground: its weight, not idle
        self._takeoff_z = z
        self.mode = TAKEOFF_MODE
        self.statustext(M.MAV_SEVERITY_INFO, f"Takeoff to {z - home_z:.1f} m above home")
        self._log(f"vehicle {self.sysid}: -> AUTO.TAKEOFF to z = {z:.2f} m")
        return M.MAV_RESULT_ACCEPTED

    def _land(self) -> int:
        """AUTO.LAND: descend at MPC_LAND_SPEED where it is until the land detector says landed."""
        if not self.armed or self.state is None:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        if self.mode != LAND_MODE:
            if self.mode not in HOLD_MODES + (TAKEOFF_MODE,):
                self.start_hold(self.state[0], self.state[2])
            self.mode = LAND_MODE
            self.statustext(M.MAV_SEVERITY_INFO, "Landing at current position")
            self._log(f"vehicle {self.sysid}: -> AUTO.LAND")
        return M.MAV_RESULT_ACCEPTED

    def _arm(self, p1: float, p2: float) -> int:
        if p1 == 1.0:
            if not self.armed and self.params["QL_MAX_THRUST"] < ARM_THRUST_MARGIN * self.hover_n:
                # a preflight check, as PX4 has its own: a vehicle that could not hover on its
                # thrust must not take off (and a test can make one vehicle fail to arm)
                self.counters["arm_denied"] += 1
                self.statustext(M.MAV_SEVERITY_CRITICAL, "Arming denied: QL_MAX_THRUST below hover")
                return M.MAV_RESULT_DENIED
            if not self.armed:
                self.arr.armed[self.index] = True
                if self.landed:  # armed on the ground: COM_DISARM_PRFLT to take off, from now
                    self._calm_since_us = self.now_us - int(LAND_TRIGGER_S * 1e6)
                    self._disarm_param = "COM_DISARM_PRFLT"
                if self.state is not None:
                    self.hold.engage(self.state[0], self.state[2], 0.0)
                    self.mode = px4.HOLD if self.mode not in HOLD_MODES else self.mode
                self._log(f"vehicle {self.sysid}: armed")
            return M.MAV_RESULT_ACCEPTED
        if p1 == 0.0:
            if not self.armed:
                return M.MAV_RESULT_ACCEPTED
            if _int(p2) != FORCE_DISARM and not self.landed:
                self.statustext(M.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                return M.MAV_RESULT_DENIED
            self.arr.armed[self.index] = False
            self._log(f"vehicle {self.sysid}: " + ("disarmed on the ground" if self.landed
                                                   else "force-disarmed in the air"))
            return M.MAV_RESULT_ACCEPTED
        raise ValueError(f"arm param1 {p1}")

    def _message_by_id(self, mid: int):
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version_msg()
        name = tm.ID_TO_STREAM.get(mid)
        if name is None or self.state is None:
            return None
        return tm.build(name, self, self.snapshot())

    # ---- parameters
    def _param_msg(self, p, index):
        return M.MAVLink_param_value_message(p.name.encode(), self.params.wire_value(p), p.ptype,
                                             len(self.params), index)

    def _on_param_request_list(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        for k, p in enumerate(self.params):
            self._reply(link, self._param_msg(p, k))

    def _on_param_request_read(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        idx = int(msg.param_index)
        if idx >= 0:
            p = self.params.at(idx)
        else:
            p = self.params.get(_name(msg.param_id))
            idx = self.params.index(p.name) if p is not None else -1
        if p is None:
            self.counters["bad_param"] += 1
            return
        self._reply(link, self._param_msg(p, idx))

    def _on_param_set(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        name = _name(msg.param_id)
        p = self.params.get(name)
        if p is None:
            self.counters["bad_param"] += 1
            return
        if not self.params.set(name, float(msg.param_value), int(msg.param_type)):
            self.counters["bad_param"] += 1
        else:
            self._log(f"vehicle {self.sysid}: {name} = {p.value:g}")
        m = self._param_msg(p, self.params.index(name))
        self.send_all(m)

    # ---- missions, FTP, timesync
    def _on_mission_request_list(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        self._reply(link, M.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, int(getattr(msg, "mission_type", 0))))

    def _on_mission_other(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        mt = int(getattr(msg, "mission_type", 0))
        result = (M.MAV_MISSION_ACCEPTED if msg.get_type() == "MISSION_CLEAR_ALL"
                  else M.MAV_MISSION_UNSUPPORTED)
        self._reply(link, M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        result, mt))

    def _on_ftp(self, msg, link):
        if not self._for_me(msg.target_system, msg.target_component):
            self.counters["other_system"] += 1
            return
        answer = ftp.reply(msg)
        self.counters["ftp_nak"] += answer.payload[3] == ftp.NAK
        self._reply(link, answer)

    def _on_timesync(self, msg, link):
        if int(msg.tc1) == 0:
            self._reply(link, M.MAVLink_timesync_message(self.now_us * 1000, int(msg.ts1)))

    def _on_heartbeat(self, msg, link):
        # a ground station's, or another system's (a vehicle's, a companion's): not a GCS
        self.counters["gcs_heartbeats" if msg.type == M.MAV_TYPE_GCS else "other_heartbeats"] += 1

    _handlers = {
        "SET_ATTITUDE_TARGET": _on_set_attitude_target,
        "SET_MODE": _on_set_mode,
        "COMMAND_LONG": _on_command,
        "COMMAND_INT": _on_command,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_COUNT": _on_mission_other,
        "MISSION_CLEAR_ALL": _on_mission_other,
        "FILE_TRANSFER_PROTOCOL": _on_ftp,
        "TIMESYNC": _on_timesync,
        "HEARTBEAT": _on_heartbeat,
    }


def _int(v: float) -> int:
    if not math.isfinite(v):
        raise ValueError(f"not a finite number: {v}")
    return int(v)


def _name(pid) -> str:
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", errors="replace")
    return str(pid).rstrip("\x00")
