"""A payload route as MAVLink mission items describe it, and the time law that flies it.

The payload flies a route as an operation (docs/OPERATION.md): it lifts off where it rests, climbs
to the route's first point, flies the route, is carried to above its set-down point and set down.
Items (docs/MISSION_FORMAT.md, "Routes from mission items"), in order:

* ``NAV_TAKEOFF`` first (after any ``DO_CHANGE_SPEED``): the route's first point, at the item's
  altitude, above the item's position (or above the payload where it rests, with no position);
* ``NAV_WAYPOINT``: a point; param1 is a hold there (s), param2 an acceptance radius (m, kept for
  the live mission, not in the mission file);
* ``NAV_LOITER_TIME``: a hold of param1 s at its position (or at the last point, with none);
* ``DO_CHANGE_SPEED``: param2 (m/s) for the legs after it; -1 leaves the speed as it is;
* ``NAV_LAND`` (at its position, or under the last point) or ``NAV_RETURN_TO_LAUNCH`` (back to
  above the launch point at the last point's altitude, then down where the payload started)
  last: the payload is set down there.

The time law: the payload stops at every point, and a leg of length d is the quintic
minimum-jerk law s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (the ``waypoints`` reference), whose peak
speed is 1.875 d / T and peak acceleration (10 / sqrt 3) d / T^2. A leg takes the shortest T that
keeps both within the speed and the acceleration limits. The climb and the transfer to above the
set-down point are timed by the same law. Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED = 178
NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME",
         NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND",
         NAV_TAKEOFF: "NAV_TAKEOFF", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
PEAK_SPEED = 1.875  # the quintic's peak speed over a leg, in d / T
PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # its peak acceleration, in d / T^2
MIN_PHASE_S = 1.0  # a climb or a transfer of (nearly) no length still takes this long
SAME_POINT_M = 1e-3  # legs shorter than this are no legs (a hold, or nothing)
SLACK = 1e-9  # relative tolerance of the export's limit checks (float round trips)


class RouteError(ValueError):
    """An item that cannot be flown; ``index`` is its place in the list (PX4's mission seq)."""

    def __init__(self, index: int, command: int, message: str):
        super().__init__(message)
        self.index, self.command = index, command


@dataclass(frozen=True)
class Item:
    """One mission item in the mission's ENU frame (m). ``position`` None: where the payload is
    (NAV_LAND / NAV_LOITER_TIME with no latitude and longitude), or unused."""

    command: int
    position: tuple[float, float, float] | None = None
    hold_s: float = 0.0
    accept_m: float = 0.0
    speed_m_s: float = -1.0  # DO_CHANGE_SPEED's param2


@dataclass(frozen=True)
class Route:
    """What a mission file needs to fly the items: the ``waypoints`` reference (points and
    times from 0) and the operation's ``climb_s``, ``route_s``, ``transfer_s``, ``setdown_m``."""

    points: tuple[tuple[float, float, float], ...]
    times: tuple[float, ...]
    climb_s: float
    transfer_s: float
    setdown_xy: tuple[float, float]

    @property
    def route_s(self) -> float:
        return self.times[-1]


def leg_time(distance: float, speed: float, accel: float) -> float:
    """The shortest quintic leg over ``distance`` (m) within ``speed`` (m/s) and ``accel`` (m/s^2)."""
    if distance <= 0.0:
        return 0.0
    return max(PEAK_SPEED * distance / speed, math.sqrt(PEAK_ACCEL * distance / accel))


def compile_route(items: list[Item], launch: tuple[float, float, float], liftoff_m: float,
                  setdown_height_m: float, speed: float, accel: float) -> Route:
    """The route the items describe. ``launch``: the payload's resting position (ENU);
    ``liftoff_m`` / ``setdown_height_m``: the operation's lift-off height and the height above
    resting from which the payload is set down. Raises RouteError naming the item."""
    points: list[tuple[float, float, float]] = []
    times: list[float] = []
    climb_s = transfer_s = None
    setdown = None
    v = speed
    rest_z = launch[2]
    for k, it in enumerate(items):
        c = it.command
        if c not in NAMES:
            raise RouteError(k, c, "is not supported; supported: " + ", ".join(sorted(NAMES.values())))
        if setdown is not None:
            raise RouteError(k, c, f"follows the {NAMES[items[k - 1].command]} that sets the payload "
                                   "down: nothing flies after it")
        if c == DO_CHANGE_SPEED:
            if it.speed_m_s > 0.0:
                v = it.speed_m_s
            elif it.speed_m_s != -1.0:
                raise RouteError(k, c, f"speed {it.speed_m_s:g} m/s: must be > 0 (or -1: unchanged)")
            continue
        if not points and c != NAV_TAKEOFF:
            raise RouteError(k, c, "comes before NAV_TAKEOFF: the payload starts on the ground, "
                                   "the route starts with a NAV_TAKEOFF")
        if c == NAV_TAKEOFF:
            if points:
                raise RouteError(k, c, "a second NAV_TAKEOFF: the payload is already in the air")
            x, y, z = it.position if it.position is not None else launch
            if z <= rest_z + liftoff_m:
                raise RouteError(k, c, f"altitude {z - rest_z:.2f} m above the resting payload: "
                                       f"must be above the lift-off height {liftoff_m:g} m")
            points.append((x, y, z))
            times.append(0.0)
            liftoff = (launch[0], launch[1], rest_z + liftoff_m)
            climb_s = max(leg_time(math.dist(liftoff, points[0]), v, accel), MIN_PHASE_S)
            continue
        if c in (NAV_WAYPOINT, NAV_LOITER_TIME):
            if it.hold_s < 0.0 or (c == NAV_LOITER_TIME and it.hold_s == 0.0):
                raise RouteError(k, c, f"hold {it.hold_s:g} s: must be >= 0" if c == NAV_WAYPOINT
                                 else f"loiter time {it.hold_s:g} s: must be > 0")
            p = it.position if it.position is not None else points[-1]
            if p[2] <= rest_z + liftoff_m:
                raise RouteError(k, c, f"altitude {p[2] - rest_z:.2f} m above the resting payload: "
                                       "the route flies above its lift-off height")
            if math.dist(points[-1], p) > SAME_POINT_M:
                times.append(times[-1] + leg_time(math.dist(points[-1], p), v, accel))
                points.append(tuple(p))
            if it.hold_s > 0.0:
                times.append(times[-1] + it.hold_s)
                points.append(points[-1])
            continue
        # NAV_LAND or NAV_RETURN_TO_LAUNCH: the payload is set down
        if c == NAV_RETURN_TO_LAUNCH:
            back = (launch[0], launch[1], points[-1][2])
            if math.dist(points[-1], back) > SAME_POINT_M:
                times.append(times[-1] + leg_time(math.dist(points[-1], back), v, accel))
                points.append(back)
            setdown = (launch[0], launch[1])
        else:
            p = it.position if it.position is not None else points[-1]
            setdown = (p[0], p[1])
        above = (setdown[0], setdown[1], rest_z + setdown_height_m)
        transfer_s = max(leg_time(math.dist(points[-1], above), v, accel), MIN_PHASE_S)
    if setdown is None:
        raise RouteError(len(items), -1, "the route must end with NAV_LAND or NAV_RETURN_TO_LAUNCH "
                                         "(the payload is set down)")
    if len(points) == 1:  # a take-off and a landing: the reference needs two times
        points.append(points[0])
        times.append(MIN_PHASE_S)
    return Route(tuple(points), tuple(times), climb_s, transfer_s, setdown)


def route_items(route: Route, launch: tuple[float, float, float], liftoff_m: float,
                setdown_height_m: float, accel: float) -> list[Item]:
    """The items that :func:`compile_route` turns back into ``route`` at acceleration ``accel``:
    a DO_CHANGE_SPEED before every leg whose speed differs, holds on the waypoints. Raises
    ValueError for a leg faster than ``accel`` allows (it would come back slower)."""
    items: list[Item] = []
    speed = [math.nan]

    def timed(what: str, a, b, duration: float) -> None:
        d = math.dist(a, b)
        if d <= SAME_POINT_M:
            return
        need = PEAK_ACCEL * d / duration**2
        if need > accel * (1.0 + SLACK):
            raise ValueError(f"{what}: {d:.2f} m in {duration:g} s accelerates at {need:.2f} m/s^2, "
                             f"above the {accel:g} m/s^2 a route is timed with (--accel)")
        if math.isfinite(speed[0]) and math.isclose(leg_time(d, speed[0], accel), duration, rel_tol=1e-12):
            return  # the speed flown so far times this leg as it is (an acceleration-timed leg)
        v = PEAK_SPEED * d / duration
        if not math.isclose(v, speed[0], rel_tol=1e-12):
            items.append(Item(DO_CHANGE_SPEED, speed_m_s=v))
            speed[0] = v

    pts, ts = route.points, route.times
    rest_z = launch[2]
    timed("the climb", (launch[0], launch[1], rest_z + liftoff_m), pts[0], route.climb_s)
    items.append(Item(NAV_TAKEOFF, position=pts[0]))
    for k in range(1, len(pts)):
        duration = ts[k] - ts[k - 1]
        if math.dist(pts[k - 1], pts[k]) <= SAME_POINT_M:  # a hold: on the waypoint it follows
            last = items[-1]
            if last.command == NAV_WAYPOINT:
                items[-1] = Item(NAV_WAYPOINT, last.position, last.hold_s + duration, last.accept_m)
            else:
                items.append(Item(NAV_LOITER_TIME, position=pts[k], hold_s=duration))
            continue
        timed(f"leg {k}", pts[k - 1], pts[k], duration)
        items.append(Item(NAV_WAYPOINT, position=pts[k]))
    above = (route.setdown_xy[0], route.setdown_xy[1], rest_z + setdown_height_m)
    timed("the transfer", pts[-1], above, route.transfer_s)
    items.append(Item(NAV_LAND, position=(*route.setdown_xy, rest_z)))
    return items
