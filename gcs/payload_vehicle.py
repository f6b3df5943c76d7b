"""The payload as one more MAVLink system: what QGroundControl, MAVProxy and MAVSDK see of it.

The ground station speaks for the formation on the GCS port (where QGroundControl listens,
14550) as system ``sysid`` (100 by default), component 1, beside the four vehicles' own
identities. It says it is a PX4 (autopilot 12) multirotor (type 2): QGroundControl then
uses its PX4 plugin for it (PX4's mode names, its multirotor mission items), MAVSDK and
MAVProxy treat it as a PX4 vehicle. What it sends: HEARTBEAT (1 Hz; custom_mode in PX4's
layout from the operation's phase: ``PHASES``), SYS_STATUS, EXTENDED_SYS_STATE (landed
state), HOME_POSITION and MISSION_CURRENT (1 Hz), GLOBAL_POSITION_INT, LOCAL_POSITION_NED
and ATTITUDE of the payload (5 Hz, from the Zenoh stream; geodetic about the mission's
``[origin]``), STATUSTEXT (in MAVLink 2 chunks when long), and MISSION_ITEM_REACHED as the
payload passes each item. It answers the mission protocol (mavlink_bridge.mission_protocol;
items checked by quadlift.route), parameters (a small table: speeds, the formation's cable
angles, the safety envelope, go-to limits; cross-checked), AUTOPILOT_VERSION, HOME_POSITION
on request, and the operator's orders: MAV_CMD_MISSION_START or a switch to AUTO.MISSION to
start an uploaded mission (what QGroundControl's "Start Mission" and MAVSDK's
``start_mission`` send); in flight Hold, Mission, go-to (DO_REPOSITION,
SET_POSITION_TARGET_GLOBAL_INT), Return (AUTO.RTL, NAV_RETURN_TO_LAUNCH) and Land, which it
checks and queues in ``requests`` for the station (docs/QGC.md). Other commands get
MAV_RESULT_UNSUPPORTED. Arming is the fleet's: the payload shows armed while the vehicles
are, and MAV_CMD_COMPONENT_ARM_DISARM to it is refused (the station arms the vehicles
itself when the mission starts).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import frames, ftp, px4
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.mavlink_bridge.mission_protocol import MissionItem, MissionServer
from quadlift.mavlink_bridge.params import REAL32, ParamTable

from quadlift.control.operation import DETOUR_PHASES, FLOWN_PHASES
from quadlift.mission import cable_direction, parse_mission
from quadlift.plan import (
    DEFAULT_ACCEL_M_S2,
    DEFAULT_SPEED_M_S,
    PlanError,
    apply_route,
    compile_items,
    formation_accel_limit,
    item_fields,
    launch_point,
    mission_route,
    plan_items,
)
from quadlift.route import DO_CHANGE_SPEED, NAMES, NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, route_items

SYSID = 100  # ours: clear of the vehicles (1..32), QGroundControl (255) and this station (245)
TELEMETRY_HZ = 5.0
MISSION_MODE = px4.custom_mode(px4.AUTO, px4.AUTO_MISSION)
LAND_MODE = px4.custom_mode(px4.AUTO, px4.AUTO_LAND)
RTL_MODE = px4.custom_mode(px4.AUTO, px4.AUTO_RTL)
MODES = {"idle": px4.HOLD, "takeoff": px4.custom_mode(px4.AUTO, px4.AUTO_TAKEOFF),
         "mission": MISSION_MODE, "land": LAND_MODE, "rtl": RTL_MODE}
FLYING = FLOWN_PHASES + DETOUR_PHASES  # the phases the payload flies a path in: the orders apply
CABLE_MARGIN_DEG = 10.0  # QL_ENV_CABLE stays this far above the formation's steepest cable
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)  # (flat ground)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) + RELATIVE_FRAMES
POSITION_IGNORED = 0b111  # SET_POSITION_TARGET_*'s type_mask bits for x, y, z
UNSET_INT = 2**31 - 1  # COMMAND_INT's x / y "not set" (MAVLink: INT32_MAX)
STATION_PARAMS = ("QL_CABLE_ANG", "QL_ENV_ERR", "QL_ENV_CABLE")  # the station applies these at once
#: the operation's phases as the payload vehicle's mode and landed state
PHASES = {"takeoff": ("takeoff", M.MAV_LANDED_STATE_ON_GROUND),
          "pickup": ("takeoff", M.MAV_LANDED_STATE_TAKEOFF),
          "climb": ("takeoff", M.MAV_LANDED_STATE_TAKEOFF),
          "route": ("mission", M.MAV_LANDED_STATE_IN_AIR),
          "transfer": ("mission", M.MAV_LANDED_STATE_IN_AIR),
          "goto": ("idle", M.MAV_LANDED_STATE_IN_AIR),
          "return": ("rtl", M.MAV_LANDED_STATE_IN_AIR),
          "rejoin": ("mission", M.MAV_LANDED_STATE_IN_AIR),
          "setdown": ("land", M.MAV_LANDED_STATE_LANDING),
          "slacken": ("land", M.MAV_LANDED_STATE_ON_GROUND),
          "land": ("land", M.MAV_LANDED_STATE_ON_GROUND),
          "done": ("idle", M.MAV_LANDED_STATE_ON_GROUND)}


def route_mission_items(mission, accel: float = DEFAULT_ACCEL_M_S2) -> list[MissionItem]:
    """The items of the route a mission file flies (an operation on a waypoints reference), as
    ``quadlift plan export`` writes them; none for any other mission (the paper's figure-eight
    is no list of waypoints) or a route that accelerates beyond ``accel``."""
    try:
        route = mission_route(mission)
        launch = launch_point(mission)
        op = mission.operation
        items = route_items(route, launch, op.liftoff_height_m, op.setdown_height_m, accel)
    except ValueError:  # (PlanError too)
        return []
    o = mission.origin
    home_z = mission.ground.altitude_m
    origin = (o.lat_deg, o.lon_deg, o.alt_m)
    return [MissionItem.from_fields(*item_fields(it, origin, home_z)) for it in items]


def flown_route(mission, route):
    """``mission`` flying ``route`` (an uploaded mission) instead of its own reference."""
    o = mission.origin
    launch = launch_point(mission)
    data = apply_route(mission, route, (o.lat_deg, o.lon_deg, o.alt_m), launch, mission.ground.altitude_m,
                       mission.name, f"{mission.description}; flying a mission uploaded over MAVLink")
    return parse_mission(data, f"{mission.source} (uploaded mission)")


def segment_distance(point, a, b) -> float:
    """The distance from ``point`` to the segment a-b (b alone when a is None): an item is
    reached if the payload passed within its radius between two updates (10 ms of wall time
    apart, up to ~10 cm of flight at a lockstep's pace), not only at one."""
    point, b = np.asarray(point, float), np.asarray(b, float)
    if a is None:
        return float(np.linalg.norm(point - b))
    ab = b - a
    length2 = float(ab @ ab)
    k = 0.0 if length2 == 0.0 else min(max(float((point - a) @ ab) / length2, 0.0), 1.0)
    return float(np.linalg.norm(point - (a + k * ab)))


class PayloadVehicle:
    """``serve(now)`` reads and answers; ``update(...)`` gives it the payload's state and the
    operation's phase (None before the fleet is engaged). ``start_asked`` is set by a mission
    start with a mission uploaded, ``route`` is then that mission compiled; from then on, and
    once the fleet is engaged on the file's mission, uploads and clears are denied (the flying
    route does not change under the station)."""

    def __init__(self, mission, bind: str, local_port: int, gcs_host: str, gcs_port: int,
                 sysid: int = SYSID, on_frame=None, uid: int = 0):
        self.mission, self.sysid, self.uid = mission, sysid, uid
        self.link = UdpLink(bind, local_port, gcs_host, gcs_port, sysid, 1, name="payload",
                            on_frame=on_frame)
        o = mission.origin
        self.origin = (o.lat_deg, o.lon_deg, o.alt_m)
        self.launch = tuple(float(v) for v in mission.initial.payload_position_m)
        self.home_z = mission.ground.altitude_m if mission.ground.enabled else self.launch[2]
        f, sf = mission.formation, mission.safety
        self._angles = np.array([f.desired_roll_rad, f.desired_pitch_rad], float)
        self.angle0_deg = math.degrees(float(np.abs(self._angles).max()))  # QL_CABLE_ANG's default
        a0 = self.angle0_deg
        self.params = p = ParamTable()
        p.add("QL_RT_SPEED", REAL32, DEFAULT_SPEED_M_S, 0.05, 5.0,
              "the payload's speed (m/s): uploaded routes until a DO_CHANGE_SPEED, as they start; "
              "go-to and return legs, as ordered")
        p.add("QL_RT_ACCEL", REAL32, DEFAULT_ACCEL_M_S2, 0.01, 2.0,
              "the payload's acceleration limit on every such leg (m/s^2); at most the formation's "
              "quasi-static limit at QL_CABLE_ANG")
        p.add("NAV_ACC_RAD", REAL32, 0.5, 0.05, 10.0, "acceptance radius of items that give none (m)")
        p.add("GF_MAX_HOR_DIST", REAL32, 500.0, 1.0, 10000.0,
              "a go-to farther than this from home is refused (m)")
        p.add("GF_MAX_VER_DIST", REAL32, 120.0, 1.0, 1000.0,
              "a go-to higher than this above home is refused (m)")
        p.add("QL_CABLE_ANG", REAL32, a0, min(15.0, a0), max(35.0, a0),
              "the formation's cable angles (deg): the mission's largest roll / pitch; setting it "
              "scales them all, reached at 2 deg/s (read-only for a formation of vertical cables)",
              readonly=a0 < 1e-6)
        p.add("QL_ENV_ERR", REAL32, sf.payload_error_m, 0.1, 10.0,
              "safety envelope: the payload's largest distance from its path (m)")
        p.add("QL_ENV_CABLE", REAL32, sf.max_cable_angle_deg, 20.0, 89.0,
              "safety envelope: the largest cable angle from the vertical (deg); at least 10 deg "
              "over the formation's steepest cable")
        self.missions = MissionServer(self._check, lambda c: c in NAMES)
        self.route = None
        self.start_asked = False
        self.state = None  # (t_s, position ENU, velocity ENU, quaternion wxyz)
        self.phase, self.armed = None, False
        self.held = False  # an operator's Hold is on (the station eases the path to a stop)
        self.returning = False  # an operator's return to launch is under way (the mode shows RTL)
        self._goal = None  # ENU of the last go-to ordered
        self._target = None  # the last SET_POSITION_TARGET_GLOBAL_INT's position (a stream repeats it)
        # for the station to carry out, in order (GroundStation._operate): ("hold",),
        # ("resume", speed, accel), ("goto", goal ENU, speed, accel), ("rtl", speed, accel),
        # ("land",), ("set", parameter name, value)
        self.requests: list[tuple] = []
        self.counters = {"commands": 0, "unsupported": 0, "other_system": 0, "bad_input": 0}
        self._next_hb = self._next_tm = -math.inf
        self._reached = -1  # the last item reported reached
        self._text_id = 0  # the last chunked STATUSTEXT's id
        self._came_from = None  # the payload's position at the update before (items passed between)
        self._where: list = []  # each item's position (ENU) or None

    # ---- the mission's items, in the ENU frame
    def _enu_items(self, items: list[MissionItem]):
        raw = [(it.command, it.frame, it.plan_params()) for it in items]
        return plan_items(raw, self.origin, self.home_z, "mission")

    def _check(self, items: list[MissionItem]) -> tuple[int, str]:
        try:
            self._compile(items)
        except PlanError as e:
            return M.MAV_MISSION_INVALID, str(e).removeprefix("mission: ")
        return M.MAV_MISSION_ACCEPTED, ""

    def _compile(self, items):
        p = self.params
        return compile_items(self._enu_items(items), self.launch, self.mission.operation,
                             p["QL_RT_SPEED"], p["QL_RT_ACCEL"], "mission")

    def load(self, items: list[MissionItem]) -> None:
        """The mission the station flies from its file, so a ground station can download it."""
        self.missions.items = list(items)
        self._where = [it.position for it in self._enu_items(items)]

    # ---- I/O
    def serve(self, now: float) -> None:
        for msg in self.link.receive():
            if msg.get_type() == "BAD_DATA":
                continue
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.sysid):
                self.counters["other_system"] += 1
                continue
            try:
                self._handle(msg, now)
            except (ValueError, OverflowError, TypeError):  # NaN or out-of-range fields: refused, counted
                self.counters["bad_input"] += 1
        for out in self.missions.service(now):
            self.link.send(out)
        if self.missions.changed:
            self.missions.changed = False
            self._where = [it.position for it in self._enu_items(self.missions.items)]
            self._reached = -1
        for text in self.missions.said:
            self.statustext(text, M.MAV_SEVERITY_INFO)
        self.missions.said.clear()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self._slow()
        if now >= self._next_tm and self.state is not None:
            self._next_tm = now + 1.0 / TELEMETRY_HZ
            self._fast()

    def update(self, t_s: float, position, velocity, quaternion, phase: str | None, armed: bool) -> None:
        if self.state is not None:
            self._came_from = self.state[1]
        self.state = (t_s, np.asarray(position, float), np.asarray(velocity, float), quaternion)
        if phase != self.phase and phase is not None:
            self.statustext(f"Payload: {phase}", M.MAV_SEVERITY_INFO)
        self.phase, self.armed = phase, armed
        self._watch_items()

    def statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT; a text longer than its 50 bytes goes in chunks (MAVLink 2's id and
        chunk_seq, which QGroundControl joins; the last one shorter, or empty)."""
        data = text.encode()[:50 * 20]
        if len(data) <= 50:
            self.link.send(M.MAVLink_statustext_message(severity, data, 0, 0))
            return
        self._text_id = self._text_id % 0xFFFF + 1
        chunks = [data[k:k + 50] for k in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, chunk in enumerate(chunks):
            self.link.send(M.MAVLink_statustext_message(severity, chunk, self._text_id, k))

    def _mode(self) -> tuple[int, int]:
        if self.held and self.phase in FLYING:
            return MODES["idle"], M.MAV_LANDED_STATE_IN_AIR
        if self.phase is None:  # before the fleet is engaged
            grounded = self.mission.initial.on_ground
            return MODES["idle"], M.MAV_LANDED_STATE_ON_GROUND if grounded else M.MAV_LANDED_STATE_IN_AIR
        name, landed = PHASES[self.phase]
        if self.returning and self.phase != "done":  # RTL shows through the set-down, as PX4's
            name = "rtl"
        return MODES[name], landed

    def _slow(self) -> None:
        mode, landed = self._mode()
        base = px4.CUSTOM_MODE_ENABLED | (px4.SAFETY_ARMED if self.armed else 0)
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        link = self.link
        link.begin_batch()
        link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, mode,
                                              status, 3))
        sensors = (M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | M.MAV_SYS_STATUS_SENSOR_3D_GYRO)
        link.send(M.MAVLink_sys_status_message(sensors, sensors, sensors, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0))
        link.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed))
        link.send(self._home())
        link.send(self.missions.current_msg())
        link.end_batch()

    def _home(self):
        lat, lon, alt = frames.ned_to_geodetic((self.launch[1], self.launch[0], -self.home_z), *self.origin)
        return M.MAVLink_home_position_message(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                               int(round(alt * 1e3)),
                                               self.launch[1], self.launch[0], -self.home_z, [1.0, 0, 0, 0],
                                               0, 0, 0)

    def _fast(self) -> None:
        t, p, v, q = self.state
        ned, vned = frames.enu_to_ned(p), frames.enu_to_ned(v)
        lat, lon, alt = frames.ned_to_geodetic(ned, *self.origin)
        roll, pitch, yaw = frames.quat_to_euler(frames.quat_enu_flu_to_ned_frd(q))
        ms = int(t * 1e3) & 0xFFFFFFFF
        link = self.link
        link.begin_batch()
        link.send(M.MAVLink_global_position_int_message(
            ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3)),
            int(round((p[2] - self.home_z) * 1e3)), *(int(round(c * 100)) for c in vned),
            int(round(math.degrees(yaw) % 360 * 100))))
        link.send(M.MAVLink_local_position_ned_message(ms, *ned, *vned))
        link.send(M.MAVLink_attitude_message(ms, roll, pitch, yaw, 0.0, 0.0, 0.0))
        link.end_batch()

    # ---- items reached
    def _watch_items(self) -> None:
        """MISSION_CURRENT follows the payload along the flown route; MISSION_ITEM_REACHED once
        it is within an item's acceptance radius (a take-off at the end of the climb, a set-down
        once the payload is down); DO_CHANGE_SPEED is passed as it becomes current."""
        items = self.missions.items
        if not items or self.phase is None or self.state is None:
            return
        ms = self.missions
        while ms.current < len(items):
            k = ms.current
            it = items[k]
            if not self._is_reached(k, it):
                return
            if it.command != DO_CHANGE_SPEED:
                self.link.send(M.MAVLink_mission_item_reached_message(k))
                self._reached = k
            if k + 1 < len(items):
                ms.current = k + 1
                self.link.send(ms.current_msg())
            else:
                return

    def _is_reached(self, k: int, it: MissionItem) -> bool:
        if k <= self._reached:
            return False
        if it.command == DO_CHANGE_SPEED:
            return True
        if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return self.phase in ("slacken", "land", "done")
        if it.command == NAV_TAKEOFF:
            return self.phase not in ("takeoff", "pickup", "climb")
        if self.phase not in ("route", "transfer"):
            return False
        pos = self._where[k]
        if pos is None:
            return True
        radius = it.params[1] if it.params[1] > 0.0 else self.params["NAV_ACC_RAD"]
        return segment_distance(pos, self._came_from, self.state[1]) <= radius

    # ---- commands
    def _handle(self, msg, now: float) -> None:
        t = msg.get_type()
        if t in ("MISSION_COUNT", "MISSION_CLEAR_ALL") and (self.start_asked or self.phase is not None):
            self.statustext("Mission change denied: a mission is flying", M.MAV_SEVERITY_WARNING)
            self.link.send(M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                         M.MAV_MISSION_DENIED,
                                                         getattr(msg, "mission_type", 0)))
        elif t.startswith("MISSION_"):
            for out in self.missions.handle(msg, now):
                self.link.send(out)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg)
        elif t == "SET_MODE":  # (no ack: the heartbeat shows the result)
            self._set_mode(int(msg.custom_mode))
        elif t == "FILE_TRANSFER_PROTOCOL":  # no files: MAVProxy falls back to the parameter protocol
            self.link.send(ftp.reply(msg))
        elif t == "PARAM_REQUEST_LIST":
            for k, p in enumerate(self.params):
                self._param(p, k)
        elif t == "PARAM_REQUEST_READ":
            p = self.params.at(msg.param_index) if msg.param_index >= 0 else self.params.get(msg.param_id)
            if p is not None:
                self._param(p, self.params.index(p.name))
        elif t == "PARAM_SET":
            p = self.params.get(msg.param_id)
            if p is not None:
                self._param_set(p, float(msg.param_value), int(msg.param_type))
                self._param(p, self.params.index(p.name))
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":  # (no ack: the heartbeat's mode shows a go-to)
            target = (msg.lat_int, msg.lon_int, msg.alt, msg.coordinate_frame)
            if msg.type_mask & POSITION_IGNORED or msg.coordinate_frame not in GLOBAL_FRAMES:
                self.counters["unsupported"] += 1
            elif target != self._target:  # a stream of the same target is one order
                self._target = target
                self._reposition(msg.lat_int * 1e-7, msg.lon_int * 1e-7, float(msg.alt),
                                 msg.coordinate_frame, math.nan)

    def _param_set(self, p, wire: float, ptype: int) -> None:
        """PARAM_SET: within the parameter's bounds and the ones between them (the cable angles
        against the acceleration limit and the envelope), or refused with a STATUSTEXT saying
        why (the PARAM_VALUE that answers it then holds the value unchanged, as PX4 does)."""
        if p.readonly:
            return
        v = float(wire)
        params = self.params
        angle = v if p.name == "QL_CABLE_ANG" else params["QL_CABLE_ANG"]
        why = None
        if p.name in ("QL_RT_ACCEL", "QL_CABLE_ANG") and math.isfinite(v):
            top = formation_accel_limit(self.mission, angle / self.angle0_deg)
            accel = v if p.name == "QL_RT_ACCEL" else params["QL_RT_ACCEL"]
            if accel > top:  # (at QL_CABLE_ANG)
                why = f"QL_RT_ACCEL {accel:g} > {top:.2f} at {angle:g} deg"
        if why is None and p.name in ("QL_CABLE_ANG", "QL_ENV_CABLE") and math.isfinite(v):
            env = v if p.name == "QL_ENV_CABLE" else params["QL_ENV_CABLE"]
            steep = self._steepest_deg(angle)
            if steep + CABLE_MARGIN_DEG > env:  # (the steepest cable, at QL_CABLE_ANG)
                why = f"QL_ENV_CABLE {env:g} < {steep + CABLE_MARGIN_DEG:.1f} (cable {steep:.1f})"
        if why is not None:
            self.statustext(f"Param refused: {why}", M.MAV_SEVERITY_WARNING)
            return
        before = p.value
        if params.set(p.name, v, ptype) and p.value != before and p.name in STATION_PARAMS:
            self.requests.append(("set", p.name, p.value))

    def _steepest_deg(self, angle_deg: float) -> float:
        """The formation's steepest cable from the vertical (deg) with its angles at ``angle_deg``."""
        roll, pitch = self._angles * (angle_deg / self.angle0_deg)
        return math.degrees(float(np.arccos(np.clip(cable_direction(roll, pitch)[:, 2], -1.0, 1.0)).max()))

    def _param(self, p, index: int) -> None:
        self.link.send(M.MAVLink_param_value_message(p.name.encode(), self.params.wire_value(p), p.ptype,
                                                     len(self.params), index))

    def _command(self, msg) -> None:
        cmd = int(msg.command)
        self.counters["commands"] += 1
        follow = []
        if cmd == M.MAV_CMD_MISSION_START:
            result = self._set_mode(MISSION_MODE)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(px4.custom_mode(int(msg.param2), int(msg.param3)))
        elif cmd == M.MAV_CMD_NAV_LAND:
            result = self._set_mode(LAND_MODE)
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._set_mode(RTL_MODE)
        elif cmd == M.MAV_CMD_DO_REPOSITION:
            if msg.get_type() == "COMMAND_INT":
                unset = msg.x == UNSET_INT or msg.y == UNSET_INT
                lat, lon = (math.nan, math.nan) if unset else (msg.x * 1e-7, msg.y * 1e-7)
                result = self._reposition(lat, lon, float(msg.z), msg.frame, float(msg.param1))
            else:  # COMMAND_LONG: degrees in param5 / param6, altitude AMSL (PX4's reading)
                result = self._reposition(float(msg.param5), float(msg.param6), float(msg.param7),
                                          M.MAV_FRAME_GLOBAL, float(msg.param1))
        elif cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = int(msg.param1) if cmd == M.MAV_CMD_REQUEST_MESSAGE else M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            m = {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._version,
                 M.MAVLINK_MSG_ID_HOME_POSITION: self._home}.get(mid)
            result = M.MAV_RESULT_ACCEPTED if m else M.MAV_RESULT_UNSUPPORTED
            if m:
                follow.append(m())
        elif cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.statustext("Arming: start the mission; the station arms the fleet", M.MAV_SEVERITY_WARNING)
            result = M.MAV_RESULT_DENIED
        else:
            self.counters["unsupported"] += 1
            result = M.MAV_RESULT_UNSUPPORTED
        self.link.send(M.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                     msg.get_srcComponent()))
        for m in follow:
            self.link.send(m)

    def _set_mode(self, mode: int) -> int:
        """Mission (start, or go on after a Hold), Hold (the path eases to a stop where it is) and
        Land (set the payload down below where it is, then land), in the phases they apply to:
        the file's mission as much as an uploaded one, once the fleet is engaged."""
        flying = self.phase in FLYING
        if mode == MISSION_MODE:
            if self.phase is None:  # not engaged yet: the station may be waiting for this
                return self._start()
            if self.returning and self.phase != "return":  # already on its way down
                return self._deny("Mission")
            if self.held or self.phase in ("goto", "return"):
                self.held = self.returning = False
                self.requests.append(("resume", *self._limits()))
            return M.MAV_RESULT_ACCEPTED
        if mode == px4.HOLD:
            if flying and not self.held:
                self.held = True
                self.requests.append(("hold",))
            return M.MAV_RESULT_ACCEPTED if flying or self.phase is None else self._deny("Hold")
        operation = self.mission.operation.enabled  # (with none, nowhere to set the payload down)
        if mode == LAND_MODE:
            if flying and operation:
                self.held = self.returning = False
                self.requests.append(("land",))
                return M.MAV_RESULT_ACCEPTED
            landing = self.phase in ("setdown", "slacken", "land")
            return M.MAV_RESULT_ACCEPTED if landing else self._deny("Land")
        if mode == RTL_MODE:
            if flying and operation and not self.returning:
                self.held, self.returning = False, True
                self.requests.append(("rtl", *self._limits()))
            return M.MAV_RESULT_ACCEPTED if self.returning else self._deny("Return")
        self.counters["unsupported"] += 1
        self.statustext(f"Mode {px4.mode_name(mode)} not supported (Hold, Mission, Return, Land)",
                        M.MAV_SEVERITY_WARNING)
        return M.MAV_RESULT_UNSUPPORTED

    def _limits(self) -> tuple[float, float]:
        """(speed m/s, acceleration m/s^2) of an ordered leg: the route parameters as they are."""
        return self.params["QL_RT_SPEED"], self.params["QL_RT_ACCEL"]

    def _reposition(self, lat: float, lon: float, alt: float, frame: int, speed: float) -> int:
        """A go-to for the payload (DO_REPOSITION, SET_POSITION_TARGET_GLOBAL_INT): latitude and
        longitude NaN keep it where it is across, altitude NaN at its height (QGroundControl's
        "change altitude" sends that); ``speed`` NaN or <= 0: QL_RT_SPEED. Refused outside the
        flying phases, below the set-down height, and beyond GF_MAX_HOR_DIST / GF_MAX_VER_DIST."""
        if self.phase not in FLYING or not self.mission.operation.enabled or self.state is None:
            return self._deny("Go-to")
        here = self.state[1]
        if math.isfinite(lat) and math.isfinite(lon):
            north, east, _ = frames.geodetic_to_ned(lat, lon, 0.0, *self.origin)
        else:
            north, east = here[1], here[0]
        if not math.isfinite(alt):
            z = float(here[2])
        elif frame in RELATIVE_FRAMES:
            z = self.home_z + alt
        else:
            z = alt - self.origin[2]
        goal = np.array([east, north, z], float)
        why = self._goto_refusal(goal)
        if why is not None:
            self.statustext(f"Go-to refused: {why}", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_DENIED
        if self.phase == "goto" and not self.held and float(np.linalg.norm(goal - self._goal)) < 0.05:
            return M.MAV_RESULT_ACCEPTED  # a repeat (its ack was lost): the same order
        p = self.params.get("QL_RT_SPEED")
        speed = min(max(speed, p.lo), p.hi) if math.isfinite(speed) and speed > 0.0 else p.value
        self._goal = goal
        self.held = self.returning = False
        self.requests.append(("goto", goal, speed, self.params["QL_RT_ACCEL"]))
        return M.MAV_RESULT_ACCEPTED

    def _goto_refusal(self, goal) -> str | None:
        op = self.mission.operation
        ground = self.mission.ground.altitude_m
        rest = ground + 0.5 * float(self.mission.payload.size_m[2])
        if not np.isfinite(goal).all():
            return "not a position"
        if goal[2] < rest + op.setdown_height_m:
            return (f"{goal[2] - ground:.1f} m over the ground is below the set-down height "
                    f"({op.setdown_height_m + rest - ground:.1f} m)")
        far = math.dist(goal[:2], self.launch[:2])
        if far > self.params["GF_MAX_HOR_DIST"]:
            return f"{far:.0f} m from home, over GF_MAX_HOR_DIST {self.params['GF_MAX_HOR_DIST']:g} m"
        high = goal[2] - self.home_z
        if high > self.params["GF_MAX_VER_DIST"]:
            return f"{high:.0f} m above home, over GF_MAX_VER_DIST {self.params['GF_MAX_VER_DIST']:g} m"
        return None

    def _deny(self, what: str) -> int:
        if self.phase in FLYING and not self.mission.operation.enabled:
            why = ": the mission has no [operation] (no ground to set the payload down on)"
        else:
            why = f" in phase {self.phase or 'before the start'}"
        self.statustext(f"{what} denied{why}", M.MAV_SEVERITY_WARNING)
        return M.MAV_RESULT_DENIED

    def _start(self) -> int:
        """The uploaded mission, compiled with the route parameters as they are now, is to fly."""
        if self.start_asked:
            return M.MAV_RESULT_ACCEPTED  # a repeat (its ack was lost)
        if not self.missions.items:
            self.statustext("Mission start denied: no mission uploaded", M.MAV_SEVERITY_CRITICAL)
            return M.MAV_RESULT_DENIED
        self.route = self._compile(self.missions.items)
        self.statustext("Mission start: taking off", M.MAV_SEVERITY_INFO)
        self.start_asked = True
        return M.MAV_RESULT_ACCEPTED

    def _version(self):
        caps = px4.CAPABILITIES
        return M.MAVLink_autopilot_version_message(caps, px4.FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0x1209, 0x5156, self.uid, [0] * 18)

    def summary(self) -> dict:
        return {"sysid": self.sysid, "mission_items": len(self.missions.items), "started": self.start_asked,
                "reached": self._reached + 1, **self.counters, **self.missions.counters}

    def close(self) -> None:
        self.link.close()
