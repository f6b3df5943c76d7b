"""``quadlift plan import|export``: QGroundControl plan files to and from mission files
(quadlift.plan, quadlift.route; docs/MISSION_FORMAT.md, "Routes from mission items")."""

import math
import tomllib
from pathlib import Path

from quadlift.cli import CliError, output_file


def register(sub) -> None:
    p = sub.add_parser("plan", help="QGroundControl .plan files to and from mission files",
                       description="Turn a QGroundControl plan (.plan, version 1) into a mission "
                       "file that lifts the payload off the ground, flies the plan's items and "
                       "sets it down, or write a mission's route back as a plan.")
    verbs = p.add_subparsers(dest="verb", metavar="{import,export}", required=True)
    imp = verbs.add_parser("import", help="a .plan file to a mission file",
                           description="A .plan to a mission TOML: NAV_TAKEOFF, NAV_WAYPOINT, "
                           "NAV_LOITER_TIME, DO_CHANGE_SPEED, then NAV_LAND or "
                           "NAV_RETURN_TO_LAUNCH; anything else is refused naming the item.")
    imp.add_argument("plan", metavar="ROUTE.plan")
    imp.add_argument("-o", "--out", required=True, metavar="MISSION.toml", help="the mission file to write")
    imp.add_argument("--origin", metavar="LAT,LON,ALT", default=None,
                     help="the mission's ENU origin (deg, deg, m AMSL); default: the plan's home "
                          "position, where the payload rests")
    imp.add_argument("--base", metavar="MISSION.toml", default=None,
                     help="the airframe, payload, cables, formation, wind and controller to fly "
                          "with (default: the paper's)")
    imp.add_argument("--speed", type=float, default=None, metavar="M/S",
                     help="the payload's speed until a DO_CHANGE_SPEED (default 1.0)")
    imp.add_argument("--accel", type=float, default=None, metavar="M/S2",
                     help="the payload's acceleration limit on every leg (default 0.5)")
    imp.set_defaults(func=cmd_import)
    exp = verbs.add_parser("export", help="a mission file's route to a .plan file",
                           description="A mission that flies a waypoints route from the ground "
                           "(an [operation]) to a .plan QGroundControl opens.")
    exp.add_argument("mission", metavar="MISSION.toml")
    exp.add_argument("-o", "--out", required=True, metavar="ROUTE.plan", help="the plan file to write")
    exp.add_argument("--accel", type=float, default=None, metavar="M/S2",
                     help="the acceleration limit `plan import` will time the legs with (default 0.5)")
    exp.set_defaults(func=cmd_export)


def _limit(flag: str, value, default: float, top: float) -> float:
    v = default if value is None else value
    if not (math.isfinite(v) and 0.0 < v <= top):
        raise CliError(f"{flag}: got {v:g}; must be > 0 and <= {top:.2f}")
    return v


def _origin(text: str):
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"--origin: {text!r} is not LAT,LON,ALT") from None
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)):
        raise CliError(f"--origin: {text!r}: latitude within +-90, longitude within +-180 deg")
    return lat, lon, alt


def cmd_import(args) -> int:
    import tomli_w

    from quadlift import __version__
    from quadlift.mavlink_bridge.frames import geodetic_to_ned
    from quadlift.mission import load_mission, parse_mission
    from quadlift.plan import (
        DEFAULT_ACCEL_M_S2,
        DEFAULT_SPEED_M_S,
        PlanError,
        apply_route,
        compile_items,
        formation_accel_limit,
        plan_items,
        read_plan,
    )

    base = load_mission(args.base)
    speed = _limit("--speed", args.speed, DEFAULT_SPEED_M_S, 10.0)
    accel = _limit("--accel", args.accel, DEFAULT_ACCEL_M_S2, formation_accel_limit(base))
    output_file("--out", args.out)
    src = Path(args.plan)
    try:
        raw, home = read_plan(src)
        origin = _origin(args.origin) if args.origin else home
        n, e, d = geodetic_to_ned(*home, *origin)
        ground_z = -d
        launch = (e, n, ground_z + 0.5 * base.payload.size_m[2])
        items = plan_items(raw, origin, ground_z, str(src))
        route = compile_items(items, launch, base.operation, speed, accel, str(src))
    except PlanError as err:
        raise CliError(str(err)) from None
    desc = f"Imported from {src.name} (QGroundControl plan, {len(items)} items) by quadlift plan import"
    data = apply_route(base, route, origin, launch, ground_z, src.stem, desc)
    text = tomli_w.dumps(data)
    parse_mission(tomllib.loads(text), args.out)  # what is written is a mission that loads
    header = (f"# {desc} {__version__}: speed {speed:g} m/s until a DO_CHANGE_SPEED, legs within "
              f"{accel:g} m/s^2\n# (docs/MISSION_FORMAT.md, Routes from mission items). Fly it: "
              f"quadlift run {args.out}   or   quadlift fly {args.out} --lockstep\n\n")
    Path(args.out).write_text(header + text)
    print(f"wrote {args.out}: {len(items)} items -> {len(route.points)} route points over "
          f"{route.route_s:.1f} s; climb {route.climb_s:.1f} s, transfer {route.transfer_s:.1f} s, "
          f"set down at ({route.setdown_xy[0]:.2f}, {route.setdown_xy[1]:.2f}) m")
    return 0


def cmd_export(args) -> int:
    from quadlift import __version__
    from quadlift.mission import load_mission
    from quadlift.plan import (
        DEFAULT_ACCEL_M_S2,
        PlanError,
        formation_accel_limit,
        launch_point,
        mission_route,
        write_plan,
    )
    from quadlift.route import route_items

    mission = load_mission(args.mission)
    accel = _limit("--accel", args.accel, DEFAULT_ACCEL_M_S2, formation_accel_limit(mission))
    output_file("--out", args.out)
    try:
        route = mission_route(mission)
        launch = launch_point(mission)
        try:
            items = route_items(route, launch, mission.operation.liftoff_height_m,
                                mission.operation.setdown_height_m, accel)
        except ValueError as err:
            raise PlanError(f"{mission.source}: {err}") from None
    except PlanError as err:
        raise CliError(str(err)) from None
    o = mission.origin
    speeds = [it.speed_m_s for it in items if it.speed_m_s > 0.0]
    home = (launch[0], launch[1], mission.ground.altitude_m)
    write_plan(Path(args.out), items, (o.lat_deg, o.lon_deg, o.alt_m), home,
               speeds[0] if speeds else 1.0, __version__)
    print(f"wrote {args.out}: {len(items)} items from {mission.source}")
    return 0
