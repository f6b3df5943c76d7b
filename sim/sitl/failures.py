"""Failure injection, PX4's interface (MAV_CMD_INJECT_FAILURE), on one simulated vehicle.

PX4 takes ``param1`` = FAILURE_UNIT, ``param2`` = FAILURE_TYPE, ``param3`` = instance (0: all)
and refuses the command unless SYS_FAILURE_EN = 1. What is simulated here (docs/SITL.md):

* FAILURE_UNIT_SYSTEM_MOTOR (101), instance 1-4 or 0 (every motor): OFF stops the motor (its
  command goes to 0 and the rotor winds down with its lag); SLOW degrades it to
  ``QL_FAIL_MOT_EFF`` of its thrust (0.5 by default: the speed it reaches is sqrt(0.5) of
  what the firmware commands, so thrust and drag torque are halved); OK restores it. The
  firmware does not know (its rotor model keeps the commanded speeds).
* FAILURE_UNIT_SENSOR_GPS (4): OFF stops the position telemetry (LOCAL_POSITION_NED,
  GLOBAL_POSITION_INT, GPS_RAW_INT) on every link; STUCK keeps sending the position and
  velocity of the moment it was injected; OK restores.
* FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL (105): OFF silences every link of the vehicle (nothing
  is sent; it still receives, so an OK can restore it); OK restores.

Anything else is MAV_RESULT_UNSUPPORTED. Every accepted injection is recorded (time, unit,
type, instance) for sitl_summary.json and said in a STATUSTEXT.
"""

import math

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.sim.faults import INJECTION, motor_scale

POSITION_STREAMS = frozenset(("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT"))
UNITS = {M.FAILURE_UNIT_SYSTEM_MOTOR: "motor", M.FAILURE_UNIT_SENSOR_GPS: "position",
         M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL: "link"}
TYPES = {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_OFF: "off", M.FAILURE_TYPE_STUCK: "stuck",
         M.FAILURE_TYPE_SLOW: "degraded"}
ALLOWED = {"motor": ("ok", "off", "degraded"), "position": ("ok", "off", "stuck"),
           "link": ("ok", "off")}


class Failures:
    """The injected failures of vehicle ``index``: motor thrust scales (in the fleet's shared
    ``motor_scale`` row), the position stream's state, the links' mute."""

    def __init__(self, index: int, motor_scale: np.ndarray, links):
        self.index = index
        self.motor_scale = motor_scale  # (N, 4) shared with the compiled fleet kernel
        self.links = links
        self.position = "ok"  # "ok", "off" or "stuck"
        self.stuck_snapshot = None
        self.log: list[dict] = []

    def inject(self, unit_id: int, type_id: int, instance: int, now_us: int, efficiency: float,
               snapshot) -> tuple[int, str | None]:
        """(MAV_RESULT, what to say) for one request (SYS_FAILURE_EN is the caller's check)."""
        unit, kind = UNITS.get(unit_id), TYPES.get(type_id)
        if unit is None or kind is None or kind not in ALLOWED[unit]:
            return M.MAV_RESULT_UNSUPPORTED, None
        if unit == "motor":
            if not 0 <= instance <= 4:
                return M.MAV_RESULT_DENIED, None
            scale = motor_scale(type_id, efficiency)
            cols = range(4) if instance == 0 else (instance - 1,)
            for j in cols:
                self.motor_scale[self.index, j] = scale
            what = f"motor {instance or 'all'} {kind}"
        elif unit == "position":
            self.position = kind
            self.stuck_snapshot = snapshot if kind == "stuck" else None
            what = f"position {kind}"
        else:
            for link in self.links:
                link.muted = kind == "off"
            what = f"link {kind}"
        self.log.append({"t_s": now_us * 1e-6, "vehicle": self.index + 1, "unit": unit, "type": kind,
                         "instance": int(instance)})
        return M.MAV_RESULT_ACCEPTED, ("Failure cleared: " if kind == "ok" else "Failure injected: ") + what

    def scheduled(self, fault, start: bool, now_us: int, efficiency: float, snapshot):
        """A mission [[faults]] entry (not a cable cut) starting or ending: the same injection."""
        unit, ftype = INJECTION[fault.kind]
        instance = fault.motor if unit == M.FAILURE_UNIT_SYSTEM_MOTOR else 0
        return self.inject(unit, ftype if start else M.FAILURE_TYPE_OK, instance, now_us, efficiency,
                           snapshot)

    def cut(self, now_us: int) -> str:
        """The vehicle's cable was cut (the plant's job): recorded and said like any failure."""
        self.log.append({"t_s": now_us * 1e-6, "vehicle": self.index + 1, "unit": "cable", "type": "cut",
                         "instance": 0})
        return "Failure injected: cable cut"

    def gust(self, fault, now_us: int) -> str:
        """A scheduled gust (the plant's gust field carries it): recorded and said like a failure."""
        body = "payload" if fault.vehicle == 0 else f"vehicle {fault.vehicle}"
        self.log.append({"t_s": now_us * 1e-6, "vehicle": fault.vehicle, "unit": "gust", "type": body,
                         "force_n": list(fault.force_n), "duration_s": fault.duration_s})
        peak = math.sqrt(sum(x * x for x in fault.force_n))
        return f"Gust on the {body}: {peak:.0f} N for {fault.duration_s:g} s"

    def telemetry(self, names, snapshot):
        """The streams due (names) and the snapshot each is built from, after the position failure."""
        if self.position == "ok":
            return [(n, snapshot) for n in names]
        if self.position == "off":
            return [(n, snapshot) for n in names if n not in POSITION_STREAMS]
        return [(n, self.stuck_snapshot if n in POSITION_STREAMS else snapshot) for n in names]
