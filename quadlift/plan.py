"""QGroundControl plan files (.plan, JSON) to and from mission files: a route of mission items.

A .plan (QGroundControl's format, ``fileType`` "Plan", version 1) holds ``mission.items``; each
supported one is a ``SimpleItem`` with a MAVLink ``command``, a ``frame`` and seven ``params``
(latitude and longitude in params 5-6, altitude in param 7; JSON null for NaN). Import turns
them into :class:`quadlift.route.Item` in a mission's ENU frame (flat earth about its
``[origin]``) and the mission keys that fly them (quadlift.route). Export writes a mission's route
back as items. Altitudes are the payload's centre: relative to the home position (frame 3,
MAV_FRAME_GLOBAL_RELATIVE_ALT, where the payload rests on the ground) or above mean sea level
(frame 0, MAV_FRAME_GLOBAL); DO_CHANGE_SPEED and NAV_RETURN_TO_LAUNCH have no position
(frame 2, MAV_FRAME_MISSION). Pure apart from reading and writing the files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from quadlift.mavlink_bridge.frames import geodetic_to_ned, ned_to_geodetic
from quadlift.route import (
    DO_CHANGE_SPEED,
    NAMES,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Item,
    Route,
    RouteError,
    compile_route,
)

FRAME_GLOBAL, FRAME_MISSION, FRAME_RELATIVE = 0, 2, 3
POSITIONAL = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF)
PX4_AUTOPILOT, QUADROTOR = 12, 2  # MAV_AUTOPILOT_PX4, MAV_TYPE_QUADROTOR: what QGC plans for
DEFAULT_SPEED_M_S = 1.0  # ours: the payload's speed along a route when no DO_CHANGE_SPEED says
DEFAULT_ACCEL_M_S2 = 0.5  # ours: about the paper's figure-eight's peak (0.47 m/s^2)


class PlanError(ValueError):
    """A plan or mission that cannot be converted; the message names the file and the item."""


def command_name(command: int) -> str:
    from pymavlink.dialects.v20 import common

    e = common.enums["MAV_CMD"].get(command)
    return f"MAV_CMD_{NAMES[command]}" if command in NAMES else (e.name if e else f"command {command}")


def _number(v, what: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{what} is {v!r}, not a number")
    return float(v)


def read_plan(path: Path) -> tuple[list[tuple[int, int, list[float]]], tuple[float, float, float]]:
    """(command, frame, params) of every item and the planned home (lat, lon, alt AMSL)."""
    try:
        doc = json.loads(path.read_text())
    except OSError as e:
        raise PlanError(f"{path}: cannot read ({e.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise PlanError(f"{path}: not JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise PlanError(f"{path}: not a QGroundControl plan (no \"fileType\": \"Plan\")")
    if doc.get("version") != 1:
        raise PlanError(f"{path}: plan version {doc.get('version')!r}; only version 1 is read")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise PlanError(f"{path}: no mission.items list")
    home = mission.get("plannedHomePosition")
    try:
        if not isinstance(home, list) or len(home) != 3:
            raise ValueError(f"is {home!r}, not [lat, lon, alt]")
        home = tuple(_number(v, "a coordinate") for v in home)
        if not all(math.isfinite(v) for v in home):
            raise ValueError(f"is {mission.get('plannedHomePosition')!r}")
    except ValueError as e:
        raise PlanError(f"{path}: mission.plannedHomePosition {e}") from None
    out = []
    for k, it in enumerate(mission["items"]):
        where = f"{path}: item {k}"
        if not isinstance(it, dict):
            raise PlanError(f"{where}: not an object")
        if it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type"))
            raise PlanError(f"{where}: a {kind!r} item is not supported (only SimpleItem)")
        try:
            command, frame, params = it["command"], it["frame"], it["params"]
            if not isinstance(command, int) or not isinstance(frame, int):
                raise ValueError("command and frame must be integers")
            if not isinstance(params, list) or len(params) != 7:
                raise ValueError("params must be a list of 7")
            params = [_number(v, f"param{j + 1}") for j, v in enumerate(params)]
        except KeyError as e:
            raise PlanError(f"{where}: no {e.args[0]!r}") from None
        except ValueError as e:
            raise PlanError(f"{where}: {e}") from None
        out.append((command, frame, params))
    return out, home


def plan_items(raw, origin, home_z: float, source: str) -> list[Item]:
    """The items in the mission's ENU frame; ``home_z``: ENU z of the home position."""
    lat0, lon0, alt0 = origin
    items = []
    for k, (command, frame, p) in enumerate(raw):
        where = f"{source}: item {k} ({command_name(command)})"
        if command not in NAMES:
            raise PlanError(f"{where}: not supported; supported: "
                            + ", ".join(f"MAV_CMD_{n}" for n in sorted(NAMES.values())))
        position = None
        if command in POSITIONAL:
            lat, lon, alt = p[4], p[5], p[6]
            if not (math.isnan(lat) and math.isnan(lon)) and not (lat == 0.0 and lon == 0.0):
                if frame not in (FRAME_GLOBAL, FRAME_RELATIVE):
                    raise PlanError(f"{where}: frame {frame}; positions are read in frame 0 (AMSL) "
                                    "or 3 (relative to home)")
                if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
                    raise PlanError(f"{where}: latitude, longitude and altitude must be numbers")
                n, e, _ = geodetic_to_ned(lat, lon, alt, lat0, lon0, alt0)
                z = alt - alt0 if frame == FRAME_GLOBAL else home_z + alt
                position = (e, n, z)
            elif command == NAV_TAKEOFF and math.isfinite(alt):
                position = (math.nan, math.nan, alt - alt0 if frame == FRAME_GLOBAL else home_z + alt)
        hold = p[0] if command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        items.append(Item(command, position, 0.0 if math.isnan(hold) else hold,
                          0.0 if command != NAV_WAYPOINT or math.isnan(p[1]) else p[1],
                          p[1] if command == DO_CHANGE_SPEED else -1.0))
    return items


