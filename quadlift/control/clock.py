"""The mission's clock as a ground station keeps it: sim time less the time the fleet held.

While the vehicles hold on their own (stale data, an outage) the mission's path must wait:
resumed where the clock had run to, a 2 s outage on the paper's path left the payload
1.5-2.6 m behind it. Resumed at full speed where it paused, the path runs off at its speed
(0.7 m/s on the paper's figure-eight) from a payload that the hold has left swinging the
other way. So the clock resumes at rest and eases back to sim speed
(``reference.eased_start``); the controller is told the rate (``GroundControl.clock_rate``)
so that its path's velocity and acceleration are the eased ones. An operator's Hold
(``pause``) eases the clock down to rest along the same ramp, so the path stops smoothly where
it is, and ``resume`` takes it on from there. Pure: no I/O.
"""

import numpy as np

from quadlift.reference import eased_start

EASE_S = 3.0  # s of sim time over which the mission clock, resumed from rest, regains speed
TAKEOVER_NEAR_M = 1.0  # a payload within this of its route when control begins joins it there
PASS_TIE_M = 0.1  # passes of the route this close to the nearest one are the same point to a take-over


class MissionClock:
    """``at(t_sim) -> (mission time, rate, rate's derivative)``; ``shift_s`` = sim time less
    mission time once no easing is under way."""

    def __init__(self, ease_s: float):
        self.ease_s = float(ease_s)
        self.shift_s = 0.0
        self._ease: tuple[float, float] | None = None  # (sim time, mission time) of the resume
        self._stop: tuple[float, float, float] | None = None  # (sim time, mission time, rate) of a pause

    @property
    def paused(self) -> bool:
        return self._stop is not None

    def resume(self, t_sim: float, t_mission: float) -> None:
        """The fleet flies again at sim time ``t_sim``: restart at ``t_mission``, from rest."""
        self._stop = None
        self._ease = (float(t_sim), float(t_mission))

    def pause(self, t_sim: float) -> None:
        """Ease the clock from its present rate down to rest, from sim time ``t_sim`` on."""
        if self._stop is None:
            m, rate, _ = self.at(t_sim)
            self._ease = None
            self._stop = (float(t_sim), m, rate)

    def at(self, t_sim: float) -> tuple[float, float, float]:
        if self._stop is not None:
            t0, m0, r0 = self._stop
            tau = min(max(t_sim - t0, 0.0), self.ease_s)
            covered, up, up_dot = eased_start(tau, self.ease_s)
            return m0 + r0 * (tau - covered), r0 * (1.0 - up), -r0 * up_dot
        if self._ease is None:
            return t_sim - self.shift_s, 1.0, 0.0
        t0, m0 = self._ease
        covered, rate, rate_dot = eased_start(t_sim - t0, self.ease_s)
        t_mission = m0 + covered
        if t_sim - t0 >= self.ease_s:
            self._ease = None
            self.shift_s = t_sim - t_mission
        return t_mission, rate, rate_dot


def latest_pass(path, p, t_sim: float, step: float = 0.02) -> tuple[float, float]:
    """(route time, distance) where the route flown so far (``path``: t -> (p, v, a), mission
    times 0 to ``t_sim``) passes nearest to ``p``; of passes within ``PASS_TIE_M`` of the nearest,
    the latest (a figure-eight comes back to its start every lap: the fleet was most likely left
    on the lap it was flying, not on the first)."""
    times = np.arange(t_sim, -1e-9, -step)  # latest first
    far = np.array([float(np.linalg.norm(path(float(tm))[0] - p)) for tm in times])
    i = int(np.argmax(far <= far.min() + PASS_TIE_M))  # the latest time near the nearest pass
    while i + 1 < far.size and far[i + 1] < far[i]:  # on to that pass's own closest point
        i += 1
    return float(times[i]), float(far[i])


def take_over(clock: MissionClock, path, p, t_sim: float) -> tuple[float, float] | None:
    """Control begins at sim time ``t_sim`` with the payload at ``p`` (a start, or a ground station
    started again while its fleet held): where on its route (``path``: t -> (p, v, a)) it joins.

    If the route flown so far (mission times 0 to ``t_sim``: the fleet was left somewhere on it,
    however long it held) passes within TAKEOVER_NEAR_M of the payload, the clock resumes at
    that pass's nearest point (``latest_pass``), from rest, as after an outage: returns (that
    route time, the distance). A payload farther off (the paper's start 16 m below its route)
    returns None: the clock runs on, and the controller's join (``GroundController``) brings it
    to where the route is."""
    tm, far = latest_pass(path, np.asarray(p, float), t_sim)
    if far > TAKEOVER_NEAR_M:
        return None
    clock.resume(t_sim, tm)
    return tm, far


def take_over_summary(joined: tuple[float, float] | None, ctrl) -> dict:
    """How control began, for the summary and the status output: where on the route the payload
    joined it (``take_over``'s answer), or how long the controller's join to it took."""
    if joined is not None:
        return {"route_time_s": joined[0], "distance_m": joined[1],
                "join_s": float(getattr(ctrl, "join_s", 0.0))}
    return {"route_time_s": None, "distance_m": None, "join_s": float(getattr(ctrl, "join_s", 0.0))}


def joined_text(summary: dict, t_sim: float) -> str:
    """The take-over in one line, for the status output."""
    if summary["route_time_s"] is not None:
        return (f"took over at sim time {t_sim:.2f} s: joined the route at mission time "
                f"{summary['route_time_s']:.2f} s, {summary['distance_m']:.2f} m from the payload; "
                f"the mission clock eases in from rest over {EASE_S:g} s")
    return (f"took over at sim time {t_sim:.2f} s: the payload is off its route, it joins it along "
            f"a {summary['join_s']:.1f} s path")
