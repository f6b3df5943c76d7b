"""Telemetry of one vehicle: its state in MAVLink frames, the messages, and their rates.

``Snapshot`` converts the vehicle's plant state (ENU/FLU) once per update into the
NED/FRD quantities every message uses. ``build(name, vehicle, snap)`` returns the
pymavlink message object. ``Schedule`` keeps per-link intervals (defaults from the
``SR_*`` parameters, overrides from SET_MESSAGE_INTERVAL) and says what is due.

Conventions: local NED origin = the mission's ENU origin (shared by the fleet);
GLOBAL_POSITION_INT/GPS_RAW_INT/HOME_POSITION from the geodetic origin given on the
command line (default PX4 SITL's Zurich home); the battery is not modelled (reported
full, 16.0 V); time fields carry sim time (time_boot_ms, time_usec) and SYSTEM_TIME's
unix time is the process start time plus sim time.
"""

import math

from pymavlink.dialects.v20 import common as mavlink
from quadlift.mavlink_bridge import frames

M = mavlink

#: stream name -> (message id, parameter name, default rate Hz)
STREAMS = {
    "HEARTBEAT": (M.MAVLINK_MSG_ID_HEARTBEAT, "SR_HEARTBEAT", 1.0),
    "SYS_STATUS": (M.MAVLINK_MSG_ID_SYS_STATUS, "SR_SYS_STATUS", 1.0),
    "EXTENDED_SYS_STATE": (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "SR_EXT_STATE", 1.0),
    "BATTERY_STATUS": (M.MAVLINK_MSG_ID_BATTERY_STATUS, "SR_BATTERY", 1.0),
    "SYSTEM_TIME": (M.MAVLINK_MSG_ID_SYSTEM_TIME, "SR_SYSTEM_TIME", 1.0),
    "HOME_POSITION": (M.MAVLINK_MSG_ID_HOME_POSITION, "SR_HOME", 0.5),
    "GPS_RAW_INT": (M.MAVLINK_MSG_ID_GPS_RAW_INT, "SR_GPS_RAW", 5.0),
    "GLOBAL_POSITION_INT": (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "SR_GLOBAL_POS", 10.0),
    "LOCAL_POSITION_NED": (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "SR_LOCAL_POS", 30.0),
    "ATTITUDE": (M.MAVLINK_MSG_ID_ATTITUDE, "SR_ATTITUDE", 50.0),
    "ATTITUDE_QUATERNION": (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "SR_ATT_QUAT", 50.0),
    "ATTITUDE_TARGET": (M.MAVLINK_MSG_ID_ATTITUDE_TARGET, "SR_ATT_TARGET", 10.0),
    "ACTUATOR_OUTPUT_STATUS": (M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, "SR_ACT_OUT", 10.0),
    "DEBUG_FLOAT_ARRAY": (M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, "SR_ASM_GAINS", 10.0),
}
#: DEBUG_FLOAT_ARRAY name and array_id of the onboard attitude loop's adaptive gains
ASM_GAINS_NAME, ASM_GAINS_ID = "ASM_GAINS", 1
ID_TO_STREAM = {v[0]: k for k, v in STREAMS.items()}

_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS
            | M.MAV_SYS_STATUS_SENSOR_BATTERY | M.MAV_SYS_STATUS_GEOFENCE
            | M.MAV_SYS_STATUS_PREARM_CHECK)  # PX4 reports both; without them MAVProxy/MAVSDK complain


class Snapshot:
    """One vehicle's state at sim time ``t_us`` in MAVLink frames (plain floats).

    The attitude in NED/FRD, Euler angles and the geodetic position are computed on first
    use: most ticks only send LOCAL_POSITION_NED.
    """

    __slots__ = ("t_us", "boot_ms", "ned", "vel_ned", "rate_frd", "origin", "_q_enu", "_q_ned", "_euler",
                 "_geo")

    def __init__(self, t_us, pos_enu, vel_enu, q_enu, rate_flu, origin):
        self.t_us = int(t_us)
        self.boot_ms = self.t_us // 1000
        e, n, u = float(pos_enu[0]), float(pos_enu[1]), float(pos_enu[2])
        self.ned = (n, e, -u)
        self.vel_ned = (float(vel_enu[1]), float(vel_enu[0]), -float(vel_enu[2]))
        self._q_enu = tuple(q_enu)  # a copy: the plant moves on under a view
        self.rate_frd = (float(rate_flu[0]), -float(rate_flu[1]), -float(rate_flu[2]))
        self.origin = origin
        self._q_ned = self._euler = self._geo = None

    @property
    def q_ned(self) -> tuple[float, float, float, float]:
        if self._q_ned is None:
            q = frames.quat_enu_flu_to_ned_frd(self._q_enu)
            self._q_ned = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        return self._q_ned

    @property
    def euler_ned(self) -> tuple[float, float, float]:
        if self._euler is None:
            self._euler = frames.quat_to_euler(self.q_ned)
        return self._euler

    @property
    def lat(self) -> float:
        return self._geodetic()[0]

    @property
    def lon(self) -> float:
        return self._geodetic()[1]

    @property
    def alt(self) -> float:
        return self._geodetic()[2]

    def _geodetic(self):
        if self._geo is None:
            self._geo = frames.ned_to_geodetic(self.ned, *self.origin)
        return self._geo


