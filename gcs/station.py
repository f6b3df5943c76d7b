"""The ground station: the paper's ground-side loops flown through MAVLink and Zenoh.

:class:`GroundStation` connects to every vehicle's API/offboard link, checks identity
and parameters, arms, enters OFFBOARD, and then, once per ground tick, feeds the
measured states (vehicles from LOCAL_POSITION_NED, payload from Zenoh) to the same
:class:`~quadlift.control.ground.GroundController` that ``quadlift run`` uses, and
streams SET_ATTITUDE_TARGET to each vehicle. The clock is the simulator's: every
sample carries sim time, and the mission's reference, events and windows are read
on that clock.

* Real time (or any speedup): a tick is computed on each new payload sample, with
  the newest vehicle states.
* Lockstep: the simulator waits for the commands of tick T; the station answers T
  once it has the payload sample of T and every vehicle's LOCAL_POSITION_NED of T,
  and answers again (same commands) if the simulator repeats T.

Stale data (real time only): when the payload stream or a vehicle is silent for
``stale_s`` wall seconds, the station stops commanding, sends every vehicle to Hold
(AUTO.LOITER) and says so; when all data is fresh again it re-engages OFFBOARD and
flies on. Silent for ``give_up_s``: the flight ends with status "lost".
See docs/GCS.md.
"""

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M

from gcs.fleet_link import FleetLink
from gcs.payload_sub import PayloadSubscriber
from mavlink_bridge import px4
from mavlink_bridge.tlog import TlogWriter
from quadlift.control.ground import GroundController
from quadlift.flightlog import FlightLog
from quadlift.geometry import quat_to_matrix
from quadlift.metrics import summarize
from quadlift.progress import show as show_progress

UNUSED_STREAMS = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                  M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                  M.MAVLINK_MSG_ID_ATTITUDE_TARGET)
PX4 = M.MAV_AUTOPILOT_PX4
QUAD = M.MAV_TYPE_QUADROTOR


class GcsError(Exception):
    """The flight cannot start or go on (no vehicles, wrong identity, refused command)."""


@dataclass
class GcsConfig:
    bind: str = "127.0.0.1"
    local_base: int = 14540  # vehicle i's API link arrives on local_base + i
    vehicle_host: str = "127.0.0.1"
    vehicle_base: int = 14580  # ... from vehicle_base + i (until it talks first)
    zenoh_endpoint: str = "tcp/127.0.0.1:7447"
    fleet: str | None = None  # Zenoh key segment; default the mission name
    lockstep: bool = False
    out_dir: str | None = None  # summary.json, flight.npz, gcs.tlog; None = no files
    log_hz: float = 50.0
    at_end: str = "hold"  # "hold": leave the fleet in Hold; "disarm": Hold, then force-disarm
    connect_timeout_s: float = 30.0
    stale_s: float = 0.5  # wall seconds without data before the station holds
    give_up_s: float = 10.0  # wall seconds of stale data before the flight is abandoned
    progress: bool = True


