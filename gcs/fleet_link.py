"""The ground station's MAVLink side: one API/offboard UDP link per vehicle.

Vehicle i (system id i+1) sends its API link to ``api_port(local_base, i)`` (PX4 SITL's 14540 + i,
past ten vehicles one higher: quadlift.mavlink_bridge.ports);
the ground station binds that port and answers where the vehicle's frames come from.
:class:`FleetLink` keeps the newest state each vehicle reported (LOCAL_POSITION_NED in
ENU, heartbeat mode, rotor speeds, onboard gains), collects COMMAND_ACK / PARAM_VALUE
replies, and sends commands and setpoints. Frames from unexpected systems, malformed
values and bad frames are dropped and counted, never raised.

Commands and parameter reads follow the MAVLink command and parameter protocols with
retransmission (:class:`PendingCommand`, :class:`PendingParams`): they are started, then
serviced from the station's own loop on its own clock (wall seconds, or sim seconds in
lockstep), so the setpoint stream never pauses while an answer is awaited. A retry of a
COMMAND_LONG carries ``confirmation`` = its attempt number (0, 1, 2, ...).
"""

import math
import select
import time
from collections import Counter, deque

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import frames
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.mavlink_bridge.params import wire_to_int
from quadlift.mavlink_bridge.ports import api_port

GCS_SYSID, GCS_COMPID = 255, M.MAV_COMP_ID_MISSIONPLANNER
ASM_GAINS_NAME = "ASM_GAINS"  # DEBUG_FLOAT_ARRAY the vehicles send their attitude-loop gains in
ATT_ONLY = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)  # attitude + thrust, no rate feed-forward


class VehicleState:
    """What the ground station last heard from one vehicle (ENU, SI units)."""

    def __init__(self, sysid: int):
        self.sysid = sysid
        self.boot_ms = -1  # time_boot_ms of the newest LOCAL_POSITION_NED
        self.pos = np.full(3, np.nan)
        self.vel = np.full(3, np.nan)
        self.pos_wall = None  # perf_counter of the newest LOCAL_POSITION_NED
        self.heartbeat = None
        self.rotor_speeds = np.full(4, np.nan)
        self.q = np.full(4, np.nan)  # attitude (w, x, y, z; FLU -> ENU) of the newest ATTITUDE_QUATERNION
        self.q_ms = -1  # its time_boot_ms
        self.gains = np.full((2, 3), np.nan)
        self.acks: dict[int, int] = {}  # command -> result of the newest COMMAND_ACK
        self.params: dict[str, float] = {}
        self.timesync: deque = deque(maxlen=64)  # (ts1 we sent, tc1 the vehicle stamped ns, wall s)
        self.hb_count = 0
        self.clock_ms = -1  # time_boot_ms of the newest SYSTEM_TIME (impaired lockstep's marker)
        self.statustexts: deque = deque(maxlen=50)  # the station reports and clears them