def formation_accel_limit(mission, scale: float = 1.0) -> float:
    """Half the horizontal acceleration at which the fixed formation's cable force leaves the
    cone of its cables (quasi-static, along the square's edge: g tan(smallest cable angle)),
    2.29 m/s^2 for the paper's 25 deg: the other half is for the gusts and the swing. ``scale``:
    the cable angles an operator set in flight, as a multiple of the mission's."""
    f = mission.formation
    angle = min(abs(a) for a in (*f.desired_roll_rad, *f.desired_pitch_rad)) * scale
    return 0.5 * mission.gravity_m_s2 * math.tan(angle)


def compile_items(items: list[Item], launch, op, speed: float, accel: float, source: str) -> Route:
    """quadlift.route.compile_route, its errors named by file, item and command; a take-off with
    only an altitude climbs above the launch point."""
    items = [Item(it.command, (launch[0], launch[1], it.position[2]), it.hold_s, it.accept_m, it.speed_m_s)
             if it.position is not None and math.isnan(it.position[0]) else it for it in items]
    try:
        return compile_route(items, launch, op.liftoff_height_m, op.setdown_height_m, speed, accel)
    except RouteError as e:
        if e.index >= len(items):
            raise PlanError(f"{source}: {e}") from None
        raise PlanError(f"{source}: item {e.index} ({command_name(e.command)}) {e}") from None


def item_fields(it: Item, origin, home_z: float) -> tuple[int, int, list]:
    """(command, frame, the seven params) of an item as a plan or MISSION_ITEM carries it:
    positions in frame 3 (altitude over home, whose ENU z is ``home_z``); None for NaN."""
    params: list = [0.0] * 7
    if it.command == DO_CHANGE_SPEED:
        params[:3] = [1.0, it.speed_m_s, -1.0]  # ground speed, m/s, throttle unchanged
        return it.command, FRAME_MISSION, params
    if it.position is None:
        return it.command, FRAME_MISSION, params
    lat, lon, _ = ned_to_geodetic((it.position[1], it.position[0], -it.position[2]), *origin)
    params[3:] = [None, lat, lon, it.position[2] - home_z]
    if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME):
        params[0] = it.hold_s
    if it.command == NAV_WAYPOINT:
        params[1] = it.accept_m
    return it.command, FRAME_RELATIVE, params