def _deg7(a):
    return int(round(a * 1e7))


def build(name: str, v, s: Snapshot):
    """The pymavlink message ``name`` for vehicle ``v`` (a sim.sitl.vehicle.Vehicle) at ``s``."""
    if name == "HEARTBEAT":
        return v.heartbeat_msg()
    if name == "ATTITUDE":
        r, p, y = s.euler_ned
        return M.MAVLink_attitude_message(s.boot_ms, r, p, y, *s.rate_frd)
    if name == "ATTITUDE_QUATERNION":
        q = s.q_ned
        return M.MAVLink_attitude_quaternion_message(s.boot_ms, q[0], q[1], q[2], q[3], *s.rate_frd,
                                                     [0.0, 0.0, 0.0, 0.0])
    if name == "LOCAL_POSITION_NED":
        return M.MAVLink_local_position_ned_message(s.boot_ms, *s.ned, *s.vel_ned)
    if name == "GLOBAL_POSITION_INT":
        vn, ve, vd = s.vel_ned
        hdg = int(round(math.degrees(s.euler_ned[2]) * 100.0)) % 36000
        rel = -s.ned[2] + v.home_ned[2]
        return M.MAVLink_global_position_int_message(
            s.boot_ms, _deg7(s.lat), _deg7(s.lon), int(round(s.alt * 1000)), int(round(rel * 1000)),
            _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), hdg)
    if name == "GPS_RAW_INT":
        vn, ve, _ = s.vel_ned
        gs = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000 if gs > 0.1 else 65535
        return M.MAVLink_gps_raw_int_message(
            s.t_us, M.GPS_FIX_TYPE_3D_FIX, _deg7(s.lat), _deg7(s.lon), int(round(s.alt * 1000)),
            80, 120, min(int(gs * 100), 65534), cog, 14, int(round(s.alt * 1000)), 500, 800, 100,
            0, 0)
    if name == "HOME_POSITION":
        return v.home_msg(s)
    if name == "SYS_STATUS":
        return M.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, _SENSORS, 100, 16000, -1, 100, 0, min(v.bad_total(), 65535),
            0, 0, 0, 0, 0, 0, 0)
    if name == "EXTENDED_SYS_STATE":
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, v.landed_state())
    if name == "BATTERY_STATUS":
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, [16000] + [65535] * 9,
            -1, -1, -1, 100, 0, M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)
    if name == "SYSTEM_TIME":
        return M.MAVLink_system_time_message(v.unix_start_us + s.t_us, s.boot_ms)
    if name == "ATTITUDE_TARGET":
        return v.attitude_target_msg(s)
    if name == "ACTUATOR_OUTPUT_STATUS":  # actuator[0..3]: rotor speeds, rad/s
        return M.MAVLink_actuator_output_status_message(
            s.t_us, 0b1111, [float(w) for w in v.rotor_speeds] + [0.0] * 28)
    if name == "DEBUG_FLOAT_ARRAY":  # data[0..5]: q^ roll pitch yaw, k^ roll pitch yaw
        g = v.arr.gains[v.index]
        return M.MAVLink_debug_float_array_message(
            s.t_us, ASM_GAINS_NAME.encode(), ASM_GAINS_ID, [float(c) for c in g.ravel()] + [0.0] * 52)
    raise KeyError(name)


def _i16(x: float) -> int:
    return max(-32768, min(32767, int(round(x))))


class Schedule:
    """Per-link stream intervals (microseconds; 0 = off) and next due times.

    Intervals are cached and rebuilt when a parameter or an override changes: ``due`` runs
    for every link of every vehicle at every tick.
    """

    def __init__(self, params):
        self.params = params
        self.override: dict[str, int] = {}
        self.next_due: dict[str, int] = {}
        self._cache: list[tuple[str, int]] | None = None
        self._version = -1

    def interval_us(self, name: str) -> int:
        if name in self.override:
            return self.override[name]
        hz = self.params[STREAMS[name][1]]
        return int(round(1e6 / hz)) if hz > 0 else 0

    def set_interval(self, name: str, us: int | None) -> None:
        """SET_MESSAGE_INTERVAL: ``None`` = back to default, 0 = off, else the interval."""
        if us is None:
            self.override.pop(name, None)
        else:
            self.override[name] = max(0, int(us))
        self.next_due.pop(name, None)
        self._cache = None

    def _active(self) -> list[tuple[str, int]]:
        if self._cache is None or self._version != self.params.version:
            self._cache = [(n, iv) for n in STREAMS if (iv := self.interval_us(n)) > 0]
            self._version = self.params.version
        return self._cache

    def due(self, now_us: int) -> list[str]:
        out = []
        nd = self.next_due
        for name, iv in self._active():
            t = nd.get(name)
            if t is None or now_us >= t:
                out.append(name)
                nxt = (t if t is not None else now_us) + iv
                nd[name] = nxt if nxt > now_us else now_us + iv
        return out
