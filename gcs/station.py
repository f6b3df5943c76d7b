"""The ground station: the paper's ground-side loops flown through MAVLink and Zenoh.

:class:`GroundStation` connects to every vehicle's API/offboard link, checks identity
and parameters, arms, enters OFFBOARD, and then, once per ground tick, feeds the
measured states (vehicles from LOCAL_POSITION_NED, payload from Zenoh) to the same
:class:`~quadlift.control.ground.GroundController` that ``quadlift run`` uses, and
streams SET_ATTITUDE_TARGET to each vehicle. The clock is the simulator's: every
sample carries sim time, and the mission's reference, events and windows are read
on that clock.

* Real time (or any speedup): the station ticks on its own estimate of the simulator's
  clock (:meth:`GroundStation._sim_now_us`), every ground tick, on the newest states
  carried forward: a lost payload sample, or two released together by a jittered link,
  does not cost the vehicles a setpoint.
* Lockstep: the simulator waits for the commands of tick T; the station answers T
  once it has the payload sample of T and every vehicle's LOCAL_POSITION_NED of T,
  and answers again (same commands) if the simulator repeats T.

Stale data (real time only): when the payload stream or a vehicle is silent for
``stale_s`` wall seconds, the station stops commanding, sends every vehicle to Hold
(AUTO.LOITER) and says so; when all data is fresh again it re-engages OFFBOARD and
flies on. Silent for ``give_up_s``: the flight ends with status "lost".
See docs/GCS.md.
"""

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.gcs.fleet_link import FleetLink
from quadlift.gcs.payload_sub import PayloadSubscriber
from quadlift.gcs.payload_vehicle import PayloadVehicle, flown_route, route_mission_items
from quadlift.gcs.row_pub import RowPublisher
from quadlift.mavlink_bridge import px4
from quadlift.mavlink_bridge.ports import api_port
from quadlift.mavlink_bridge.tlog import TlogWriter

from quadlift.control.align import CommandHistory, predict_attitude
from quadlift.control.clock import EASE_S, MissionClock, joined_text, take_over, take_over_summary
from quadlift.control.loss import HEARD_WITHIN_S, LossWatch, TargetHistory, respond, tilt_errors
from quadlift.control.registry import make_controller
from quadlift.envelope import Envelope, lowest_and_steepest
from quadlift.flightlog import FlightLog
from quadlift.metrics import summarize
from quadlift.progress import show as show_progress

UNUSED_STREAMS = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                  M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_ATTITUDE_TARGET)
PX4 = M.MAV_AUTOPILOT_PX4
QUAD = M.MAV_TYPE_QUADROTOR


#: Hz of each vehicle's ATTITUDE_QUATERNION: the loss watch's evidence (the thrust axis it flies
#: against the one it was sent; quadlift.control.loss), judged over 50 ms
ATTITUDE_HZ = 50.0
CLOCK_RESET_S = 0.1  # s of sim time: a sample this much later than the clock estimate resets it
RESUME_SEARCH_S = (-1.0, 3.0)  # where on the path, from the pause, a resume looks for the payload


class GcsError(Exception):
    """The flight cannot start or go on (no vehicles, wrong identity, refused command)."""


#: an operator's orders (gcs.payload_vehicle's requests) as the station says them
ORDER_NAMES = {"hold": "Hold", "resume": "Mission", "goto": "Go-to", "rtl": "Return", "land": "Land",
               "set": "parameter"}


@dataclass
class GcsConfig:
    bind: str = "127.0.0.1"
    local_base: int = 14540  # vehicle i's API link arrives on api_port(local_base, i)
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
    give_up_s: float = 10.0  # seconds of stale data (or of nothing to answer) before the flight is abandoned
    progress: bool = True
    speedup: float = 1.0  # the simulator's sim seconds per wall second (real-time clock modes)
    predict: bool = True  # carry states forward to the time the command acts (control.align)
    command_timeout_s: float = 0.15  # a request unanswered this long is sent again (> a radio round trip)
    command_tries: int = 25  # sends per request before it counts as unanswered
    # MAVLink 2 signing on every vehicle link and the payload vehicle's (mavlink_bridge.signing)
    sign_passphrase: str | None = None
    gcs_host: str = "127.0.0.1"  # where the payload vehicle sends until a ground station talks to it
    gcs_port: int = 14550  # ... on this port (QGroundControl listens there)
    payload_port: int = 18620  # the payload vehicle's own port (past the vehicles' 18570 + i, clear of
    #                            every vehicle port of fleets whose port offsets differ by hundreds)
    payload_sysid: int = 100  # the payload vehicle's MAVLink system id (gcs.payload_vehicle)
    await_mission_s: float = 0.0  # > 0: wait this long on the ground for a mission uploaded and started