class FleetLink:
    """N vehicle links polled with one ``select``; ``extra_fds`` wake the poll too (Zenoh)."""

    def __init__(self, n: int, bind: str = "127.0.0.1", local_base: int = 14540,
                 vehicle_host: str = "127.0.0.1", vehicle_base: int = 14580, on_frame=None,
                 sign_passphrase: str | None = None):
        self.n = n
        self.links: list[UdpLink] = []
        try:
            for i in range(n):
                self.links.append(UdpLink(bind, api_port(local_base, i), vehicle_host, vehicle_base + i,
                                          GCS_SYSID, GCS_COMPID, name=f"gcs.v{i + 1}",
                                          on_frame=on_frame))
        except OSError:
            self.close()
            raise
        if sign_passphrase is not None:
            for link in self.links:
                link.enable_signing(sign_passphrase)
        self.vehicles = [VehicleState(i + 1) for i in range(n)]
        self.counters: Counter = Counter()
        self.heartbeats = 0  # HEARTBEATs from every vehicle so far (a cheap "any news?" for modes)
        self._fds = [link.fileno() for link in self.links]
        self._index = {fd: i for i, fd in enumerate(self._fds)}

    # ------------------------------------------------------------------ receiving
    def poll(self, timeout: float, extra_fds=()) -> list:
        """Read every waiting datagram (waiting up to ``timeout`` s); returns ready extra fds."""
        try:
            ready, _, _ = select.select(self._fds + list(extra_fds), [], [], max(0.0, timeout))
        except (InterruptedError, OSError):
            return []
        other = []
        # one datagram per ready socket and call (UdpLink.receive; lockstep 2-7 % faster)
        for fd in ready:
            i = self._index.get(fd)
            if i is None:
                other.append(fd)
                continue
            for msg in self.links[i].receive(1):
                self._handle(i, msg)
        return other

    def _handle(self, i: int, msg) -> None:
        v = self.vehicles[i]
        if msg.get_srcSystem() != v.sysid or msg.get_srcComponent() != 1:
            self.counters["other_system"] += 1
            return
        update_state(v, msg, self.counters)
        if msg.get_type() == "HEARTBEAT":
            self.heartbeats += 1

    # ------------------------------------------------------------------ sending
    def send(self, i: int, msg) -> None:
        self.links[i].send(msg)

    def heartbeat(self) -> None:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                         M.MAV_STATE_ACTIVE, 3)
        for link in self.links:
            link.send(hb)

    def start_command(self, cmd: int, params=(), vehicles=None, now: float = 0.0,
                      timeout_s: float = 0.5, tries: int = 5) -> "PendingCommand":
        """COMMAND_LONG to each vehicle (index list, default all), retransmitted by ``service``."""
        idx = list(range(self.n)) if vehicles is None else list(vehicles)
        p = list(params) + [0.0] * (7 - len(params))
        pend = PendingCommand(self, cmd, p, idx, timeout_s, tries)
        pend.service(now)
        return pend

    def start_params(self, names, now: float = 0.0, timeout_s: float = 0.5,
                     tries: int = 5) -> "PendingParams":
        """PARAM_REQUEST_READ by name from every vehicle, retransmitted by ``service``."""
        pend = PendingParams(self, list(names), timeout_s, tries)
        pend.service(now)
        return pend

    def set_mode(self, main: int, sub: int = 0, vehicles=None, now: float = 0.0, **kw) -> "PendingCommand":
        return self.start_command(M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub),
                                  vehicles, now, **kw)

    def set_interval(self, msg_id: int, hz: float, now: float = 0.0, **kw) -> "PendingCommand":
        """SET_MESSAGE_INTERVAL on every vehicle's API link; hz = 0 turns the stream off."""
        interval = int(round(1e6 / hz)) if hz else -1
        return self.start_command(M.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval), None, now, **kw)

    def timesync(self, clock_ns: int) -> None:
        """TIMESYNC request (tc1 = 0, ts1 = our clock) to every vehicle; PX4 answers at once."""
        msg = M.MAVLink_timesync_message(0, int(clock_ns))
        for link in self.links:
            link.send(msg)

    def send_attitude_targets(self, boot_ms: int, targets: np.ndarray, max_thrust: np.ndarray) -> None:
        """SET_ATTITUDE_TARGET to every vehicle: targets (N, 4) roll, pitch, yaw ENU (rad), thrust N."""
        stamp = boot_ms & 0xFFFFFFFF
        for i, (roll, pitch, yaw, thrust) in enumerate(targets.tolist()):
            q = frames.euler_to_quat(*frames.euler_enu_to_ned(roll, pitch, yaw))
            norm = min(1.0, max(0.0, thrust / max_thrust[i]))
            self.links[i].send(M.MAVLink_set_attitude_target_message(
                stamp, i + 1, 1, ATT_ONLY, q.tolist(), 0.0, 0.0, 0.0, norm))

    # ------------------------------------------------------------------ health
    def link_counters(self) -> Counter:
        c = Counter(self.counters)
        for link in self.links:
            c.update(link.stats)
        return c

    def close(self) -> None:
        for link in self.links:
            link.close()


def update_state(v: VehicleState, msg, counters: Counter) -> None:
    """Fold one message from vehicle ``v`` into what is known of it; bad values are counted."""
    t = msg.get_type()
    if t == "LOCAL_POSITION_NED":
        p = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(c) for c in p):
            counters["bad_state"] += 1
            return
        if msg.time_boot_ms < v.boot_ms:  # reordered or replayed: keep the newest
            counters["stale_state"] += 1
            return
        v.boot_ms = msg.time_boot_ms
        v.pos[:] = (p[1], p[0], -p[2])
        v.vel[:] = (p[4], p[3], -p[5])
        v.pos_wall = time.perf_counter()
    elif t == "HEARTBEAT":
        v.heartbeat = msg
        v.hb_count += 1
    elif t == "COMMAND_ACK":
        v.acks[msg.command] = msg.result
    elif t == "PARAM_VALUE":
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
        v.params[name] = px4_param_value(msg)
    elif t == "ACTUATOR_OUTPUT_STATUS":
        v.rotor_speeds[:] = msg.actuator[:4]
    elif t == "ATTITUDE_QUATERNION":
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        if all(math.isfinite(c) for c in q) and abs(sum(c * c for c in q) - 1.0) < 1e-3:
            v.q[:] = frames.quat_ned_frd_to_enu_flu(q)
            v.q_ms = msg.time_boot_ms
        else:
            counters["bad_state"] += 1
    elif t == "DEBUG_FLOAT_ARRAY":
        if _text(msg.name) == ASM_GAINS_NAME:
            v.gains[:] = np.asarray(msg.data[:6]).reshape(2, 3)
    elif t == "STATUSTEXT":
        v.statustexts.append(_text(msg.text))
    elif t == "SYSTEM_TIME":
        v.clock_ms = msg.time_boot_ms
    elif t == "TIMESYNC":
        if msg.tc1 != 0:
            v.timesync.append((int(msg.ts1), int(msg.tc1), time.perf_counter()))