def write_plan(path: Path, items: list[Item], origin, home_enu, cruise_speed: float, version: str) -> None:
    """A .plan QGroundControl opens: its items in frame 3 (altitude relative to home)."""
    home = ned_to_geodetic((home_enu[1], home_enu[0], -home_enu[2]), *origin)
    out = []
    for k, it in enumerate(items):
        command, frame, params = item_fields(it, origin, home_enu[2])
        entry = {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": k + 1,
                 "frame": frame, "params": params}
        if frame == FRAME_RELATIVE:
            entry.update({"Altitude": params[6], "AltitudeMode": 1, "AMSLAltAboveTerrain": None})
        out.append(entry)
    doc = {"fileType": "Plan", "version": 1, "groundStation": f"quadlift {version}",
           "mission": {"version": 2, "firmwareType": PX4_AUTOPILOT, "vehicleType": QUADROTOR,
                       "cruiseSpeed": cruise_speed, "hoverSpeed": cruise_speed,
                       "globalPlanAltitudeMode": 1, "plannedHomePosition": list(home), "items": out},
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2}}
    path.write_text(json.dumps(doc, indent=4) + "\n")


def launch_point(mission) -> tuple[float, float, float]:
    """Where the payload rests before the route (ENU)."""
    return tuple(float(v) for v in mission.initial.payload_position_m)


def mission_route(mission) -> Route:
    """The route a mission flies as an operation; PlanError if it flies none."""
    src = mission.source
    if not (mission.initial.on_ground and mission.operation.enabled):
        raise PlanError(f"{src}: not an operation from the ground ([initial] on_ground and "
                        "[operation]): a plan starts with a take-off")
    ref = mission.reference
    if ref.kind != "waypoints":
        raise PlanError(f"{src}: reference kind {ref.kind!r}; a plan holds waypoints "
                        "([reference] kind = \"waypoints\")")
    op = mission.operation
    points = [tuple(float(v) for v in p) for p in ref.points_m]
    times = [float(t) for t in ref.times_s]
    if op.route_s < times[-1] - 1e-9:
        raise PlanError(f"{src}: operation.route_s = {op.route_s:g} s ends before the last waypoint "
                        f"(t = {times[-1]:g} s)")
    if op.route_s > times[-1] + 1e-9:  # the route holds its last point for the rest
        points.append(points[-1])
        times.append(op.route_s)
    return Route(tuple(points), tuple(times), op.climb_s, op.transfer_s, tuple(op.setdown_m))


def apply_route(base, route: Route, origin, launch, ground_z: float, name: str,
                description: str) -> dict:
    """The mission ``base`` (as Mission.to_dict) flying ``route`` from the ground at ``launch``: a waypoints
    reference, the operation's times and set-down point, one RMS window over the route; the
    base's payload drops and faults are left out (they are on sim time, not on the route's)."""
    d = base.to_dict()
    op = d.setdefault("operation", {})
    op.update({"enabled": True, "climb_s": route.climb_s, "route_s": route.route_s,
               "transfer_s": route.transfer_s, "setdown_m": list(route.setdown_xy)})
    # the longest the operation may take: the timed phases, and each other one its timeout
    timed = route.climb_s + route.route_s + route.transfer_s
    d.update({"name": name, "description": description, "events": [],
              "duration_s": math.ceil(timed + 5.0 * base.operation.phase_timeout_s)})
    d.pop("faults", None)
    d["origin"] = {"lat_deg": origin[0], "lon_deg": origin[1], "alt_m": origin[2]}
    d["ground"] = {**d.get("ground", {}), "enabled": True, "altitude_m": ground_z}
    d["initial"].update({"on_ground": True, "payload_position_m": list(launch),
                         "payload_velocity_m_s": [0.0, 0.0, 0.0]})
    d["reference"].update({"kind": "waypoints", "points_m": [list(p) for p in route.points],
                           "times_s": list(route.times), "takeoff_blend_s": 0.0})
    d["windows"] = [{"name": "route", "t0_s": 0.0, "t1_s": route.route_s}]
    safety = d.setdefault("safety", {})
    safety["altitude_floor_m"] = min(safety.get("altitude_floor_m", ground_z), ground_z - 0.5)
    return d