class GroundStation:
    def __init__(self, mission, kind: str | None, cfg: GcsConfig):
        self.mission, self.cfg = mission, cfg
        self.kind = kind or mission.controller.kind
        self.n = mission.vehicle_count
        self._set_mission(mission)
        self._warm_up()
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
                                   on_frame=hook, sign_passphrase=cfg.sign_passphrase)
        except OSError as e:
            self._close_files()
            raise GcsError(f"cannot bind the vehicle links on {cfg.bind}:{cfg.local_base}.."
                           f"{api_port(cfg.local_base, self.n - 1)}: {e.strerror}") from None
        self.payload = self._rows = None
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
                         "reengaged": 0, "clock_resets": 0}
        self.slack = {"events": 0, "after_transient": 0}
        self._slack_prev = None
        self.limited_ticks = 0
        self._next_hb = -math.inf
        self._wall0 = None
        self._t_prev_us = None
        self._last_period_wall = None
        self._beat_mode = False  # an impaired lockstep simulator's clock records drive the ticks
        self.beat_us = -1
        self._clock_us = -1  # newest clock record (impaired lockstep)
        self._hold = self._offboard = None
        self._stale_since = None  # station clock when the data went stale (it holds the fleet)
        # The mission's clock pauses while the fleet holds and eases back in (control.clock)
        self._held_from_us = -1  # the last tick controlled before the hold (-1: none yet)
        self.clock = MissionClock(EASE_S)
        self._t_mission = 0.0  # the mission time of the last control tick
        self._resume = False  # the next control tick is the first after a hold
        self._take_over = False  # the next control tick is the first of all (take_over)
        self._joined = None  # (route time, distance) where the payload joined its route
        self._shift_s = 0.0  # sim time less mission time at the last control tick
        self._next_offboard = -math.inf
        self._hb_seen = [0] * self.n
        self._hb_checked = -1  # FleetLink.heartbeats when modes were last looked at
        self._hover, self._next_hover = None, 0.0
        self._deadline = math.inf
        self.reason = None
        self.held: list[int] = []
        self._quad_m = np.zeros((self.n, 3))
        self._age_p: list[float] = []
        self._age_q: list[float] = []
        self._history = CommandHistory(self.n + 1)  # what the station commanded (control.align)
        self._delays: list[float] = []  # TIMESYNC delay samples, s of sim time (_delay_us)
        self._delay_est_us = 0
        self._logged_us = -1  # sim time of the newest payload sample logged
        self._said_behind = False
        self._arrived = 0  # newer payload samples that arrived while flying
        self._clock_marks = np.full(64, -np.inf)  # sample sim s - speedup * arrival wall s (real time)
        self._n_marks = 0
        self._lags = np.zeros(64)  # how much later than the least delayed one a sample arrived, sim s
        self._flying = False
        self.vehicle = None  # the payload as a MAVLink system (gcs.payload_vehicle), once connected
        self._next_serve = 0.0
        self._operator: list[tuple] = []  # the payload vehicle's orders, for the next tick (_operate)
        self.operator_orders: list[dict] = []  # what was ordered, when, in which phase, and done or not
        self.lost_events: list[dict] = []
        self._lost_reason = None  # the loss the others cannot fly on without
        self._set_down = False  # ... after which the payload is being set down where it was
        self._releases: list = []  # the lost vehicles' gripper release and termination, retried
        self._phases_said = 0

    # ------------------------------------------------------------------ setup
    def _set_mission(self, mission) -> None:
        """What flies a mission: the controller (wrapped in the operation's phases when the
        mission has one), its clock, log, envelope and loss watch. Called again, before the
        first tick, when a mission uploaded to the payload vehicle replaces the file's route."""
        self.mission = mission
        self.ctrl = make_controller(mission, self.kind)
        self.op = self.ctrl if mission.operation.enabled else None  # from the ground and back
        self._dt = self.ctrl.dt
        self.tick_us = int(round(1e6 / mission.rates.ground_hz))
        self.end_us = int(round(mission.duration_s * 1e6))
        self.n_ticks = int(round(mission.duration_s * mission.rates.ground_hz))
        self.flog = FlightLog(mission, self.n_ticks, mission.rates.ground_hz, self.cfg.log_hz)
        self._env = Envelope(mission, self.ctrl.attach_body)
        # vehicles that stop flying their setpoints (quadlift.control.loss)
        self.losses = LossWatch(self.n, mission.safety.check_time(mission) or 0.0)
        self._sent = TargetHistory(self.n)  # what each vehicle was told to fly, by when (its tilt error)
        self._tilt_err = np.zeros(self.n)

    def _warm_up(self) -> None:
        """Compile (or load) the controller's kernels on a throwaway copy, before connecting:
        a first compile takes seconds, which a lockstep simulator would wait out tick 0 for
        and a real-time fleet would fly without its ground station."""
        m, ctl = self.mission, make_controller(self.mission, self.kind)
        p0 = np.asarray(m.initial.payload_position_m, float)
        quads = (p0 + np.asarray(m.payload.attachments_m, float)
                 + np.asarray(m.formation.desired_directions()) * m.cables.rest_length_m)
        ctl.update(0.0, p0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), quads, np.zeros((self.n, 3)))
        t0 = time.perf_counter()
        for k in range(50):
            ctl.update(k * ctl.dt, p0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), quads,
                       np.zeros((self.n, 3)))
        self._update_ms = (time.perf_counter() - t0) / 50 * 1e3
        lowest_and_steepest(quads, p0, np.array([1.0, 0.0, 0.0, 0.0]), ctl.attach_body)  # compile

    def _say(self, text: str) -> None:
        sys.stderr.write(f"\rgcs: {text}\n")
        sys.stderr.flush()

    def _alarm(self, text: str, severity: int = M.MAV_SEVERITY_WARNING) -> None:
        """A fault, or the flight's end: said, and sent as the payload vehicle's STATUSTEXT, so a
        ground station's operator reads it where the payload is (the vehicles' own words they
        see from the vehicles themselves)."""
        self._say(text)
        if self.vehicle is not None:
            self.vehicle.statustext(text, severity)

    def connect(self) -> None:
        """Heartbeats, identity, parameters, telemetry rates, and the payload stream.

        Every request is retransmitted (gcs.fleet_link.PendingCommand) while the station
        keeps the link alive; the whole sequence is bounded by ``connect_timeout_s``."""
        cfg, fl = self.cfg, self.fleet
        self._deadline = time.perf_counter() + cfg.connect_timeout_s
        while not all(v.heartbeat for v in fl.vehicles):
            if time.perf_counter() > self._deadline or self.stop:
                missing = [v.sysid for v in fl.vehicles if v.heartbeat is None]
                ports = ", ".join(str(api_port(cfg.local_base, s - 1)) for s in missing)
                refused = {s: fl.links[s - 1].stats["unsigned_refused"]
                           + fl.links[s - 1].stats["bad_signature"] for s in missing}
                if any(refused.values()):
                    raise GcsError(f"vehicle(s) {[s for s, k in refused.items() if k]} send MAVLink that is "
                                   "unsigned or signed with another key; signing is on here: give the "
                                   "simulator the same key (--sign-key FILE or QUADLIFT_SIGNING_KEY)")
                raise GcsError(f"no HEARTBEAT from vehicle(s) {missing} on UDP {cfg.bind} ports "
                               f"{ports} within {cfg.connect_timeout_s:g} s")
            self._keep_alive()
            fl.poll(0.05)
        for v in fl.vehicles:
            hb = v.heartbeat
            if hb.autopilot != PX4 or hb.type != QUAD:
                raise GcsError(f"vehicle {v.sysid}: autopilot {hb.autopilot}, type {hb.type}; this "
                               f"ground station flies PX4 ({PX4}) quadrotors ({QUAD})")
        names = ["MAV_SYS_ID", "QL_MAX_THRUST", "COM_OF_LOSS_T"]
        pend = fl.start_params(names, self._clock(), **self._retry)
        self._await([pend], "parameters")
        for i, p in enumerate(pend.values()):
            missing = set(names) - set(p)
            if missing:
                raise GcsError(f"vehicle {i + 1}: no answer for parameter(s) {sorted(missing)} after "
                               f"{self.cfg.command_tries} tries")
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
                   (M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, cfg.log_hz),
                   (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, min(ATTITUDE_HZ, ground_hz))]
        streams += [(mid, 0) for mid in UNUSED_STREAMS]
        for mid, hz in streams:  # one at a time: a COMMAND_ACK names only the command, not which one
            pend = fl.set_interval(mid, hz, self._clock(), **self._retry)
            self._await([pend], "message intervals")
            if bad := pend.refused():
                raise GcsError(f"SET_MESSAGE_INTERVAL {mid} at {hz:g} Hz refused or unanswered: {bad}")
        try:
            self.payload = PayloadSubscriber(cfg.fleet or self.mission.name, cfg.zenoh_endpoint)
            self._rows = RowPublisher(self.payload.session, cfg.fleet or self.mission.name)
        except Exception as e:  # noqa: BLE001  zenoh raises its own error types
            raise GcsError(f"cannot open a Zenoh session to {cfg.zenoh_endpoint}: {e}") from None
        self.flog.on_row = self._publish_row
        while self.latest is None:
            if time.perf_counter() > self._deadline or self.stop:
                raise GcsError(f"no payload state on Zenoh key {self.payload.key} via "
                               f"{cfg.zenoh_endpoint} within {cfg.connect_timeout_s:g} s")
            self._keep_alive()
            self._pump(0.05)
        self._open_payload_vehicle()
        self._say(f"{self.n} vehicles (PX4 quadrotors, sysid 1..{self.n}), payload on "
                  f"{self.payload.key}; sim time {self.latest.t:.3f} s; the payload is MAVLink "
                  f"system {cfg.payload_sysid} on UDP {cfg.gcs_port}")
        if not cfg.lockstep:
            self._say_budget()

    def _open_payload_vehicle(self) -> None:
        cfg = self.cfg
        hook = (lambda buf, _out: self.tlog.write(buf)) if self.tlog else None
        try:
            self.vehicle = PayloadVehicle(self.mission, cfg.bind, cfg.payload_port, cfg.gcs_host,
                                          cfg.gcs_port, cfg.payload_sysid, on_frame=hook,
                                          uid=px4.uid_for(cfg.payload_sysid))
        except OSError as e:
            raise GcsError(f"cannot bind the payload vehicle's port {cfg.bind}:{cfg.payload_port}: "
                           f"{e.strerror}") from None
        if cfg.sign_passphrase is not None:  # it takes orders (Land, go-to, parameters): as the vehicles do
            self.vehicle.link.enable_signing(cfg.sign_passphrase)
        if not cfg.await_mission_s:
            self.vehicle.load(route_mission_items(self.mission))

    def _serve_payload_vehicle(self) -> None:
        """The payload vehicle's state, phase and requests, every 10 ms of wall time."""
        now = time.perf_counter()
        if self.vehicle is None or now < self._next_serve:
            return
        self._next_serve = now + 0.01
        s = self.latest
        if s is not None:
            phase = (None if self.control_start_us is None  # waiting on the ground: Hold
                     else self.op.phase if self.op is not None else "route")
            armed = any(v.heartbeat is not None and v.heartbeat.base_mode & px4.SAFETY_ARMED
                        for v in self.fleet.vehicles)
            self.vehicle.update(s.t, s.position, s.velocity, s.quaternion, phase, armed)
        self.vehicle.serve(now)
        self._operator += self.vehicle.requests
        self.vehicle.requests.clear()

    def await_mission(self) -> None:
        """With ``await_mission_s``: on the ground, disarmed, until a ground station uploads a
        mission to the payload vehicle and starts it (MAV_CMD_MISSION_START, or AUTO.MISSION);
        then that mission replaces the file's route. Bounded by ``await_mission_s``."""
        cfg = self.cfg
        if not cfg.await_mission_s:
            return
        self._say(f"waiting up to {cfg.await_mission_s:g} s for a mission uploaded to system "
                  f"{cfg.payload_sysid} and started")
        end = time.perf_counter() + cfg.await_mission_s
        while not self.vehicle.start_asked:
            if self.stop:
                raise GcsError("stopped while waiting for a mission")
            if time.perf_counter() > end:
                raise GcsError(f"no mission uploaded to system {cfg.payload_sysid} and started within "
                               f"{cfg.await_mission_s:g} s")
            self._keep_alive()
            self._pump(0.02)
        r = self.vehicle.route
        self._set_mission(flown_route(self.mission, r))
        self.flog.on_row = self._publish_row
        self._say(f"mission started: {len(self.vehicle.missions.items)} items, {len(r.points)} route points "
                  f"over {r.route_s:.1f} s, set down at ({r.setdown_xy[0]:.2f}, {r.setdown_xy[1]:.2f}) m")

    @property
    def _retry(self) -> dict:
        return {"timeout_s": self.cfg.command_timeout_s, "tries": self.cfg.command_tries}

    def _say_budget(self) -> None:
        """At a speed-up, say what a tick leaves the station (it answers the newest sample)."""
        x = self.cfg.speedup
        per_tick_ms = self.tick_us * 1e-3 / x
        self._say(f"clock: speedup {x:g}, a tick every {per_tick_ms:.2f} ms wall; the controller alone "
                  f"takes {self._update_ms:.3f} ms; missed ticks are integrated over and reported")

    def engage(self) -> None:
        """Stream setpoints, arm, and switch every vehicle to OFFBOARD (PX4's order)."""
        fl = self.fleet
        self._hover = np.zeros((self.n, 4))
        if self.op is None:  # in the air: level, hover thrust; on the ground: idle
            self._hover[:, 3] = (self.ctrl.m_q_hat + self.ctrl.m_p_hat / self.n) * self.ctrl.g
        self._deadline = time.perf_counter() + self.cfg.connect_timeout_s
        for _ in range(5):
            self._stream_hover()
            self._pump(0.0 if self.cfg.lockstep else 0.01)
        for what, cmd, params in (("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
                                  ("OFFBOARD", M.MAV_CMD_DO_SET_MODE,
                                   (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4.OFFBOARD, 0))):
            pend = fl.start_command(cmd, params, None, self._clock(), **self._retry)
            self._await([pend], what)
            if bad := pend.refused():
                self._relay_statustexts()  # the vehicles' reasons ("Arming denied: ...") first
                if self.op is not None:
                    self._stand_down([i for i in range(self.n) if i + 1 not in bad])
                raise GcsError(f"{what} refused or unanswered (vehicle: MAV_RESULT): {bad}"
                               + ("; the payload stays on the ground, the other vehicles are disarmed"
                                  if self.op is not None else ""))
        if self.control_start_us is None:
            self.control_start_us = self.latest.t_us
            self._hand_over()
            self._take_over = True
        self._hb_seen = [v.hb_count for v in fl.vehicles]  # modes are judged on heartbeats after this
        self._say(f"armed, OFFBOARD at sim time {self.latest.t:.3f} s")

    def _hand_over(self) -> None:
        """Tell the controller what the vehicles carry as it takes over (GroundControl.engage):
        each one's thrust from its reported rotor speeds (the airframe's c_T w^2 per rotor)
        and its attitude; without both from every vehicle, it starts from its nominal masses."""
        vs = self.fleet.vehicles
        w = np.array([v.rotor_speeds for v in vs])
        q = np.array([v.q for v in vs])
        if not (np.isfinite(w).all() and np.isfinite(q).all()):
            self._say("no rotor speeds or attitude from every vehicle yet: the controller starts "
                      "from its nominal masses")
            return
        self.ctrl.engage(self.mission.vehicle.thrust_coeff * (w**2).sum(axis=1), q)

    def _await(self, pendings, what: str) -> None:
        """Service requests until all are answered or spent, keeping the link alive; bounded."""
        while not all(p.service(self._clock()) for p in pendings):
            if time.perf_counter() > self._deadline or self.stop:
                raise GcsError(f"{what}: no complete answer within {self.cfg.connect_timeout_s:g} s")
            self._keep_alive()
            self._pump(0.01)

    def _keep_alive(self) -> None:
        """Before control: heartbeats and, once the payload is seen, a hover setpoint stream
        (PX4 accepts OFFBOARD only while setpoints stream; retries must not starve it)."""
        self._heartbeat()
        self._serve_payload_vehicle()
        if self.latest is not None and self._hover is not None:
            now = time.perf_counter()
            if now >= self._next_hover:
                self._stream_hover()
                self._next_hover = now + 0.05

    def _stream_hover(self) -> None:
        # stamped one ms before the newest state: never mistaken for a lockstep answer
        self.fleet.send_attitude_targets(self._boot_ms() - 1, self._hover, self.max_thrust)

    # ------------------------------------------------------------------ I/O
    def _boot_ms(self) -> int:
        return self.latest.t_us // 1000 if self.latest is not None else 0

    def _clock(self) -> float:
        """The station's clock for retries and heartbeats: sim seconds once an impaired
        lockstep flight runs (deterministic), wall seconds otherwise."""
        if self._beat_mode and self.beat_us >= 0:
            return self.beat_us * 1e-6
        return time.perf_counter()

    def _heartbeat(self, t_us: int | None = None) -> None:
        """HEARTBEAT and a TIMESYNC request every 0.5 s of the station's clock. In an impaired
        lockstep flight they go out as tick ``t_us`` is answered, stamped with it (the
        vehicles' answers then measure the uplink delay in ticks, deterministically)."""
        if self._beat_mode and self.beat_us >= 0 and t_us is None:
            return
        now = self._clock()
        if now >= self._next_hb:
            self.fleet.heartbeat()
            self.fleet.timesync(t_us * 1000 if t_us is not None else int(now * 1e9))
            self._next_hb = now + 0.5

    def _pump(self, timeout: float) -> bool:
        """Read MAVLink and Zenoh; True if a newer payload sample arrived."""
        extra = [self.payload.fileno()] if self.payload else []
        if not self.fleet.poll(timeout, extra):  # nothing from Zenoh (MAVLink is handled)
            return False
        newer = False
        samples, clocks = self.payload.take()
        for s in samples:
            if self.latest is None or s.t_us > self.latest.t_us:
                self.latest, self.latest_wall, newer = s, time.perf_counter(), True
                self._arrived += self._flying
                self._mark_clock(s.t_us)
            elif s.t_us == self.latest.t_us:
                newer = newer or self.cfg.lockstep  # a repeated lockstep tick needs an answer
        for t_us in clocks:
            self._beat_mode = self.cfg.lockstep
            if t_us > self._clock_us:
                self._clock_us, newer = t_us, True
        return newer

    # ------------------------------------------------------------------ flying
    def _sim_now_us(self, wall: float) -> float:
        """Real time: the simulator's clock as the station can know it, from the least delayed
        of the latest 64 payload samples (sample time + speedup x wall time since it arrived).
        A lower bound by the downlink's smallest delay, which the uplink horizon covers; over
        a window, so it follows a simulator that fell behind its own pace."""
        return (float(self._clock_marks.max()) + self.cfg.speedup * wall) * 1e6

    def _mark_clock(self, t_us: int) -> None:
        """A newer payload sample arrived (real time): a mark for the clock estimate. A sample
        later than the estimate's least delayed one by over CLOCK_RESET_S of sim time is no
        jitter: the simulator stood still or slowed (a stopped process, a loaded machine), and
        the estimate starts again from it (ticks answered ahead of it are given back)."""
        if self.cfg.lockstep:
            return
        mark = t_us * 1e-6 - self.cfg.speedup * self.latest_wall
        lag = float(self._clock_marks.max()) - mark if self._n_marks else 0.0
        if lag > CLOCK_RESET_S:
            self._clock_marks[:] = -np.inf
            self._n_marks = 0
            self.answered_us = min(self.answered_us, t_us - self.tick_us)
            self.counters["clock_resets"] += 1
            lag = 0.0
        self._clock_marks[self._n_marks % self._clock_marks.size] = mark
        self._n_marks += 1
        self._lags[self._n_marks % self._lags.size] = lag

    def _wait_s(self, wall: float) -> float:
        """How long the loop may sleep in poll: until the station's next tick in real time."""
        if self.cfg.lockstep or not self._flying or self._n_marks == 0:
            return 0.05
        next_us = max(self.answered_us, 0) + self.tick_us
        return min(max((next_us - self._sim_now_us(wall)) * 1e-6 / self.cfg.speedup, 0.0), 0.05)

    def _stale(self, now: float, t_us: int) -> str | None:
        """Why the data is too old to fly on, or None. Impaired lockstep: by the sim time of tick
        ``t_us`` (deterministic); otherwise by wall time since the newest sample arrived."""
        vs = self.fleet.vehicles
        if self._beat_mode:
            ages = [(t_us - self.latest.t_us) * 1e-6, *((t_us * 1e-3 - v.boot_ms) * 1e-3 for v in vs)]
        else:
            ages = [now - self.latest_wall, *(now - (v.pos_wall or -math.inf) for v in vs)]
        for age, what in zip(ages, ["payload stream", *(f"vehicle {v.sysid}" for v in vs)], strict=True):
            if age > self.cfg.stale_s:
                return f"{what} silent for {age:.2f} s"
        return None

    def _due(self) -> int | None:
        """Sim time (us) of the tick to answer now, or None.

        Impaired lockstep: the newest clock record, once every vehicle's SYSTEM_TIME of that
        tick is in (all the tick delivered came before them). Lockstep: the newest payload
        sample, once every vehicle's state of that tick is in. Real time: the tick the
        station's estimate of the simulator's clock is in, when it is new and every vehicle
        has been heard."""
        if self._beat_mode:
            t_us = self._clock_us
            if t_us <= self.beat_us or not all(v.clock_ms == t_us // 1000 for v in self.fleet.vehicles):
                return None
            return t_us
        if not self.cfg.lockstep:
            if self._n_marks == 0 or not all(v.boot_ms >= 0 for v in self.fleet.vehicles):
                return None
            t_us = int(self._sim_now_us(time.perf_counter()) // self.tick_us) * self.tick_us
            return t_us if t_us > self.answered_us else None
        t_us = self.latest.t_us
        if t_us <= self.answered_us:
            return None
        return t_us if all(v.boot_ms == t_us // 1000 for v in self.fleet.vehicles) else None

    def fly(self) -> str:
        """Fly until the mission's end, the envelope is left, or a stop request; returns the end
        status. Every wait is bounded: ``give_up_s`` without a tick to answer ends it "lost"."""
        self._flying = True
        self._clock_marks[:] = -np.inf  # the clock is judged on samples of the flight (a paused
        self._n_marks = 0               # simulator's clock starts as the station engages)
        try:
            return self._fly()
        finally:
            self._flying = False

    def _fly(self) -> str:
        cfg = self.cfg
        self._wall0 = self._last_tick_wall = time.perf_counter()
        self._stale_since = None
        wait_note = time.perf_counter() + 2.0
        while not self.stop:
            newer = self._pump(self._wait_s(time.perf_counter()))
            now = time.perf_counter()
            self._heartbeat()
            self._serve_payload_vehicle()
            self._relay_statustexts()
            if not self._beat_mode:
                self._service_requests()
            if cfg.lockstep and newer and not self._beat_mode and self.latest.t_us == self.answered_us \
                    and self.last_targets is not None:  # the simulator repeated the tick
                self.fleet.send_attitude_targets(self.answered_us // 1000, self.last_targets, self.max_thrust)
                self.counters["resent_ticks"] += 1
            t_us = self._due()
            if self._beat_mode and t_us is not None:
                if self.beat_us < 0:  # the station's clock turns from wall to sim seconds
                    self._next_hb = self._next_offboard = -math.inf
                    # and the delay is measured in ticks from now on: wall round trips answered
                    # while connecting would make the predictor's horizon depend on the load
                    self._delays.clear()
                    self._delay_est_us = 0
                self.beat_us = t_us
            if t_us is not None and t_us >= self.end_us:
                if self.op is not None and not self.op.finished:
                    self.reason = (f"operation: still in phase {self.op.phase} at the end of the "
                                   f"mission's duration_s")
                    return "diverged"
                return "completed"
            # silence: on sim time at an impaired lockstep tick, on the wall clock in real time
            # (tick or not: a frozen simulator sends none); a perfect lockstep link has none
            if self._beat_mode:
                why = None if t_us is None else self._stale(now, t_us)
            else:
                why = None if cfg.lockstep else self._stale(now, 0)
            if why:
                if self._stale_since is None:
                    self._stale_since = self._clock()
                    self._held_from_us = self.answered_us
                    self.counters["stale_events"] += 1
                    self._alarm(f"{why}: commanding Hold")
                    self._hold = self.fleet.set_mode(px4.AUTO, px4.AUTO_LOITER, None, self._clock(),
                                                     **self._retry)
                    self._offboard = None
                elif self._clock() - self._stale_since > cfg.give_up_s:
                    self._alarm(f"{why}: giving up after {cfg.give_up_s:g} s", M.MAV_SEVERITY_CRITICAL)
                    self.reason = f"{why} (gave up after {cfg.give_up_s:g} s)"
                    if t_us is not None:
                        self._answer_clock(t_us)
                    return "lost"
                if t_us is not None:
                    self._last_tick_wall = now
                    self._answer_clock(t_us)
                continue
            if t_us is None:
                if now - self._last_tick_wall > cfg.give_up_s:
                    self._say(f"no state to answer for {cfg.give_up_s:g} s (next sim time "
                              f"{self._next_us() * 1e-6:.3f} s): giving up")
                    self.reason = f"no state to answer for {cfg.give_up_s:g} s wall"
                    return "lost"
                if cfg.lockstep and now > wait_note:
                    self._say(f"lockstep: waiting for the state of sim time {self._next_us() * 1e-6:.3f} s")
                    wait_note = now + 5.0
                continue
            self._last_tick_wall = now
            wait_note = now + 2.0
            if self._stale_since is not None and self._held_from_us >= 0:
                self._resume = True
            self._control(t_us, now)
            if self._stale_since is not None:  # after the tick's setpoints: PX4 wants a stream
                self._alarm("data fresh again: re-engaging OFFBOARD", M.MAV_SEVERITY_NOTICE)
                # a Hold still being retried (its sends were lost in the outage) would land after
                # the OFFBOARD request and hold the fleet again: measured, 2 s of sim time lost
                self._hold = None
                self._stale_since = None
                self.counters["reengaged"] += 1
                self.losses.rearm()
                self._request_offboard(range(self.n))
            self._answer_clock(t_us)
            if self._lost_reason is not None and not self._set_down:
                self.reason = self._lost_reason
                return "lost"
            if (why := self._envelope(t_us)) is not None:
                self.reason = why
                self._alarm(f"safety envelope left: {why}", M.MAV_SEVERITY_CRITICAL)
                return "diverged"
            if self.op is not None and (end := self._operation_end()) is not None:
                return end
            if cfg.progress and self.counters["ticks"] % 400 == 0:
                self._progress(t_us * 1e-6)
        return "stopped"

    def _resume_time(self, p_p: np.ndarray) -> float:
        """The mission time to resume at after a hold: where on its path the payload now is
        nearest, within RESUME_SEARCH_S of where it paused (the hold carries the payload on:
        0.6 m on the paper's path at 30 s)."""
        paused = self._t_mission
        path = getattr(self.ctrl, "reference", None)  # (t -> p, v, a; GroundController's)
        if path is None or (self.op is not None and not self.op.flying_payload):
            return paused
        times = paused + np.arange(*RESUME_SEARCH_S, 0.02)
        times = times[times >= 0.0]
        far = [float(np.linalg.norm(path(tm)[0] - p_p)) for tm in times]
        return float(times[int(np.argmin(far))]) if far else paused

    def _operate(self, request: tuple, t: float, p_p, v_p) -> None:
        """An operator's order from the payload vehicle (gcs.payload_vehicle), at sim time ``t``:
        Hold (the path eases to a stop where it is), resume (it eases back in; after a go-to or a
        return, the way back to the route first), go-to, return to launch, and Land
        (quadlift.control.operation). Each is said, and kept for the summary."""
        verb, *args = request
        op, tm = self.op, self._t_mission
        if verb == "hold":
            self.clock.pause(t)
            done, what = True, "the path eases to a stop"
        elif verb == "resume":
            done = op is not None and op.rejoin(tm, p_p, v_p, *args)
            what = "back to where the route was left" if done else "the path eases back in"
            done = done or self.clock.paused
        elif verb == "goto":
            done = op is not None and op.go_to(tm, p_p, v_p, *args)
            what = "to ({:.1f}, {:.1f}, {:.1f}) m, then holding there".format(*args[0])
        elif verb == "rtl":
            done = op is not None and op.return_home(tm, p_p, v_p, *args)
            what = "to above the launch point, then setting the payload down there"
        elif verb == "land":
            done = op is not None and op.set_down_now(tm, p_p, v_p)
            what = "setting the payload down below where it is"
        else:  # "set": a parameter the station applies (gcs.payload_vehicle.STATION_PARAMS)
            name, value = args
            what = f"{name} = {value:g}"
            if name == "QL_CABLE_ANG":
                done = self.ctrl.set_cable_scale(value / self.vehicle.angle0_deg)
            else:
                self._env.set_bounds(**{"QL_ENV_ERR": {"payload_error_m": value},
                                        "QL_ENV_CABLE": {"max_cable_angle_deg": value}}[name])
                done = True
        if done and verb != "hold" and self.clock.paused:
            self.clock.resume(t, self.clock.at(t)[0])
        phase = op.phase if op is not None else None
        self.operator_orders.append({"t_s": t, "order": verb if verb != "set" else f"set {what}",
                                     "done": bool(done), "phase": phase})
        name = ORDER_NAMES[verb]
        if done:
            self._say(f"operator: {name} at t = {t:.2f} s: {what}")
        else:
            why = f"{name} not done in phase {phase}" if verb != "set" else f"{what}: this controller cannot"
            self._say(f"operator: {why} (t = {t:.2f} s)")
            self.vehicle.statustext(why, M.MAV_SEVERITY_WARNING)

    def _answer_clock(self, t_us: int) -> None:
        """Impaired lockstep: tell the simulator tick t_us is answered (SYSTEM_TIME, which the
        vehicles ignore), whether or not setpoints went out."""
        if self._beat_mode:
            self._service_requests()
            self._heartbeat(t_us)
            msg = M.MAVLink_system_time_message(0, (t_us // 1000) & 0xFFFFFFFF)
            for link in self.fleet.links:
                link.send(msg)

    def _service_requests(self) -> None:
        """Retransmit what is unanswered; ask vehicles that left OFFBOARD (a failsafe) back."""
        now = self._clock()
        self._releases = [p for p in self._releases if not p.service(now)]
        if self._hold is not None and self._hold.service(now):
            self._hold = None
        if self._offboard is not None and self._offboard.service(now):
            for i in self._offboard.result:  # modes are judged on heartbeats sent after the answer
                self._hb_seen[i] = self.fleet.vehicles[i].hb_count
            self._offboard = None
        if (self._offboard is None and self._hold is None and self._stale_since is None
                and self.control_start_us is not None and self.fleet.heartbeats != self._hb_checked):
            self._hb_checked = self.fleet.heartbeats  # modes change only with a heartbeat
            out = [i for i, v in enumerate(self.fleet.vehicles)
                   if v.heartbeat is not None and v.hb_count > self._hb_seen[i]
                   and v.heartbeat.custom_mode != px4.OFFBOARD_MODE]
            if out and now < self._next_offboard:
                self._hb_checked = -1  # look again once the pause is over
            elif out:
                self._alarm(f"vehicle(s) {[i + 1 for i in out]} left OFFBOARD: asking them back")
                self.counters["reengaged"] += 1
                self.losses.rearm()
                self._request_offboard(out)

    def _request_offboard(self, vehicles) -> None:
        now = self._clock()
        self._offboard = self.fleet.set_mode(px4.OFFBOARD, 0, list(vehicles), now, **self._retry)
        self._next_offboard = now + 2.0

    def _operation_end(self) -> str | None:
        """The phase machine's verdict: "completed" once the fleet landed, "diverged" when a
        phase timed out; None while it runs. Says every phase change as it happens."""
        op = self.op
        while len(op.timeline) > self._phases_said:
            rec = op.timeline[self._phases_said]
            self._say(f"phase {rec.name} from t = {rec.start_s:.2f} s")
            self._phases_said += 1
        if op.failed:
            self.reason = f"operation {op.failed}"
            self._alarm(self.reason, M.MAV_SEVERITY_CRITICAL)
            return "diverged"
        if op.finished and self._lost_reason is not None:  # set down early, landed: still a loss
            self.reason = self._lost_reason
            return "lost"
        return "completed" if op.finished else None

    def _envelope(self, t_us: int) -> str | None:
        """Why the flight left the mission's [safety] envelope this tick, or None (an operation's
        payload bounds hold while the payload controller flies; the altitude floor always)."""
        t = t_us * 1e-6
        s = self.latest
        return self._env.breach(t, t - (self.control_start_us or 0) * 1e-6,
                                float(np.linalg.norm(self.ctrl.tick.error)), s.position, s.quaternion,
                                self._quad_m, self.op is None or self.op.flying_payload)

    def _lose(self, i: int, t: float) -> None:
        """Vehicle i stopped flying its setpoints: when the others can carry the payload without
        it (or, in an operation over a ground, lower it), release its cable (MAV_CMD_DO_GRIPPER)
        and terminate it (a forced disarm: with a motor out it cannot fly, and falls clear once
        its cable is gone) and fly on, or set the payload down where it is; otherwise end the
        flight (the fleet is then held) saying why."""
        s = self.latest
        r = respond(self.mission, self.losses, i, t, self.ctrl, self.op, s.position, s.velocity)
        self.lost_events.append({"t_s": t, "vehicle": i + 1, **r.event})
        if r.reason is not None:
            self._lost_reason = r.reason
            self._set_down = r.released  # the flight goes on to land, then ends lost
        if not r.released:
            return
        self._alarm(f"{r.what}: releasing its cable and terminating it; {r.why}"
                  + ("" if r.carry_on else "; setting the payload down where it is"))
        now = self._clock()
        self._releases += [self.fleet.start_command(M.MAV_CMD_DO_GRIPPER, (1, M.GRIPPER_ACTION_RELEASE),
                                                    [i], now, **self._retry),
                           self.fleet.start_command(M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196), [i], now,
                                                    **self._retry)]
        self._env.drop(i)

    def _relay_statustexts(self) -> None:
        """The vehicles' own words (failsafes, refusals) go to the user as they come."""
        for v in self.fleet.vehicles:
            while v.statustexts:
                self._say(f"vehicle {v.sysid} says: {v.statustexts.popleft()}")

    def _next_us(self) -> int:
        return self.answered_us + self.tick_us if self.answered_us >= 0 else 0

    def _control(self, t_us: int, now: float) -> None:
        """One control tick for sim time ``t_us``: states aligned and carried forward to the time
        the command will act (quadlift.control.align), the controller, the setpoints."""
        s = self.latest
        fl = self.fleet
        quad_m = np.array([v.pos for v in fl.vehicles])  # as measured (logs, envelope)
        quad_v = np.array([v.vel for v in fl.vehicles])
        if self.cfg.lockstep and not self._beat_mode:
            t_act_us = t_us  # a perfect lockstep link: the command acts at the sample's tick
        elif self._beat_mode:
            t_act_us = t_us + self._delay_us()
        else:  # the clock estimate lags the simulator by the least downlink delay, not the median
            lag_us = float(np.median(self._lags[: min(self._n_marks, self._lags.size)])) * 1e6
            t_act_us = t_us + max(int(round(self._delay_us() - lag_us)), 0)
        if not self.cfg.predict:
            t_act_us = t_us
        h_p = (t_act_us - s.t_us) * 1e-6
        h_q = np.array([t_act_us * 1e-3 - v.boot_ms for v in fl.vehicles]) * 1e-3
        if self.cfg.predict:
            t_act = t_act_us * 1e-6
            p, v = self._history.carry(np.vstack([s.position, quad_m]), np.vstack([s.velocity, quad_v]),
                                       t_act - np.append(h_p, h_q), t_act)
            p_p, v_p, quad_p, quad_v = p[0], v[0], p[1:], v[1:]
            q_p = predict_attitude(s.quaternion, s.rate, h_p)
        else:
            p_p, v_p, q_p, quad_p = s.position, s.velocity, s.quaternion, quad_m
        self._age_p.append(h_p)
        self._age_q.append(float(h_q.max()))
        if len(self._age_p) % 200 == 0:  # once a second: the loop delay, for the controller's margins
            self.ctrl.link_delay(float(np.median(self._age_p[-200:])))
        t = t_act_us * 1e-6
        steps = 1
        if self._t_prev_us is not None:
            steps = min(max(int(round((t_act_us - self._t_prev_us) / self.tick_us)), 1), 8)
        self._t_prev_us = t_act_us
        if self._resume:
            self._resume = False
            self.clock.resume(t, self._resume_time(p_p))
        for request in self._operator:
            self._operate(request, t, p_p, v_p)
        self._operator.clear()
        first = self._take_over
        if first:  # control begins: where on its route the payload joins it (control.clock)
            self._take_over = False
            self._joined = take_over(self.clock, self.ctrl.path_at, p_p, t) if self.op is None else None
        t_mission, rate, rate_dot = self.clock.at(t)
        self.ctrl.clock_rate(rate, rate_dot)
        self._t_mission = t_mission
        targets = self.ctrl.update(t_mission, p_p, v_p, q_p, quad_p, quad_v, dt=steps * self._dt)
        if first and self.op is None:
            self._say(joined_text(take_over_summary(self._joined, self.ctrl), t))
        if self.op is None or self.op.flying_payload:
            heard = (h_q <= HEARD_WITHIN_S).tolist()  # (an unheard vehicle's state is extrapolated)
            flown = self._sent.in_force([v.q_ms * 1e-3 for v in fl.vehicles])
            tilt_errors(np.array([v.q for v in fl.vehicles]), flown, self._tilt_err)
            for i in self.losses.update(t, self.ctrl.tick.formation_error, self._tilt_err, heard):
                self._lose(i, t)  # on sim time, as the in-process runner and the faults
        route0 = 0.0
        if self.op is not None:
            self.op.observe_tensions(t_mission, s.tensions)
            route0 = self.op.route_zero_s
            self.flog.window_offset = self.op.route_start_s or 0.0  # the windows on route time
        self._shift_s = t - t_mission  # how far the mission's clock is behind the sim's
        self.flog.ref_shift = self._shift_s + route0
        if self.cfg.predict and t_act_us != t_us:
            self._history.add(t, self.ctrl.accelerations(p_p, quad_p))
        fl.send_attitude_targets(t_us // 1000, targets, self.max_thrust)
        self._sent.add(t, targets)
        sent = time.perf_counter()
        self.latencies.append(sent - self.latest_wall)
        if self.counters["ticks"]:
            self.periods.append(now - self._last_period_wall)
        self._last_period_wall = now
        if self.answered_us >= 0 and t_us - self.answered_us > self.tick_us:
            self.counters["missed_ticks"] += (t_us - self.answered_us) // self.tick_us - 1
        self.answered_us = t_us
        self.last_targets = targets.copy()
        self.counters["ticks"] += 1
        self.limited_ticks += int(self.ctrl.tick.limited.any())
        self._quad_m = quad_m
        self._record(quad_m)
        self._keeping_up(t_us)

    def _delay_us(self) -> int:
        """How long after its sample tick a command acts, from the TIMESYNC answers: impaired
        lockstep, the uplink delay (the tick the vehicle stamped minus the tick we sent at, exact);
        real time, the round trip on the wall clock scaled to sim time by the speed-up (a
        symmetric link). The median of the latest 64, updated as answers arrive."""
        new = False
        for v in self.fleet.vehicles:
            while v.timesync:
                ts1, tc1, wall = v.timesync.popleft()
                if self._beat_mode:
                    d = (tc1 // 1000 - ts1 // 1000) * 1e-6
                else:
                    d = (wall - ts1 * 1e-9) * self.cfg.speedup
                if 0.0 <= d < 10.0:  # not an answer to a request of another clock (connecting)
                    self._delays.append(d)
                    new = True
        if new:
            est = float(np.median(self._delays[-64:])) * 1e6
            if self._beat_mode:  # whole ticks: the simulator delivers on ticks
                est = round(est / self.tick_us) * self.tick_us
            self._delay_est_us = int(round(est))
        return self._delay_est_us

    def _answer_stats(self) -> tuple[float, float]:
        """(fraction of the ground ticks since control began that were answered, new payload
        samples per answered tick). In real time the station ticks on its own clock, so only a
        station too slow for its speed-up lowers the first; a lossy link lowers the second."""
        span = (self.answered_us - self.control_start_us) / self.tick_us + 1
        return self.counters["ticks"] / span, self._arrived / max(self.counters["ticks"], 1)

    def _keeping_up(self, t_us: int, final: bool = False) -> None:
        """Say once, after 2 s of sim time (or at the end of a shorter flight), if the station
        answers fewer than 95 % of its ticks (real time: a tick it reaches late is skipped, its
        interval integrated over)."""
        if self._said_behind or self.control_start_us is None or not self.counters["ticks"] \
                or (t_us - self.control_start_us < 2e6 and not final):
            return
        if (behind := self._behind()) is not None:
            self._say(f"cannot keep up {behind}; missed ticks are integrated over")
        self._said_behind = True

    def _behind(self) -> str | None:
        """In real time, how far a station answering fewer than 95 % of its ticks is behind; else None."""
        if self.cfg.lockstep or self.control_start_us is None or not self.counters["ticks"]:
            return None
        rate, _ = self._answer_stats()
        if rate >= 0.95:
            return None
        hz = self.mission.rates.ground_hz
        return (f"at speedup {self.cfg.speedup:g}: control at {rate * hz:.0f} of {hz:g} Hz sim "
                f"({rate:.0%} of the ticks)")

    def _record(self, quad_p: np.ndarray) -> None:
        """Log the newest payload sample at its own time (behind a delayed link, the tick's
        states are older than the tick: the error is the payload's, when it was measured)."""
        s = self.latest
        t_us = s.t_us
        tick = int(round(t_us / self.tick_us))
        if tick >= self.n_ticks or t_us <= self._logged_us:  # each sample once (a lost one is reused)
            return
        self._logged_us = t_us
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
        rotors = np.array([np.mean(v.rotor_speeds) for v in fl.vehicles])
        gains = np.array([v.gains for v in fl.vehicles])
        quats = np.array([v.q for v in fl.vehicles])
        self.flog.record(tick, t_us * 1e-6, s.position, s.quaternion, quad_p, quats, s.tensions, rotors,
                         self.ctrl, gains)

    def _publish_row(self, r: int) -> None:
        """The log row just recorded, for viewers (``quadlift view``), with the phase and which
        vehicles still carry their cables."""
        lost = self.losses.lost
        self._rows.put(self.flog.row(r), self.op.phase if self.op is not None else None,
                       [0.0 if i in lost else 1.0 for i in range(self.n)])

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
        self._keeping_up(self.answered_us, final=True)
        severity = M.MAV_SEVERITY_INFO if status == "completed" else M.MAV_SEVERITY_CRITICAL
        if self.reason and status != "completed" and (behind := self._behind()) is not None:
            self.reason += f"; the station could not keep up {behind}: fly slower, or in --lockstep"
        if self.reason:
            self._alarm(f"{status}: {self.reason}", severity)
        if self.op is not None and self.op.finished:
            self.status = self._land_and_disarm(status)
            return
        res = self._final(px4.AUTO, px4.AUTO_LOITER)
        held = [i + 1 for i, r in res.items() if r == M.MAV_RESULT_ACCEPTED]
        self._alarm(f"{status}; Hold accepted by vehicle(s) {held}", severity)
        self.held = held
        if self.cfg.at_end == "disarm":
            res = self._final(None, None, M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196))
            self._say(f"force-disarm: {{vehicle: MAV_RESULT}} = { {i + 1: r for i, r in res.items()} }")
        self.status = status

    def _land_and_disarm(self, status: str) -> str:
        """The fleet is on its feet: AUTO.LAND (PX4 detects the landing and disarms itself after
        COM_DISARM_LAND), then wait, bounded, for every vehicle's heartbeat to say disarmed."""
        res = self._final(None, None, M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
        self._say(f"landing: {{vehicle: MAV_RESULT}} = { {i + 1: r for i, r in res.items()} }")
        end = time.perf_counter() + 15.0
        while time.perf_counter() < end and not all(
                v.heartbeat is not None and not v.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                for v in self.fleet.vehicles):
            self._keep_ticking(0.05)
        armed = [v.sysid for v in self.fleet.vehicles
                 if v.heartbeat is None or v.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED]
        self._relay_statustexts()
        if armed:
            self.reason = f"vehicle(s) {armed} still armed 15 s after landing"
            self._alarm(f"{self.reason}: force-disarming", M.MAV_SEVERITY_CRITICAL)
            self._final(None, None, M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196))
            return "diverged"
        self._alarm(f"{status}: the payload set down, every vehicle landed and disarmed",
                    M.MAV_SEVERITY_INFO if status == "completed" else M.MAV_SEVERITY_CRITICAL)
        return status

    def _stand_down(self, vehicles) -> None:
        """Disarm (on the ground: a normal disarm) the vehicles an aborted start had armed."""
        if vehicles:
            self._final(None, None, M.MAV_CMD_COMPONENT_ARM_DISARM, (0,), vehicles=vehicles)
            self._say(f"disarmed on the ground: vehicle(s) {[i + 1 for i in vehicles]}")

    def _keep_ticking(self, timeout: float) -> None:
        """Read the links and keep a lockstep simulator ticking after the flight (so the vehicles'
        own modes fly on sim time): impaired, clock answers only; perfect, idle setpoints stamped
        with the tick (a vehicle not in OFFBOARD ignores them). The payload vehicle answers on
        (its phase done, the fleet landing and disarming)."""
        self._serve_payload_vehicle()
        if not self._pump(timeout):
            return
        if self._beat_mode and self._clock_us > self.beat_us:
            self.beat_us = self._clock_us
            self._answer_clock(self.beat_us)
        elif self.cfg.lockstep and not self._beat_mode and self.latest.t_us > self.answered_us:
            self.answered_us = self.latest.t_us
            idle = np.zeros((self.n, 4))
            self.fleet.send_attitude_targets(self.answered_us // 1000, idle, self.max_thrust)

    def _final(self, main, sub, cmd=M.MAV_CMD_DO_SET_MODE, params=None, wall_s: float = 5.0,
               vehicles=None) -> dict:
        """One last command to every vehicle (or the indices ``vehicles``), retransmitted; a
        lockstep simulator is kept ticking so that delayed answers can arrive. Bounded."""
        params = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub) if params is None else params
        pend = self.fleet.start_command(cmd, params, vehicles, self._clock(), **self._retry)
        end = time.perf_counter() + wall_s
        while not pend.service(self._clock()) and time.perf_counter() < end:
            self._keep_ticking(0.01)
        return pend.result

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
            "signed": self.cfg.sign_passphrase is not None,
            "clock": "lockstep" if self.cfg.lockstep else "realtime",
            "status": self.status,
            "reason": self.reason,
            "held_vehicles": self.held,
            "lost_vehicles": self.lost_events,
            "take_over": take_over_summary(self._joined, self.ctrl),
            "reference_paused_s": self._shift_s,
            "link_delay": self._delay_summary(),
            "keeping_up": self._rate_summary(),
            "control_start_s": None if self.control_start_us is None else self.control_start_us * 1e-6,
            "loop_jitter_p99_ms": float(np.percentile(np.abs(per - nominal), 99) * 1e3) if per.size else None,
            "loop_period_median_ms": float(np.median(per) * 1e3) if per.size else None,
            "latency_median_ms": float(np.median(lat) * 1e3) if lat.size else None,
            "latency_p99_ms": float(np.percentile(lat, 99) * 1e3) if lat.size else None,
            **self.counters,
            "link_counters": dict(self.fleet.link_counters()),
            "payload_counters": dict(self.payload.counters) if self.payload else {},
            "payload_vehicle": self.vehicle.summary() if self.vehicle else None,
            "payload_vehicle_link_counters": dict(self.vehicle.link.stats) if self.vehicle else {},
            "operator_orders": self.operator_orders,
            **({"operation": self.op.summary()} if self.op is not None else {}),
        }
        return summarize(self.mission, self.kind, self.flog, wall, finite, counters)

    def _delay_summary(self) -> dict:
        """The link delay the station saw: the age of the states it flew on and, by TIMESYNC,
        the round trip (real time) or the uplink delay (lockstep), in ms of sim time."""
        def med(x, scale=1e3):
            return float(np.median(x) * scale) if len(x) else None

        ap, aq = np.asarray(self._age_p), np.asarray(self._age_q)
        return {"predicted": bool(self.cfg.predict),
                "horizon_payload_ms_median": med(ap), "horizon_payload_ms_p99":
                    float(np.percentile(ap, 99) * 1e3) if ap.size else None,
                "horizon_vehicle_ms_median": med(aq),
                "timesync_rtt_ms_median": None if self._beat_mode else med(np.asarray(self._delays)),
                "uplink_ms": self._delay_est_us * 1e-3 if self._beat_mode else None,
                "cable_hold_omega_rad_s": getattr(self.ctrl, "hold_omega", None)}

    def _rate_summary(self) -> dict:
        """Did the station answer every sample it got? (a speed-up it cannot follow)"""
        hz = self.mission.rates.ground_hz
        if self.control_start_us is None or not self.counters["ticks"]:
            return {"answered_fraction": None}
        rate, per_tick = self._answer_stats()
        real = not self.cfg.lockstep
        return {"speedup": self.cfg.speedup if real else None, "achieved_rate_hz": rate * hz, "ground_hz": hz,
                "answered_fraction": rate if real else None,
                "payload_samples_per_tick": per_tick if real else None,
                "keeps_up": bool(rate >= 0.95) if real else None,
                "controller_ms_per_tick": self._update_ms}

    def _close_files(self) -> None:
        if self.tlog is not None:
            self.tlog.close()

    def close(self) -> None:
        if self.vehicle is not None:
            self.vehicle.close()
        if self._rows is not None:
            self._rows.close()
        if self.payload is not None:
            self.payload.close()
        self.fleet.close()
        self._close_files()