class Resends:
    """When each request of a set (by key) is sent again: every ``timeout_s`` until it is
    answered or ``tries`` sends are spent (the MAVLink command and parameter protocols)."""

    def __init__(self, timeout_s: float, tries: int):
        self.timeout_s, self.tries = timeout_s, tries
        self.sent: Counter = Counter()
        self.due: dict = {}

    def attempt(self, key, now: float) -> int | None:
        """The attempt number (0, 1, ...) if ``key`` is to be sent now (recorded as sent), else None."""
        if now < self.due.get(key, -math.inf) or self.sent[key] >= self.tries:
            return None
        self.sent[key] += 1
        self.due[key] = now + self.timeout_s
        return self.sent[key] - 1

    def waiting(self, key, now: float) -> bool:
        """Unanswered ``key`` still has sends left, or its last send may still be answered."""
        return self.sent[key] < self.tries or now < self.due[key]


class PendingCommand:
    """One COMMAND_LONG to some vehicles, resent until each answers (any MAV_RESULT but
    IN_PROGRESS) or its tries are spent; a resend's ``confirmation`` is its attempt number.

    A COMMAND_ACK names the command, not the request: keep one pending command of a kind per
    vehicle (the MAVLink command protocol's rule), or an answer to one counts for another."""

    def __init__(self, fleet: FleetLink, cmd: int, params: list, idx: list, timeout_s: float, tries: int):
        self.fleet, self.cmd, self.params = fleet, cmd, params
        self.resends = Resends(timeout_s, tries)
        self.result: dict[int, int | None] = dict.fromkeys(idx)
        for i in idx:
            fleet.vehicles[i].acks.pop(cmd, None)

    def service(self, now: float) -> bool:
        """Collect answers and resend where due; True when every vehicle answered or gave up."""
        fl, busy = self.fleet, False
        for i, r in self.result.items():
            if r is not None:
                continue
            ack = fl.vehicles[i].acks.get(self.cmd)
            if ack is not None and ack != M.MAV_RESULT_IN_PROGRESS:
                self.result[i] = ack
                continue
            if (n := self.resends.attempt(i, now)) is not None:
                fl.send(i, M.MAVLink_command_long_message(i + 1, 1, self.cmd, n, *self.params))
                fl.counters["command_retries"] += n > 0
            busy = busy or self.resends.waiting(i, now)
        return not busy

    def refused(self) -> dict:
        """{vehicle sysid: MAV_RESULT or None (unanswered)} of those that did not accept."""
        return {i + 1: r for i, r in self.result.items() if r != M.MAV_RESULT_ACCEPTED}


class PendingParams:
    """PARAM_REQUEST_READ of ``names`` from every vehicle, resent until answered."""

    def __init__(self, fleet: FleetLink, names: list, timeout_s: float, tries: int):
        self.fleet, self.names = fleet, names
        self.resends = Resends(timeout_s, tries)

    def service(self, now: float) -> bool:
        """Resend where due; True when every value arrived or its tries are spent."""
        fl, busy = self.fleet, False
        for i, v in enumerate(fl.vehicles):
            for name in self.names:
                if name in v.params:
                    continue
                if (n := self.resends.attempt((i, name), now)) is not None:
                    fl.send(i, M.MAVLink_param_request_read_message(i + 1, 1, name.encode(), -1))
                    fl.counters["param_retries"] += n > 0
                busy = busy or self.resends.waiting((i, name), now)
        return not busy

    def values(self) -> list[dict]:
        return [{n: v.params[n] for n in self.names if n in v.params} for v in self.fleet.vehicles]


def px4_param_value(msg) -> float:
    """A PARAM_VALUE's value, decoding PX4's bytewise INT32 encoding."""
    if msg.param_type in (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT32):
        return float(wire_to_int(msg.param_value))
    return float(msg.param_value)


def _text(s) -> str:
    if isinstance(s, bytes):
        s = s.decode("utf-8", "replace")
    return s.rstrip("\x00")