class GroundStation:
    def __init__(self, mission, kind: str | None, cfg: GcsConfig):
        self.mission, self.cfg = mission, cfg
        self.kind = kind or mission.controller.kind
        self.n = mission.vehicle_count
        self.ctrl = GroundController(mission, self.kind)
        self._warm_up()
        self.tick_us = int(round(1e6 / mission.rates.ground_hz))
        self.end_us = int(round(mission.duration_s * 1e6))
        self.n_ticks = int(round(mission.duration_s * mission.rates.ground_hz))
        self.flog = FlightLog(mission, self.n_ticks, mission.rates.ground_hz, cfg.log_hz)
        self.stop = False
        self.status = "not started"
        self.tlog = None
        out = Path(cfg.out_dir) if cfg.out_dir else None
        if out:
            out.mkdir(parents=True, exist_ok=True)
            self.tlog = TlogWriter(out / "gcs.tlog")
        hook = (lambda buf, _out: self.tlog.write(buf)) if self.tlog else None
        try:
            self.fleet = FleetLink(self.n, cfg.bind, cfg.local_base, cfg.vehicle_host, cfg.vehicle_base,
                                   on_frame=hook)
        except OSError as e:
            self._close_files()
            raise GcsError(f"cannot bind the vehicle links on {cfg.bind}:{cfg.local_base}.."
                           f"{cfg.local_base + self.n - 1}: {e.strerror}") from None
        self.payload = None
        self.max_thrust = np.full(self.n, np.nan)
        self.latest = None  # newest payload sample
        self.latest_wall = None
        self.answered_us = -1  # sim time of the last tick commanded
        self.last_targets = None
        self.control_start_us = None
        self.periods: list[float] = []
        self.latencies: list[float] = []
        self._last_tick_wall = None
        self.counters = {"ticks": 0, "missed_ticks": 0, "resent_ticks": 0, "stale_events": 0,
                         "reengaged": 0}
        self.slack = {"events": 0, "after_transient": 0}
        self._slack_prev = None
        self.limited_ticks = 0
        self._next_hb = 0.0
        self._wall0 = None

    # ------------------------------------------------------------------ setup
    def _warm_up(self) -> None:
        """Compile (or load) the controller's kernels on a throwaway copy, before connecting:
        a first compile takes seconds, which a lockstep simulator would wait out tick 0 for
        and a real-time fleet would fly without its ground station."""
        m, ctl = self.mission, GroundController(self.mission, self.kind)
        p0 = np.asarray(m.initial.payload_position_m, float)
        quads = (p0 + np.asarray(m.payload.attachments_m, float)
                 + np.asarray(m.formation.desired_directions()) * m.cables.rest_length_m)
        ctl.update(0.0, p0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), quads, np.zeros((self.n, 3)))

    def _say(self, text: str) -> None:
        sys.stderr.write(f"\rgcs: {text}\n")
        sys.stderr.flush()

    def connect(self) -> None:
        """Heartbeats, identity, parameters, telemetry rates, and the payload stream."""
        cfg, fl = self.cfg, self.fleet
        end = time.perf_counter() + cfg.connect_timeout_s
        while not all(v.heartbeat for v in fl.vehicles):
            if time.perf_counter() > end or self.stop:
                missing = [v.sysid for v in fl.vehicles if v.heartbeat is None]
                raise GcsError(f"no HEARTBEAT from vehicle(s) {missing} on UDP {cfg.bind}:"
                               f"{cfg.local_base}+i within {cfg.connect_timeout_s:g} s")
            self._heartbeat()
            fl.poll(0.1)
        for v in fl.vehicles:
            hb = v.heartbeat
            if hb.autopilot != PX4 or hb.type != QUAD:
                raise GcsError(f"vehicle {v.sysid}: autopilot {hb.autopilot}, type {hb.type}; this "
                               f"ground station flies PX4 ({PX4}) quadrotors ({QUAD})")
        params = fl.read_params(["MAV_SYS_ID", "QL_MAX_THRUST", "COM_OF_LOSS_T"])
        for i, p in enumerate(params):
            missing = {"MAV_SYS_ID", "QL_MAX_THRUST", "COM_OF_LOSS_T"} - set(p)
            if missing:
                raise GcsError(f"vehicle {i + 1}: no answer for parameter(s) {sorted(missing)}")
            if int(p["MAV_SYS_ID"]) != i + 1:
                raise GcsError(f"vehicle on link {i + 1} says MAV_SYS_ID = {int(p['MAV_SYS_ID'])}")
            if not (np.isfinite(p["QL_MAX_THRUST"]) and p["QL_MAX_THRUST"] > 0):
                raise GcsError(f"vehicle {i + 1}: QL_MAX_THRUST = {p['QL_MAX_THRUST']}; must be > 0 N")
            self.max_thrust[i] = p["QL_MAX_THRUST"]
        ground_hz = self.mission.rates.ground_hz
        # what the station reads, at the rates it needs; on its own link, off what it never
        # reads (the GCS links, where QGroundControl listens, keep their defaults)
        streams = [(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, ground_hz),
                   (M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, cfg.log_hz),
                   (M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, cfg.log_hz)]
        streams += [(mid, 0) for mid in UNUSED_STREAMS]
        for mid, hz in streams:
            res = fl.set_interval(mid, hz)
            bad = {i + 1: r for i, r in res.items() if r != M.MAV_RESULT_ACCEPTED}
            if bad:
                raise GcsError(f"SET_MESSAGE_INTERVAL {mid} at {hz:g} Hz refused or unanswered: {bad}")
        try:
            self.payload = PayloadSubscriber(cfg.fleet or self.mission.name, cfg.zenoh_endpoint)
        except Exception as e:  # noqa: BLE001  zenoh raises its own error types
            raise GcsError(f"cannot open a Zenoh session to {cfg.zenoh_endpoint}: {e}") from None
        while self.latest is None:
            if time.perf_counter() > end or self.stop:
                raise GcsError(f"no payload state on Zenoh key {self.payload.key} via "
                               f"{cfg.zenoh_endpoint} within {cfg.connect_timeout_s:g} s")
            self._heartbeat()
            self._pump(0.1)
        self._say(f"{self.n} vehicles (PX4 quadrotors, sysid 1..{self.n}), payload on "
                  f"{self.payload.key}; sim time {self.latest.t:.3f} s")

    def engage(self) -> None:
        """Stream setpoints, arm, and switch every vehicle to OFFBOARD (PX4's order)."""
        fl = self.fleet
        hover = np.zeros((self.n, 4))
        hover[:, 3] = (self.ctrl.m_q_hat + self.ctrl.m_p_hat / self.n) * self.ctrl.g
        for _ in range(5):
            # stamped one ms before the newest state: never mistaken for a lockstep answer
            fl.send_attitude_targets(self._boot_ms() - 1, hover, self.max_thrust)
            self._pump(0.0 if self.cfg.lockstep else 0.01)
        for what, res in (("arm", fl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,))),
                          ("OFFBOARD", fl.set_mode(px4.OFFBOARD))):
            bad = {i + 1: r for i, r in res.items() if r != M.MAV_RESULT_ACCEPTED}
            if bad:
                raise GcsError(f"{what} refused or unanswered (vehicle: MAV_RESULT): {bad}")
        if self.control_start_us is None:
            self.control_start_us = self.latest.t_us
        self._say(f"armed, OFFBOARD at sim time {self.latest.t:.3f} s")

    # ------------------------------------------------------------------ I/O
    def _boot_ms(self) -> int:
        return self.latest.t_us // 1000 if self.latest is not None else 0

    def _heartbeat(self) -> None:
        now = time.perf_counter()
        if now >= self._next_hb:
            self.fleet.heartbeat()
            self._next_hb = now + 1.0

    def _pump(self, timeout: float) -> bool:
        """Read MAVLink and Zenoh; True if a newer payload sample arrived."""
        extra = [self.payload.fileno()] if self.payload else []
        if not self.fleet.poll(timeout, extra):  # nothing from Zenoh (MAVLink is handled)
            return False
        newer = False
        for s in self.payload.take():
            if self.latest is None or s.t_us > self.latest.t_us:
                self.latest, self.latest_wall, newer = s, time.perf_counter(), True
            elif s.t_us == self.latest.t_us:
                newer = newer or self.cfg.lockstep  # a repeated lockstep tick needs an answer
        return newer

    # ------------------------------------------------------------------ flying
    def _stale(self, now: float) -> str | None:
        s = self.cfg.stale_s
        if self.latest_wall is None or now - self.latest_wall > s:
            return f"payload stream silent for {now - (self.latest_wall or now):.2f} s"
        for v in self.fleet.vehicles:
            if v.pos_wall is None or now - v.pos_wall > s:
                return f"vehicle {v.sysid} silent for {now - (v.pos_wall or now):.2f} s"
        return None

    def _states_ready(self, t_us: int) -> bool:
        boot = t_us // 1000
        if self.cfg.lockstep:
            return all(v.boot_ms == boot for v in self.fleet.vehicles)
        return all(v.boot_ms >= 0 for v in self.fleet.vehicles)

    def fly(self) -> str:
        """Fly until the mission's end (or a stop request); returns the end status."""
        cfg = self.cfg
        self._wall0 = self._last_tick_wall = time.perf_counter()
        stale_since = None
        wait_note = time.perf_counter() + 2.0
        while not self.stop:
            newer = self._pump(0.05)
            now = time.perf_counter()
            self._heartbeat()
            self._relay_statustexts()
            if not cfg.lockstep:
                why = self._stale(now)
                if why:
                    if stale_since is None:
                        stale_since = now
                        self.counters["stale_events"] += 1
                        self._say(f"{why}: commanding Hold")
                        self.fleet.set_mode(px4.AUTO, px4.AUTO_LOITER)
                    elif now - stale_since > cfg.give_up_s:
                        self._say(f"{why}: giving up after {cfg.give_up_s:g} s")
                        return "lost"
                    continue
                if stale_since is not None:
                    self._say("data fresh again: re-engaging OFFBOARD")
                    stale_since = None
                    self.counters["reengaged"] += 1
                    self.engage()
                    continue
            if self.latest is None or not newer and not self._pending():
                if cfg.lockstep:
                    if now - self._last_tick_wall > cfg.give_up_s:
                        self._say(f"lockstep: no state for sim time {self._next_us() * 1e-6:.3f} s in "
                                  f"{cfg.give_up_s:g} s: giving up")
                        return "lost"
                    if now > wait_note:
                        self._say(f"lockstep: waiting for the state of sim time "
                                  f"{self._next_us() * 1e-6:.3f} s")
                        wait_note = now + 5.0
                continue
            t_us = self.latest.t_us
            if t_us == self.answered_us and self.last_targets is not None:
                self.fleet.send_attitude_targets(t_us // 1000, self.last_targets, self.max_thrust)
                self.counters["resent_ticks"] += 1
                continue
            if not self._states_ready(t_us):
                continue
            if t_us >= self.end_us:
                return "completed"
            self._control(t_us, now)
            wait_note = time.perf_counter() + 2.0
            if cfg.progress and self.counters["ticks"] % 400 == 0:
                self._progress(t_us * 1e-6)
        return "stopped"

    def _relay_statustexts(self) -> None:
        """The vehicles' own words (failsafes, refusals) go to the user as they come."""
        for v in self.fleet.vehicles:
            while v.statustexts:
                self._say(f"vehicle {v.sysid} says: {v.statustexts.popleft()}")

    def _pending(self) -> bool:
        """Lockstep: the newest sample is still unanswered (its vehicle states came later)."""
        return self.latest is not None and self.latest.t_us > self.answered_us

    def _next_us(self) -> int:
        return self.answered_us + self.tick_us if self.answered_us >= 0 else 0

    def _control(self, t_us: int, now: float) -> None:
        s = self.latest
        fl = self.fleet
        quad_p = np.array([v.pos for v in fl.vehicles])
        quad_v = np.array([v.vel for v in fl.vehicles])
        t = t_us * 1e-6
        targets = self.ctrl.update(t, s.position, s.velocity, s.quaternion, quad_p, quad_v)
        fl.send_attitude_targets(t_us // 1000, targets, self.max_thrust)
        sent = time.perf_counter()
        self.latencies.append(sent - self.latest_wall)
        if self.counters["ticks"]:
            self.periods.append(now - self._last_tick_wall)
        self._last_tick_wall = now
        if self.answered_us >= 0 and t_us - self.answered_us > self.tick_us:
            self.counters["missed_ticks"] += (t_us - self.answered_us) // self.tick_us - 1
        self.answered_us = t_us
        self.last_targets = targets.copy()
        self.counters["ticks"] += 1
        self.limited_ticks += int(self.ctrl.tick.limited.any())
        self._record(t_us, quad_p)

    def _record(self, t_us: int, quad_p: np.ndarray) -> None:
        s, tick = self.latest, int(round(t_us / self.tick_us))
        if tick >= self.n_ticks:
            return
        taut = s.tensions > 0.0
        if self._slack_prev is not None:
            new = int(np.count_nonzero(self._slack_prev & ~taut))
            self.slack["events"] += new
            if t_us * 1e-6 >= self._transient_s():
                self.slack["after_transient"] += new
        self._slack_prev = taut
        if not self.flog.wants(tick):
            self.flog.record_fast(tick, t_us * 1e-6, s.position)
            return
        fl = self.fleet
        attach = s.position + self.ctrl.attach_body @ quat_to_matrix(s.quaternion).T
        rotors = np.array([np.mean(v.rotor_speeds) for v in fl.vehicles])
        gains = np.array([v.gains for v in fl.vehicles])
        self.flog.record(tick, t_us * 1e-6, s.position, s.quaternion, quad_p, attach, s.tensions, rotors,
                         self.ctrl, gains)

    def _transient_s(self) -> float:
        w = self.mission.windows
        return min(x.t0_s for x in w) if w else 0.0

    def _progress(self, t: float) -> None:
        show_progress(t, self.mission.duration_s, f", {time.perf_counter() - self._wall0:5.1f} s wall")

    # ------------------------------------------------------------------ the end
    def finish(self, status: str) -> None:
        """Leave the fleet in Hold (and force-disarm it if asked); answers are reported, not fatal."""
        if self.cfg.progress and self.latest is not None:
            self._progress(self.latest.t)
            sys.stderr.write("\n")
        res = self.fleet.set_mode(px4.AUTO, px4.AUTO_LOITER)
        held = [i + 1 for i, r in res.items() if r == M.MAV_RESULT_ACCEPTED]
        self._say(f"{status}; Hold accepted by vehicle(s) {held}")
        if self.cfg.at_end == "disarm":
            res = self.fleet.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196))
            self._say(f"force-disarm: {{vehicle: MAV_RESULT}} = { {i + 1: r for i, r in res.items()} }")
        self.status = status

    def summary(self) -> dict:
        wall = time.perf_counter() - self._wall0 if self._wall0 else 0.0
        nominal = self.tick_us * 1e-6
        per = np.asarray(self.periods)
        if self.cfg.lockstep and per.size:
            nominal = float(np.median(per))  # as fast as both sides go: jitter about the median
        lat = np.asarray(self.latencies)
        pos = self.flog.fast_pos[: self.flog.fast_rows]
        finite = bool(np.isfinite(pos[~np.isnan(pos).any(axis=1)]).all())
        counters = {
            "slack_events": self.slack["events"],
            "slack_events_after_transient": self.slack["after_transient"],
            "qp_fallbacks": self.ctrl.qp_fallbacks,
            "saturation_s": None,  # only the simulator knows (quadlift fly merges it in)
            "tilt_or_thrust_limited_s": self.limited_ticks / self.mission.rates.ground_hz,
            "final_gains": {"payload": self.ctrl.gains_p.tolist(),
                            "formation": self.ctrl.gains_f.tolist(),
                            "attitude": [v.gains.tolist() for v in self.fleet.vehicles]},
            "transport": "mavlink+zenoh",
            "clock": "lockstep" if self.cfg.lockstep else "realtime",
            "status": self.status,
            "control_start_s": None if self.control_start_us is None else self.control_start_us * 1e-6,
            "loop_jitter_p99_ms": float(np.percentile(np.abs(per - nominal), 99) * 1e3) if per.size else None,
            "loop_period_median_ms": float(np.median(per) * 1e3) if per.size else None,
            "latency_median_ms": float(np.median(lat) * 1e3) if lat.size else None,
            "latency_p99_ms": float(np.percentile(lat, 99) * 1e3) if lat.size else None,
            **self.counters,
            "link_counters": dict(self.fleet.link_counters()),
            "payload_counters": dict(self.payload.counters) if self.payload else {},
        }
        return summarize(self.mission, self.kind, self.flog, wall, finite, counters)

    def _close_files(self) -> None:
        if self.tlog is not None:
            self.tlog.close()

    def close(self) -> None:
        if self.payload is not None:
            self.payload.close()
        self.fleet.close()
        self._close_files()
