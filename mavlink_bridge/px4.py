"""PX4 identity as ground tools read it: custom_mode layout, flight modes, capabilities, UIDs.

``custom_mode`` (HEARTBEAT, SET_MODE, DO_SET_MODE param2/param3): main mode in bits
16-23, sub mode in bits 24-31 (PX4 ``px4_custom_mode``). OFFBOARD is ``6 << 16``;
PX4's "Hold" is AUTO (4) / LOITER (3), i.e. ``(4 << 16) | (3 << 24)``.
"""

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

# main modes (PX4_CUSTOM_MAIN_MODE_*)
MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED, RATTITUDE = 1, 2, 3, 4, 5, 6, 7, 8
# AUTO sub modes (PX4_CUSTOM_SUB_MODE_AUTO_*)
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6

MAIN_NAMES = {MANUAL: "MANUAL", ALTCTL: "ALTCTL", POSCTL: "POSCTL", AUTO: "AUTO", ACRO: "ACRO",
              OFFBOARD: "OFFBOARD", STABILIZED: "STABILIZED", RATTITUDE: "RATTITUDE"}
AUTO_NAMES = {AUTO_READY: "READY", AUTO_TAKEOFF: "TAKEOFF", AUTO_LOITER: "LOITER",
              AUTO_MISSION: "MISSION", AUTO_RTL: "RTL", AUTO_LAND: "LAND"}

CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1
SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128

#: Capabilities announced in AUTOPILOT_VERSION.
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)

#: Version reported as flight_sw_version: PX4 packs major.minor.patch.type into bytes.
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # "1.15.0 release"


def custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def split_custom_mode(mode: int) -> tuple[int, int]:
    """(main, sub) of a custom_mode value."""
    mode = int(mode)
    return (mode >> 16) & 0xFF, (mode >> 24) & 0xFF


HOLD = custom_mode(AUTO, AUTO_LOITER)
OFFBOARD_MODE = custom_mode(OFFBOARD)
POSCTL_MODE = custom_mode(POSCTL)


def mode_name(mode: int) -> str:
    main, sub = split_custom_mode(mode)
    name = MAIN_NAMES.get(main, f"MAIN{main}")
    if main == AUTO:
        name += "." + AUTO_NAMES.get(sub, f"SUB{sub}")
    return name


def uid_for(sysid: int, fleet_salt: int = 0) -> int:
    """A distinct, stable 64-bit UID per vehicle (identical UIDs break MAVSDK discovery)."""
    return (0x5155_4144_0000_0000 | (fleet_salt & 0xFFFF) << 16 | (sysid & 0xFFFF)) & (2**64 - 1)


@dataclass(frozen=True)
class Identity:
    sysid: int
    compid: int = 1
    mav_type: int = mavlink.MAV_TYPE_QUADROTOR
    autopilot: int = mavlink.MAV_AUTOPILOT_PX4

    @property
    def uid(self) -> int:
        return uid_for(self.sysid)
