"""The SITL process: clock, plant stepping, and the UDP/Zenoh I/O loop for N vehicles.

One loop, one thread. Each iteration polls every socket (one ``select``), hands the
messages to their vehicles, and, when the clock allows, advances the plant by one
ground tick (``mission.rates.ground_hz``): every vehicle updates its targets (offboard
setpoint or onboard hold), the compiled kernel runs the physics and each vehicle's
attitude loop, then due telemetry goes out and the payload state is published.

Clocks (:class:`Clock`):

* real time (``speedup = 1``), ``speedup = X`` (sim runs X times faster than wall),
  free-running (``speedup = 0``: as fast as the machine goes);
* lockstep: the plant advances tick k -> k+1 only after every vehicle has received a
  valid SET_ATTITUDE_TARGET whose ``time_boot_ms`` equals the sim time (ms) of the state
  published at tick k. While it waits, every 0.5 s of wall time it re-sends HEARTBEAT,
  LOCAL_POSITION_NED, ATTITUDE_QUATERNION and the payload sample of that tick (so a
  ground station that joins late, or lost a packet, gets the state it must answer).

Link impairments (the mission's ``[link]``, :mod:`sim.sitl.impair`): every datagram a
vehicle sends, every datagram it receives and every payload record goes through its
channel and is released at the tick its delivery time falls on. In lockstep the plant
still waits for the station's answer to each tick as it reaches the socket (the handshake
is the clock, not data), and unimpaired clock markers after each tick's releases
(payload_wire) tell the station when it has all that tick delivered: an impaired lockstep
flight repeats bit for bit. A lockstep simulator's clock stands still before its first
tick, so there the link is perfect: connecting, parameters, arming and OFFBOARD at sim time
0 are not impaired in lockstep (in real time and speed-up they are, from the start).

Sim time starts at 0; ``time_boot_ms = t_us // 1000`` and ``time_usec = t_us``.
"""

import json
import logging
import select
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.mavlink_bridge.ports import api_port
from quadlift.mavlink_bridge.tlog import TlogWriter
from quadlift.sim.faults import FaultSchedule
from quadlift.sim.fleet import Onboard
from quadlift.sim.layout import POS, QUAT, RATE, ROTORS, VEL, quad_offset
from quadlift.sim.model import PlantModel
from quadlift.sim.simulator import Plant
from quadlift.sim.sitl import telemetry as tm
from quadlift.sim.sitl.impair import LinkImpairments
from quadlift.sim.sitl.vehicle import Vehicle
from quadlift.sim.state import initial_state
from quadlift.sim.wind import gusts_for

from quadlift.control.registry import onboard_kind

PX4_SITL_HOME = (47.397742, 8.545594, 488.0)
GCS, API = 0, 1  # each vehicle's links, in this order


@dataclass
class SitlConfig:
    bind: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    gcs_port: int = 14550  # every vehicle's GCS link sends here
    gcs_local_base: int = 18570  # ... from 18570 + i
    api_remote_base: int = 14540  # API/offboard link sends to api_port(14540, i) (14540 + i, 14550 skipped)
    api_local_base: int = 14580  # ... from 14580 + i
    speedup: float = 1.0  # 0 = free-running
    lockstep: bool = False
    start_on_offboard: bool = False  # real time: sim time stands still until every vehicle flies OFFBOARD
    log_dir: str | None = None  # .tlog per vehicle + sitl.log; None = no files
    origin: tuple = PX4_SITL_HOME
    zenoh_endpoint: str | None = "tcp/127.0.0.1:7447"  # None = no Zenoh
    fleet: str | None = None  # Zenoh key segment; default the mission name
    payload_hz: float | None = None  # default: every ground tick
    duration_s: float | None = None  # stop after this much sim time; None = until signalled
    status_s: float = 1.0  # status line period (wall), 0 = none
    gust_horizon_s: float = 3600.0
    lockstep_timeout_s: float = 60.0  # lockstep: give up when the station, once flying, is silent this long
    sign_passphrase: str | None = None  # MAVLink 2 signing on every link (mavlink_bridge.signing)


class Clock:
    """When may the next tick run? ``speedup`` 0 = free-running."""

    def __init__(self, speedup: float):
        self.speedup = float(speedup)
        self.wall0 = time.perf_counter()
        self.sim0 = 0.0

    def wait_s(self, sim_t: float) -> float:
        """Wall seconds until sim time ``sim_t`` is due (<= 0: now)."""
        if self.speedup <= 0.0:
            return 0.0
        w = self.wall0 + (sim_t - self.sim0) / self.speedup - time.perf_counter()
        if w < -0.25:  # fell behind (machine too slow for this speedup): do not burst
            self.wall0, self.sim0 = time.perf_counter(), sim_t
            return 0.0
        return w


class FleetProcess:
    def __init__(self, mission, cfg: SitlConfig, log: logging.Logger | None = None):
        self.mission, self.cfg = mission, cfg
        self.log = log or logging.getLogger("quadlift.sitl")
        model = PlantModel.from_mission(mission)
        x0, w0, _ = initial_state(mission, model)
        horizon = max(mission.duration_s, cfg.gust_horizon_s, cfg.duration_s or 0.0)
        self.plant = Plant(model, x0, mission.rates.physics_dt_s,
                           gusts=gusts_for(mission, horizon), wcmd=w0)
        self.n = n = mission.n
        thrust0 = 4.0 * model.quads[:, 5] * w0[:, 0] ** 2
        self.arr = Onboard(mission, onboard_kind(mission.controller.kind), x0, thrust0)
        self.steps = mission.rates.ground_steps
        self.tick_us = int(round(self.steps * self.plant.dt * 1e6))
        self.now_us = 0
        self._started = False  # has the plant made its first tick?
        self.stop = False
        self._closed = False
        self.counters = Counter()
        self.crashes: list[dict] = []
        self.tlogs: list[TlogWriter] = []
        self.unix_start_us = int(time.time() * 1e6)
        if cfg.log_dir:
            Path(cfg.log_dir).mkdir(parents=True, exist_ok=True)
        self.links: list[list[UdpLink]] = []
        self.vehicles: list[Vehicle] = []
        self.offsets = [quad_offset(i) for i in range(n)]
        try:
            for i in range(n):
                on_frame = None
                if cfg.log_dir:
                    tl = TlogWriter(Path(cfg.log_dir) / f"vehicle{i + 1}.tlog")
                    self.tlogs.append(tl)
                    on_frame = self._tlog_hook(tl)
                gcs = UdpLink(cfg.bind, cfg.gcs_local_base + i, cfg.remote_host, cfg.gcs_port, i + 1,
                              name=f"v{i + 1}.gcs", on_frame=on_frame)
                api = UdpLink(cfg.bind, cfg.api_local_base + i, cfg.remote_host,
                              api_port(cfg.api_remote_base, i), i + 1, name=f"v{i + 1}.api",
                              on_frame=on_frame)
                pair = [gcs, api]
                if cfg.sign_passphrase is not None:
                    for link in pair:
                        link.enable_signing(cfg.sign_passphrase)
                self.links.append(pair)
                v = Vehicle(i, mission, self.arr, pair, cfg.origin, self.log, self.unix_start_us)
                o = self.offsets[i]
                v.set_home(x0[o + POS:o + POS + 3])
                v.hold.engage(x0[o + POS:o + POS + 3], x0[o + QUAT:o + QUAT + 4], thrust0[i])
                self.vehicles.append(v)
        except OSError:
            self.close()
            raise
        self._cut = [False] * n  # cables released by their vehicles' grippers
        self._said_unsigned = [False] * n  # each vehicle says once that it refused unsigned frames
        self._fd_map = {}
        for i, pair in enumerate(self.links):
            for k, link in enumerate(pair):
                self._fd_map[link.fileno()] = (i, k, link)
        self._fds = list(self._fd_map)
        self.impair = LinkImpairments(mission.link, n, self.tick_us) if mission.link.active else None
        self._faults = FaultSchedule(mission.faults)
        self._up = [[None, None] for _ in range(n)]  # impaired channels per vehicle and link
        self._down = [[None, None] for _ in range(n)]
        self._answered_ms = [-1] * n  # impaired lockstep: the tick each vehicle's link last saw answered
        if self.impair is not None:
            self._wire_impairments()
        self._floor = float(mission.safety.altitude_floor_m)
        self.zpub = None
        if cfg.zenoh_endpoint:
            from quadlift.sim.sitl.payload_pub import PayloadPublisher

            self.zpub = PayloadPublisher(cfg.fleet or mission.name, cfg.zenoh_endpoint, cfg.lockstep)
        ph = cfg.payload_hz
        self.payload_every_us = self.tick_us if not ph else max(self.tick_us, int(round(1e6 / ph)))
        self._next_payload_us = 0
        self.wall_start = time.perf_counter()

    def _wire_impairments(self) -> None:
        """Route each impaired channel's datagrams through its model (perfect ones stay direct)."""
        for i, pair in enumerate(self.links):
            for k, link in enumerate(pair):
                kind = "gcs" if k == GCS else "api"
                down = self.impair.channel(i, kind, "down")
                if down is not None:
                    link.out_hook = self._offer_down(down)
                self._down[i][k] = down
                self._up[i][k] = self.impair.channel(i, kind, "up")

    @property
    def _link_live(self) -> bool:
        """Do the impairments apply now? Not before the first tick of a plant whose clock waits
        for its station (lockstep, or a paused start): no delay could elapse there."""
        return self._started or not (self.cfg.lockstep or self.cfg.start_on_offboard)

    def _offer_down(self, ch):
        def hook(link, buf, frames):
            if self._link_live:
                ch.offer(self.now_us, (link, buf, frames))
            else:
                link.send_datagram(buf, frames)
        return hook

    def release(self) -> None:
        """Hand over what the impaired channels deliver by now (no-op on a perfect link)."""
        imp = self.impair
        if imp is None:
            return
        now = self.now_us
        for i, v in enumerate(self.vehicles):
            for k in (GCS, API):
                up = self._up[i][k]
                if up is not None:
                    for msgs in up.release(now):
                        for msg in msgs:
                            v.handle(msg, k)
                down = self._down[i][k]
                if down is not None:
                    for lk, buf, frames in down.release(now):
                        lk.send_datagram(buf, frames)
        ch = imp.payload
        if ch is not None and self.zpub is not None:
            for data in ch.release(now):
                self.zpub.put(data)

    def _tlog_hook(self, tl):
        def hook(buf, _outgoing):
            tl.write(buf, self.unix_start_us + self.now_us)
        return hook

    # ------------------------------------------------------------------ I/O
    def poll(self, timeout: float) -> int:
        """Wait up to ``timeout`` s for datagrams; hand every message to its vehicle."""
        try:
            ready, _, _ = select.select(self._fds, [], [], max(0.0, timeout))
        except InterruptedError:
            return 0
        except OSError:
            return 0
        got = 0
        for fd in ready:
            i, k, link = self._fd_map[fd]
            msgs = link.receive(1)  # one datagram per ready socket (UdpLink.receive)
            got += len(msgs)
            if (link.signed and not self._said_unsigned[i] and link.stats["unsigned_refused"]
                    and self.vehicles[i].counters["gcs_heartbeats"]):  # said once, to a listener
                self._said_unsigned[i] = True
                self.vehicles[i].statustext(M.MAV_SEVERITY_WARNING, "Unsigned MAVLink refused: signing on")
            if self.impair is not None and k == API:
                # the lockstep handshake, as it arrives: the station's SYSTEM_TIME, sent after
                # everything else it had for this tick (all of which is then offered at this tick)
                for msg in msgs:
                    if msg.get_type() == "SYSTEM_TIME":
                        self._answered_ms[i] = int(msg.time_boot_ms)
            up = self._up[i][k]
            if up is None or not self._link_live:
                v = self.vehicles[i]
                for msg in msgs:
                    v.handle(msg, k)
                continue
            if msgs:
                up.offer(self.now_us, msgs)
        if self.impair is not None:
            self.release()
        return got

    def _state(self, i):
        x, o = self.plant.x, self.offsets[i]
        return (x[o + POS:o + POS + 3], x[o + VEL:o + VEL + 3], x[o + QUAT:o + QUAT + 4],
                x[o + RATE:o + RATE + 3])

    def _refresh(self) -> None:
        for i, v in enumerate(self.vehicles):
            pos, vel, q, rate = self._state(i)
            v.now_us, v.state, v.snap = self.now_us, (pos, vel, q, rate), None
            o = self.offsets[i]
            v.rotor_speeds = self.plant.x[o + ROTORS:o + ROTORS + 4]

    def publish(self, force_payload: bool = False) -> None:
        """The payload sample first (its path through Zenoh is the slowest), then every API link
        (what a lockstep ground station waits for), then the GCS links while it computes."""
        zpub = self.zpub
        if zpub is not None and (force_payload or self.now_us >= self._next_payload_us):
            x = self.plant.x
            rec = zpub.record(self.now_us, x[POS:POS + 3], x[VEL:VEL + 3], x[QUAT:QUAT + 4],
                              x[RATE:RATE + 3], self.plant.tension)
            ch = None if self.impair is None else self.impair.payload
            if ch is None or not self._link_live:
                zpub.put(rec)
            else:
                ch.offer(self.now_us, rec)
            self._next_payload_us = self.now_us + self.payload_every_us
        for k in (API, GCS):
            for v in self.vehicles:
                v.emit_telemetry(self.now_us, (k,))
        if self.impair is not None:
            self.release()
            if self.cfg.lockstep:
                self.publish_clock()

    def publish_clock(self) -> None:
        """Impaired lockstep: the tick's clock after what it released (payload_wire), unimpaired."""
        if self.zpub is not None:
            self.zpub.publish_clock(self.now_us)
        boot_ms = (self.now_us // 1000) & 0xFFFFFFFF
        msg = M.MAVLink_system_time_message(self.unix_start_us + self.now_us, boot_ms)
        for pair in self.links:
            pair[API].send_direct(msg)

    def republish(self) -> None:
        """While sim time stands still (lockstep, a paused start): the state again, every 0.5 s."""
        if self.impair is not None and self._started:
            # in flight, the clock again (what was released stays released; more state would
            # make what the station knows depend on the wall clock)
            self.release()
            self.publish_clock()
            return
        for v in self.vehicles:
            s = v.snapshot()
            for link in v.links:
                link.begin_batch()
                for name in ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):
                    link.send(tm.build(name, v, s))
                link.end_batch()
        self.publish(force_payload=True)

    # ------------------------------------------------------------------ stepping
    def tick(self) -> None:
        gdt = self.steps * self.plant.dt
        self._started = True
        for i, v in enumerate(self.vehicles):
            pos, vel, q, rate = self._state(i)
            v.update(self.now_us, pos, vel, q, rate, gdt)
        self.arr.fly(self.plant, self.steps)
        self.now_us += self.tick_us
        if not np.isfinite(self.plant.x).all():
            self.log.error("plant state is no longer finite at t = %.3f s; stopping", self.t)
            self.counters["nonfinite"] += 1
            self.stop = True
        else:
            for c in self.plant.new_crashes(self._floor):
                self._note_crash(c)
        self._apply_faults()
        self._refresh()

    def _apply_faults(self) -> None:
        """The mission's [[faults]] due by now, through each vehicle's failure injection; and
        the cables whose hooks a vehicle released (MAV_CMD_DO_GRIPPER)."""
        for i, v in enumerate(self.vehicles):
            if v.cable_released and not self._cut[i]:
                self._cut[i] = True
                self.plant.cut_cable(i)
                self.log.warning("vehicle %d released its cable at t = %.3f s", v.sysid, self.t)
        for start, f in self._faults.due(self.now_us):
            v = self.vehicles[max(f.vehicle, 1) - 1]  # a gust on the payload: vehicle 1 says it
            if f.kind == "gust":  # (in the plant's gust field already: sim/wind.py)
                if not start:
                    continue
                text = v.failures.gust(f, self.now_us)
            elif f.kind == "cable_cut":
                self.plant.cut_cable(f.vehicle - 1)
                text = v.failures.cut(self.now_us)
            else:
                snap = v.snapshot() if v.state is not None else None
                _, text = v.failures.scheduled(f, start, self.now_us, v.params["QL_FAIL_MOT_EFF"], snap)
            if text:
                v.statustext(M.MAV_SEVERITY_CRITICAL, text)
                self.log.warning("vehicle %d: %s at t = %.3f s (mission [[faults]])", v.sysid, text, self.t)

    def _note_crash(self, c: dict) -> None:
        """A body that hit the ground too fast, or without a ground fell below the floor
        (``Plant.new_crashes``): logged, said by the vehicle, and kept flying."""
        self.crashes.append(c)
        how = (f"hit the ground at {c['speed_m_s']:.2f} m/s" if c["speed_m_s"] is not None
               else f"z = {c['z_m']:.2f} m below the floor")
        self.log.error("%s crashed: %s at t = %.3f s", c["body"], how, c["t_s"])
        if c["index"]:
            self.vehicles[c["index"] - 1].statustext(
                M.MAV_SEVERITY_CRITICAL, f"crashed at t = {c['t_s']:.2f} s")

    @property
    def t(self) -> float:
        return self.now_us * 1e-6

    def lockstep_ready(self) -> bool:
        boot_ms = self.now_us // 1000
        if self.impair is not None:
            return all(ms == boot_ms for ms in self._answered_ms)
        return all(v.last_sp_boot_ms == boot_ms for v in self.vehicles)

    def _lockstep_wait(self) -> bool:
        """Poll for this tick's setpoints; True once every vehicle has its own.

        After 0.5 s of waiting the tick's state is published again (a lost datagram, a
        station that joins late). Polling on for the rest of a tick's answers instead of
        sleeping in select was measured: no faster here.
        """
        self.poll(0.0)
        if not self.lockstep_ready():
            self.poll(0.05)
        now = time.perf_counter()
        if self.lockstep_ready():
            self._last_republish = self._last_answer = now
            return True
        # an impaired simulator's clock records tell a connecting station which protocol runs
        if now - self._last_republish > (0.1 if self.impair is not None and not self._started else 0.5):
            self.republish()
            self._last_republish = now
            if self._started and now - self._last_answer > self.cfg.lockstep_timeout_s:
                self.log.error("lockstep: no answer to sim time %.3f s in %g s; stopping", self.t,
                               self.cfg.lockstep_timeout_s)
                sys.stderr.write(f"quadlift sitl: lockstep: no answer to sim time {self.t:.3f} s in "
                                 f"{self.cfg.lockstep_timeout_s:g} s; stopping\n")
                self.counters["lockstep_timeout"] += 1
                self.stop = True
        return False

    def _await_offboard(self) -> None:
        """A paused start: sim time stands at 0 (the vehicles answer, the state is sent again
        every 0.5 s) until every vehicle is armed in OFFBOARD, so a real-time flight takes
        over at the same sim time, and flies the same mission timeline, as a lockstep one."""
        from quadlift.mavlink_bridge import px4

        next_status = time.perf_counter() + self.cfg.status_s
        while not self.stop and not all(v.armed and v.mode == px4.OFFBOARD_MODE for v in self.vehicles):
            self.poll(0.05)
            now = time.perf_counter()
            if now - self._last_republish > 0.5:
                self.republish()
                self._last_republish = now
            if self.cfg.status_s > 0 and now >= next_status:
                line = "quadlift sitl: paused at sim time 0 until every vehicle is armed in OFFBOARD"
                sys.stderr.write(line + "\n")
                self.log.info(line)
                next_status = now + max(self.cfg.status_s, 5.0)

    # ------------------------------------------------------------------ the loop
    def run(self, ready_cb=None) -> int:
        cfg = self.cfg
        self.arr.fly(self.plant, 0)  # compile (or load) the fleet kernel before anyone connects
        clock = Clock(cfg.speedup)
        self._refresh()
        self.publish(force_payload=True)
        if ready_cb is not None:
            ready_cb(self)
        next_status = time.perf_counter() + cfg.status_s
        self._last_republish = self._last_answer = time.perf_counter()
        if cfg.start_on_offboard and not cfg.lockstep:
            self._await_offboard()
            clock = Clock(cfg.speedup)  # the pace starts with the flight
        end_us = None if cfg.duration_s is None else int(round(cfg.duration_s * 1e6))
        self.wall_start = time.perf_counter()
        try:
            while not self.stop:
                if end_us is not None and self.now_us >= end_us:
                    break
                if cfg.lockstep:
                    if not self._lockstep_wait():
                        next_status = self._status(next_status)
                        continue
                else:
                    w = clock.wait_s(self.t)
                    self.poll(min(w, 0.05) if w > 0 else 0.0)
                    if w > 0.0005:
                        next_status = self._status(next_status)
                        continue
                self.tick()
                self.publish(force_payload=cfg.lockstep)
                next_status = self._status(next_status)
        finally:
            self.close()
        return 0

    # ------------------------------------------------------------------ status
    def link_counters(self) -> Counter:
        c = Counter()
        for pair in self.links:
            for link in pair:
                c.update(link.stats)
        return c

    def vehicle_counters(self) -> Counter:
        c = Counter()
        for v in self.vehicles:
            c.update(v.counters)
        return c

    def rtf(self) -> float:
        wall = time.perf_counter() - self.wall_start
        return self.t / wall if wall > 0 else 0.0

    def status_line(self) -> str:
        from quadlift.mavlink_bridge import px4

        lc, vc = self.link_counters(), self.vehicle_counters()
        modes = " ".join(f"{v.sysid}:{px4.mode_name(v.mode)}{'' if v.armed else '(disarmed)'}"
                         for v in self.vehicles)
        bad = {k: lc[k] for k in ("garbage", "bad_crc", "bad_length", "truncated", "unknown_msgid",
                                  "parser_error", "bad_frame", "unsigned_refused", "bad_signature")
               if lc[k]}
        bad.update({k: vc[k] for k in ("bad_setpoint", "bad_command", "bad_param", "bad_message")
                    if vc[k]})
        badtxt = " ".join(f"{k}={n}" for k, n in bad.items()) or "none"
        return (f"t={self.t:8.2f}s rtf={self.rtf():5.1f}x rx={lc['rx']} tx={lc['tx']} | {modes} "
                f"| dropped: {badtxt}")

    def _status(self, next_status: float) -> float:
        if self.cfg.status_s <= 0:
            return next_status
        now = time.perf_counter()
        if now < next_status:
            return next_status
        line = self.status_line()
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
        self.log.info(line)
        return now + self.cfg.status_s

    def plant_summary(self) -> dict:
        """What only the simulator knows (slack, rotor saturation), for ``quadlift fly``'s summary."""
        dt = self.plant.dt
        sat = self.arr.sat_steps * dt
        return {
            "sim_time_s": self.t,
            "wall_s": time.perf_counter() - self.wall_start,
            "realtime_factor": self.rtf(),
            "slack_events": int(self.plant.slack_events.sum()),
            "slack_s": float(self.plant.slack_steps.sum() * dt),
            "saturation_s": float(sat.max()),
            "saturation_s_per_vehicle": sat.tolist(),
            "finite": bool(np.isfinite(self.plant.x).all()),
            "link_counters": dict(self.link_counters()),
            "vehicle_counters": dict(self.vehicle_counters()),
            "crashes": self.crashes,
            "faults": [f for v in self.vehicles for f in v.failures.log],
            "lockstep_timeout": bool(self.counters["lockstep_timeout"]),
            "impairments": self.impair.summary() if self.impair is not None else {},
        }

    def close(self) -> None:
        if self.cfg.log_dir and self.vehicles and not self._closed:
            with open(Path(self.cfg.log_dir) / "sitl_summary.json", "w") as f:
                json.dump(self.plant_summary(), f, indent=2)
        self._closed = True
        for tl in self.tlogs:
            tl.close()
        for pair in self.links:
            for link in pair:
                link.close()
        if self.zpub is not None:
            self.zpub.close()
            self.zpub = None
        if self.vehicles:
            line = self.status_line()
            if self.cfg.status_s > 0:
                sys.stderr.write("final: " + line + "\n")
            self.log.info("final: %s", line)
            self.log.info("link counters: %s", dict(self.link_counters()))
            self.log.info("vehicle counters: %s", dict(self.vehicle_counters()))


def install_signal_handlers(proc: FleetProcess) -> None:
    """SIGINT/SIGTERM end the loop cleanly (tlogs are flushed in ``close``)."""
    def handler(signum, _frame):
        proc.stop = True

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def setup_logging(log_dir: str | None) -> logging.Logger:
    log = logging.getLogger("quadlift.sitl")
    log.setLevel(logging.INFO)
    log.propagate = False
    if log_dir and not log.handlers:
        h = logging.FileHandler(Path(log_dir) / "sitl.log")
        h.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        log.addHandler(h)
    return log


