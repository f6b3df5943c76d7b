"""The payload as a MAVLink vehicle (gcs.payload_vehicle), with real peers over real sockets.

A pymavlink script acts as QGroundControl on the GCS port: it sees the four vehicles and the
payload (system 100), uploads a mission to the payload (take-off, five waypoints, land), reads
it back, starts it, and watches MISSION_CURRENT and MISSION_ITEM_REACHED while
`quadlift fly --lockstep --await-mission` flies it from the ground and back.
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.frames import ned_to_geodetic
from quadlift.mavlink_bridge.gcs_link import GcsLink

from tests.sitl_proc import ROOT
from tests.test_gcs import ENV

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0  # missions/lift.toml's origin (PX4 SITL's home)
WAYPOINTS = [(0.0, 3.0, 5.0), (3.0, 3.0, 5.0), (3.0, -1.0, 6.0), (0.0, -2.0, 5.0), (-2.0, 0.0, 5.0)]  # ENU


START = M.MAVLink_command_long_message(100, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
TAKEOFF, HOLD, MISSION, LAND = ((4 << 16) | (sub << 24) for sub in (2, 3, 4, 6))  # PX4's AUTO.* modes


def items():
    """(command, frame, params 1-4, x, y, z) of the mission: altitudes over home (frame 3)."""
    def at(e, n):
        lat, lon, _ = ned_to_geodetic((n, e, 0.0), LAT0, LON0, ALT0)
        return round(lat * 1e7), round(lon * 1e7)

    out = [(M.MAV_CMD_NAV_TAKEOFF, 3, (0, 0, 0, math.nan), *at(0, 0), 5.0),
           (M.MAV_CMD_DO_CHANGE_SPEED, 2, (1, 1.5, -1, 0), 0, 0, 0.0)]
    out += [(M.MAV_CMD_NAV_WAYPOINT, 3, (0, 0.3, 0, math.nan), *at(e, n), z) for e, n, z in WAYPOINTS]
    out.append((M.MAV_CMD_NAV_LAND, 3, (0, 0, 0, math.nan), *at(2.0, 2.0), 0.0))
    return out


def enu(fix) -> tuple[float, float]:
    """East, north (m) of a GLOBAL_POSITION_INT about the origin, flat earth, by hand."""
    n = math.radians(fix.lat * 1e-7 - LAT0) * 6378137.0
    return math.radians(fix.lon * 1e-7 - LON0) * 6378137.0 * math.cos(math.radians(LAT0)), n


def item_msg(seq, it):
    cmd, frame, p, x, y, z = it
    return M.MAVLink_mission_item_int_message(100, 1, seq, frame, cmd, 0, 1, *p, x, y, z, 0)


def start_fly(tmp_path, offset: int, *clock: str) -> subprocess.Popen:
    """`quadlift fly missions/lift.toml --await-mission 120` in a session of its own (stop())."""
    cmd = [sys.executable, "-m", "quadlift.cli", "fly", "missions/lift.toml", *clock, "--quiet",
           "--out", str(tmp_path / "fly"), "--port-offset", str(offset), "--await-mission", "120"]
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def stop(fly: subprocess.Popen) -> None:
    """SIGTERM (fly stops its simulator and station, files written), then the whole session."""
    if fly.poll() is None:
        fly.terminate()
        try:
            fly.wait(20)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(fly.pid, signal.SIGKILL)  # anything of its session still running
    except ProcessLookupError:
        pass


def wait(link, kind, pred=lambda m: True, timeout=10.0):
    m = link.recv_match(kind, 100, pred, timeout)
    assert m is not None, f"no {kind} from the payload vehicle in {timeout} s"
    return m


def fly_watching(link, fly, kinds) -> tuple[str, str, list]:
    """``fly``'s stdout and stderr once it exits (600 s at most), and the payload vehicle's
    messages of ``kinds`` meanwhile (read in a thread: the pipes must be read too)."""
    seen, done = [], threading.Event()

    def watch():
        while not done.is_set():
            m = link.recv_match(kinds, 100, None, 0.5)
            if m is not None:
                seen.append(m)

    worker = threading.Thread(target=watch, daemon=True)
    worker.start()
    try:
        out, err = fly.communicate(timeout=600)
    finally:
        done.set()
        worker.join()
    while (m := link.recv_match(kinds, 100, None, 0.2)) is not None:  # what came last
        seen.append(m)
    return out, err, seen


def joined_texts(msgs) -> list[str]:
    """STATUSTEXTs with their MAVLink 2 chunks (same id, chunk_seq in order) joined."""
    out, parts = [], {}
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if not m.id:
            out.append(m.text)
            continue
        parts.setdefault(m.id, []).append(m.text)
        if len(m.text) < 50:
            out.append("".join(parts.pop(m.id)))
    return out


def upload(link, mission):
    link.send(100, M.MAVLink_mission_count_message(100, 1, len(mission), 0))
    sent = set()
    while True:
        m = link.recv_match(("MISSION_REQUEST_INT", "MISSION_ACK"), 100, None, 5.0)
        assert m is not None, "the payload vehicle stopped asking for items"
        if m.get_type() == "MISSION_ACK":
            return m.type, sent
        sent.add(m.seq)
        link.send(100, item_msg(m.seq, mission[m.seq]))


@pytest.mark.parametrize("clock, offset", [(["--lockstep"], 2300), (["--speedup", "1"], 2350)],
                         ids=["lockstep", "real-time"])
def test_a_mission_uploaded_to_the_payload_vehicle_flies_from_the_ground_and_back(tmp_path, clock, offset):
    """In lockstep, and in real time (the simulator's clock starts as the fleet is armed). Not
    at a speed-up: the chain through MAVLink and Zenoh flies ~6x real time in lockstep on a quiet
    machine of two cores and 2.3x on a loaded one, where a 4x flight missed ticks and diverged."""
    link = GcsLink(14550 + offset)
    fly = start_fly(tmp_path, offset, *clock)
    try:
        seen, end = set(), time.monotonic() + 60.0
        while seen != {1, 2, 3, 4, 100} and time.monotonic() < end:
            hb = link.recv_match("HEARTBEAT", None, None, 1.0)
            if hb is not None:
                seen.add(hb.get_srcSystem())
        assert seen == {1, 2, 3, 4, 100}, (seen, fly.poll())
        hb = wait(link, "HEARTBEAT")
        assert (hb.autopilot, hb.type, hb.custom_mode) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR, HOLD)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert wait(link, "EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
        pos = wait(link, "GLOBAL_POSITION_INT")
        assert abs(pos.lat - LAT0 * 1e7) < 20 and abs(pos.relative_alt - 500) < 20  # the box's centre

        # nothing to start yet; an unsupported item is refused, naming it
        link.send(100, START)
        assert wait(link, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START).result == \
            M.MAV_RESULT_DENIED
        servo = [*items()[:2], (M.MAV_CMD_DO_SET_SERVO, 2, (1, 1500, 0, 0), 0, 0, 0.0)]
        result, _ = upload(link, servo)
        assert result == M.MAV_MISSION_UNSUPPORTED
        assert wait(link, "STATUSTEXT", lambda m: "not supported" in m.text).text == \
        "Mission item 2: MAV_CMD_DO_SET_SERVO not supported"

        mission = items()
        result, sent = upload(link, mission)
        assert result == M.MAV_MISSION_ACCEPTED and sent == set(range(len(mission)))
        link.send(100, M.MAVLink_mission_request_list_message(100, 1, 0))
        assert wait(link, "MISSION_COUNT").count == len(mission)
        for k, it in enumerate(mission):  # read back: what was sent
            link.send(100, M.MAVLink_mission_request_int_message(100, 1, k, 0))
            m = wait(link, "MISSION_ITEM_INT", lambda m, k=k: m.seq == k)
            assert (m.command, m.frame, m.x, m.y) == (it[0], it[1], it[3], it[4]) and m.z == it[5]
        link.send(100, M.MAVLink_mission_ack_message(100, 1, M.MAV_MISSION_ACCEPTED, 0))

        link.send(100, START)
        assert wait(link, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START).result == \
            M.MAV_RESULT_ACCEPTED
        link.send(100, M.MAVLink_mission_clear_all_message(100, 1, 0))  # not under a flying mission
        assert wait(link, "MISSION_ACK").type == M.MAV_MISSION_DENIED
        out, err, seen = fly_watching(link, fly, ("MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"))
    finally:
        stop(fly)
        link.close()
    assert fly.returncode == 0 and out.splitlines()[0] == "status: completed", out + err[-3000:]
    assert "mission started: 8 items" in err
    nav = [k for k, it in enumerate(mission) if it[0] != M.MAV_CMD_DO_CHANGE_SPEED]
    reached = [m.seq for m in seen if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == nav, reached  # every item reached, in order
    assert {m.seq for m in seen if m.get_type() == "MISSION_CURRENT"} >= set(range(len(mission)))
    assert {TAKEOFF, MISSION, LAND} <= {m.custom_mode for m in seen if m.get_type() == "HEARTBEAT"}
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert all(p["outcome"] == "completed" for p in s["operation"]["phases"])
    assert s["payload_vehicle"]["uploads"] == 1 and s["payload_vehicle"]["refused"] == 1
    p = np.load(tmp_path / "fly" / "flight.npz")["payload_pos"]
    for w in WAYPOINTS:  # within the 0.3 m acceptance radius
        assert np.linalg.norm(p - w, axis=1).min() < 0.3, w
    assert np.linalg.norm(p[-1, :2] - (2.0, 2.0)) < 0.3 and abs(p[-1, 2] - 0.5) < 0.01


def test_an_operator_holds_the_payload_mid_route_then_lands_it_where_it_is(tmp_path):
    """Hold (DO_SET_MODE AUTO.LOITER) while the route flies: the path eases to a stop, the mode
    shows Hold, no item is reached while held; then Land (MAV_CMD_NAV_LAND): the payload is set
    down below where it was held and the fleet lands; the route's outcome says so."""
    offset = 2450
    link = GcsLink(14550 + offset)
    fly = start_fly(tmp_path, offset, "--lockstep")
    try:
        assert link.recv_match("HEARTBEAT", 100, None, 60.0) is not None, fly.poll()
        mission = items()
        assert upload(link, mission)[0] == M.MAV_MISSION_ACCEPTED
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 4, 0, 0, 0, 0))
        assert wait(link, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE).result == \
            M.MAV_RESULT_ACCEPTED  # AUTO.MISSION: the start, as QGroundControl and MAVSDK send it
        assert wait(link, "MISSION_ITEM_REACHED", lambda m: m.seq == 3, timeout=120.0)  # on the route
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))
        assert wait(link, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE).result == \
            M.MAV_RESULT_ACCEPTED
        assert wait(link, "HEARTBEAT", lambda m: m.custom_mode == HOLD, timeout=5.0)
        link.drain()
        held, end = [], time.monotonic() + 4.0  # ~20 s of sim time in lockstep
        while time.monotonic() < end:
            m = link.recv_match(("GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED"), 100, None, 0.5)
            if m is not None:
                held.append(m)
        assert not [m for m in held if m.get_type() == "MISSION_ITEM_REACHED"]
        fixes = [m for m in held if m.get_type() == "GLOBAL_POSITION_INT"]
        east_north = np.array([enu(m) for m in fixes])
        assert len(fixes) > 10, len(fixes)
        # the path stopped (it ran at 1.5 m/s: 30 m in this window), and so did the payload but for
        # the gusts' push (they move a payload hovering on its reference up to 0.37 m; 0.43 m seen)
        assert np.linalg.norm(east_north - east_north[-1], axis=1).max() < 1.0, east_north
        where = fixes[-1]
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))
        assert wait(link, "COMMAND_ACK", lambda m: m.command == M.MAV_CMD_NAV_LAND).result == \
            M.MAV_RESULT_ACCEPTED
        out, err = fly.communicate(timeout=600)
    finally:
        stop(fly)
        link.close()
    assert fly.returncode == 0 and out.splitlines()[0] == "status: completed", out + err[-3000:]
    assert "operator: Hold at t = " in err and "operator: Land at t = " in err
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    outcome = {p["phase"]: p["outcome"] for p in s["operation"]["phases"]}
    assert outcome["route"] == "aborted" and outcome["done"] == "completed", outcome
    p = np.load(tmp_path / "fly" / "flight.npz")["payload_pos"]
    # below where it was held (the last fix before the command; the gusts move it meanwhile)
    assert np.linalg.norm(p[-1, :2] - enu(where)) < 0.5 and abs(p[-1, 2] - 0.5) < 0.01


def param_set(link, name, value):
    """PARAM_SET, answered by the PARAM_VALUE of what the parameter now holds."""
    link.send(100, M.MAVLink_param_set_message(100, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    return wait(link, "PARAM_VALUE", lambda m: m.param_id == name).param_value


def ack(link, command):
    return wait(link, "COMMAND_ACK", lambda m: m.command == command).result


def settle(link, goal, sim_s, send=None):
    """The sim times and the distances from ``goal`` (east, north, height over home) of the
    payload's fixes over the next ``sim_s`` of simulated time. GLOBAL_POSITION_INT's
    time_boot_ms is the flight's clock, so a loaded machine's slower lockstep measures the same
    stretch of flight. ``send`` (a streamed target) is called every 0.2 s of wall time. The
    fixes read earlier and kept while waiting for other messages are left out: they are old."""
    link.drop("GLOBAL_POSITION_INT")
    fixes, end, next_send = [], time.monotonic() + 120.0, 0.0
    while time.monotonic() < end and (len(fixes) < 2 or fixes[-1][0] - fixes[0][0] < sim_s):
        if send is not None and time.monotonic() >= next_send:
            send()
            next_send = time.monotonic() + 0.2
        m = link.recv_match("GLOBAL_POSITION_INT", 100, None, 0.2)
        if m is not None:
            fixes.append((m.time_boot_ms * 1e-3, *enu(m), m.relative_alt * 1e-3))
    assert len(fixes) >= 2, f"{len(fixes)} payload fixes in 120 s"
    fixes = np.array(fixes)
    return fixes[:, 0], np.linalg.norm(fixes[:, 1:] - goal, axis=1)


def said(link, start: str) -> str:
    """The STATUSTEXT that starts with ``start``, its chunks joined (MAVLink 2's id, chunk_seq)."""
    m = wait(link, "STATUSTEXT", lambda m: m.text.startswith(start))
    text = m.text
    while m.id and len(m.text) == 50:
        m = wait(link, "STATUSTEXT", lambda c, k=m.chunk_seq + 1, i=m.id: (c.id, c.chunk_seq) == (i, k))
        text += m.text
    return text


def polar_deg(d):
    return np.degrees(np.arccos(np.clip(d[..., 2], -1.0, 1.0)))


def test_an_operator_widens_the_formation_sends_the_payload_elsewhere_rejoins_and_returns_home(tmp_path):
    """On an uploaded route, in flight: QL_CABLE_ANG 25 -> 30 deg (the envelope refusing a
    cable bound too tight for it); a go-to by DO_REPOSITION (COMMAND_INT, height over home): the
    mode shows Hold and the payload comes to rest within 0.3 m of the point; one below the set-down
    height is refused; a second one streamed as SET_POSITION_TARGET_GLOBAL_INT is flown too;
    Mission rejoins the route where it was left and its next waypoint is reached; RTL
    (MAV_CMD_NAV_RETURN_TO_LAUNCH) sets the payload down where it lifted off, the fleet lands."""
    offset = 2550
    link = GcsLink(14550 + offset)
    fly = start_fly(tmp_path, offset, "--lockstep")
    first, second = np.array([6.0, 6.0, 8.0]), np.array([6.0, 1.0, 7.0])
    try:
        assert link.recv_match("HEARTBEAT", 100, None, 60.0) is not None, fly.poll()
        assert upload(link, items())[0] == M.MAV_MISSION_ACCEPTED
        link.send(100, START)
        assert ack(link, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
        assert wait(link, "MISSION_ITEM_REACHED", lambda m: m.seq == 3, timeout=120.0)
        assert param_set(link, "QL_CABLE_ANG", 30.0) == 30.0
        assert param_set(link, "QL_ENV_CABLE", 45.0) == 60.0  # refused: the cables lean 41.4 deg now
        assert wait(link, "STATUSTEXT", lambda m: "refused" in m.text).text == \
            "Param refused: QL_ENV_CABLE 45 < 51.4 (cable 41.4)"

        lat, lon, _ = ned_to_geodetic((first[1], first[0], 0.0), LAT0, LON0, ALT0)
        link.send(100, M.MAVLink_command_int_message(
            100, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
            M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan, round(lat * 1e7), round(lon * 1e7), first[2]))
        assert ack(link, M.MAV_CMD_DO_REPOSITION) == M.MAV_RESULT_ACCEPTED
        assert wait(link, "HEARTBEAT", lambda m: m.custom_mode == HOLD, timeout=5.0)
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_DO_REPOSITION, 0, -1, 0, 0, math.nan,
                                                      lat, lon, ALT0 + 0.5))  # AMSL: 0.5 m over the ground
        assert ack(link, M.MAV_CMD_DO_REPOSITION) == M.MAV_RESULT_DENIED
        assert said(link, "Go-to") == \
            "Go-to refused: 0.5 m over the ground is below the set-down height (1.5 m)"  # in two chunks
        t, off = settle(link, first, 20.0)  # the 5 m leg takes ~10 s
        assert off[t > t[-1] - 5.0].max() < 0.3, off  # the last 5 s of the hold

        lat, lon, _ = ned_to_geodetic((second[1], second[0], 0.0), LAT0, LON0, ALT0)
        target = M.MAVLink_set_position_target_global_int_message(
            0, 100, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, round(lat * 1e7),
            round(lon * 1e7), second[2], 0, 0, 0, 0, 0, 0, 0, 0)
        # streamed, as an offboard script would
        t, off = settle(link, second, 20.0, send=lambda: link.send(100, target))
        assert off[t > t[-1] - 5.0].max() < 0.3, off

        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 4, 0, 0, 0, 0))
        assert ack(link, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        assert wait(link, "MISSION_ITEM_REACHED", lambda m: m.seq == 4, timeout=60.0)
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0,
                                                      0, 0, 0, 0, 0, 0, 0))
        assert ack(link, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
        rtl = (4 << 16) | (5 << 24)
        assert wait(link, "HEARTBEAT", lambda m: m.custom_mode == rtl, timeout=5.0)
        out, err, said_then = fly_watching(link, fly, "STATUSTEXT")
    finally:
        stop(fly)
        link.close()
    assert fly.returncode == 0 and out.splitlines()[0] == "status: completed", out + err[-3000:]
    # the operator reads the end where the payload is (and each phase on the way)
    texts = joined_texts(said_then)
    assert "completed: the payload set down, every vehicle landed and disarmed" in texts, texts
    assert {"Payload: setdown", "Payload: done"} <= set(texts), texts
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    orders = [(o["order"], o["done"]) for o in s["operator_orders"]]
    assert orders == [("set QL_CABLE_ANG = 30", True), ("goto", True), ("goto", True), ("resume", True),
                      ("rtl", True)], orders
    phases = [p["phase"] for p in s["operation"]["phases"]]
    assert phases[3:] == ["route", "goto", "goto", "rejoin", "route", "return", "transfer", "setdown",
                          "slacken", "land", "done"], phases
    log = np.load(tmp_path / "fly" / "flight.npz")
    t, p = log["t"], log["payload_pos"]
    at = {o["order"]: o["t_s"] for o in s["operator_orders"]}
    before = polar_deg(log["desired_dir"][np.searchsorted(t, at["set QL_CABLE_ANG = 30"]) - 1])
    held = polar_deg(log["desired_dir"][np.searchsorted(t, at["resume"]) - 1])
    # (flying, the formation tilts toward the path's acceleration: each cable a few degrees off)
    assert abs(before.mean() - 34.8) < 1.0 and np.allclose(held, 41.4, atol=0.5), (before, held)
    assert np.hypot(*p[-1, :2]) < 0.3 and abs(p[-1, 2] - 0.5) < 0.01, p[-1]  # where it lifted off


def test_bad_fields_are_refused_and_counted_and_the_vehicle_answers_on():
    """NaN modes and coordinates reach the payload vehicle over a real socket: counted, never
    raised (they would end the ground station's flight), and it answers what comes next."""
    from quadlift.gcs.payload_vehicle import PayloadVehicle

    from quadlift.mission import load_mission

    link = GcsLink(36550)
    pv = PayloadVehicle(load_mission(ROOT / "missions" / "lift.toml"), "127.0.0.1", 36620, "127.0.0.1", 36550)
    try:
        pv.serve(time.monotonic())  # its first heartbeat tells the link where it is
        assert wait(link, "HEARTBEAT", timeout=2.0)
        link.send(100, M.MAVLink_command_long_message(100, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, math.nan, math.nan,
                                                      0, 0, 0, 0))
        link.send(100, M.MAVLink_mission_count_message(100, 1, 1, 0))
        link.send(100, M.MAVLink_mission_item_message(100, 1, 0, 3, 22, 0, 1, 0, 0, 0, math.nan, math.nan,
                                                      math.inf, 5.0, 0))
        link.send(100, M.MAVLink_param_request_list_message(100, 1))
        end = time.monotonic() + 2.0
        while pv.counters["bad_input"] < 2 and time.monotonic() < end:
            pv.serve(time.monotonic())
            time.sleep(0.01)
        assert pv.counters["bad_input"] == 2
        names = {wait(link, "PARAM_VALUE", timeout=2.0).param_id for _ in range(len(pv.params))}
        assert names == {"QL_RT_SPEED", "QL_RT_ACCEL", "NAV_ACC_RAD", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST",
                         "QL_CABLE_ANG", "QL_ENV_ERR", "QL_ENV_CABLE"}
        assert not pv.missions.items and not pv.start_asked
    finally:
        pv.close()
        link.close()


def test_an_item_passed_between_two_updates_is_reached():
    """The payload moves ~10 cm between the vehicle's updates at a lockstep's pace (and more at a
    higher speed-up): a waypoint it passed within its radius between two of them is reached,
    though neither position is within it."""
    from quadlift.gcs.payload_vehicle import PayloadVehicle
    from quadlift.mavlink_bridge.mission_protocol import MissionItem

    from quadlift.mission import load_mission

    pv = PayloadVehicle(load_mission(ROOT / "missions" / "lift.toml"), "127.0.0.1", 36690, "127.0.0.1", 36590)
    try:
        pv.load([MissionItem(*it[:2], it[2], *it[3:]) for it in items()])
        zero, level = np.zeros(3), [1.0, 0.0, 0.0, 0.0]
        pv.update(20.0, [0.0, 0.0, 5.0], zero, level, "climb", True)
        pv.update(21.0, [0.0, 0.0, 5.0], zero, level, "route", True)  # the take-off item is reached
        assert pv.summary()["reached"] == 1
        pv.update(22.0, [-0.5, 2.9, 5.0], zero, level, "route", True)  # 0.51 m from (0, 3, 5)
        pv.update(22.1, [0.5, 2.9, 5.0], zero, level, "route", True)  # 0.51 m; between: 0.1 m
        assert pv.summary()["reached"] == 3  # (the speed change, then the waypoint: seq 2)
    finally:
        pv.close()


def test_orders_that_need_an_operation_are_denied_on_a_mission_without_one():
    """The paper's in-air flight (missions/paper.toml, no [operation], no ground): a go-to, a
    return and a landing are denied over a real socket, each with the reason."""
    from quadlift.gcs.payload_vehicle import PayloadVehicle

    from quadlift.mission import load_mission

    link = GcsLink(36595)
    paper = load_mission(ROOT / "missions" / "paper.toml")
    pv = PayloadVehicle(paper, "127.0.0.1", 36695, "127.0.0.1", 36595)
    try:
        pv.update(30.0, [0.0, 4.0, 16.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0], "route", True)
        pv.serve(time.monotonic())
        assert wait(link, "HEARTBEAT", timeout=2.0)
        commands = [M.MAVLink_command_int_message(100, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                  M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                                                  round(LAT0 * 1e7), round(LON0 * 1e7), 16.0),
                    *(M.MAVLink_command_long_message(100, 1, cmd, 0, 0, 0, 0, 0, 0, 0, 0)
                      for cmd in (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LAND))]
        results, texts = [], []
        for msg in commands:
            link.send(100, msg)
            end, acked = time.monotonic() + 2.0, False
            while time.monotonic() < end and not acked:
                pv.serve(time.monotonic())
                m = link.recv_match(("COMMAND_ACK", "STATUSTEXT"), 100, None, 0.05)
                if m is not None and m.get_type() == "COMMAND_ACK":
                    results.append(m.result)
                    acked = True
                elif m is not None:
                    texts.append(m)
        while (m := link.recv_match("STATUSTEXT", 100, None, 0.1)) is not None:
            texts.append(m)
        assert results == [M.MAV_RESULT_DENIED] * 3, results
        said = [t for t in joined_texts(texts) if not t.startswith("Payload: ")]
        why = "denied: the mission has no [operation] (no ground to set the payload down on)"
        assert said == [f"{what} {why}" for what in ("Go-to", "Return", "Land")], said
        assert not pv.requests
    finally:
        pv.close()
        link.close()


def test_the_cable_angle_parameter_scales_an_uneven_formation_by_its_largest_angle():
    """missions/hexa.toml's cables lean 8.5 to 33.9 deg in roll and pitch: QL_CABLE_ANG shows
    the largest, 33.9, and 30 asks the station for every angle times 30 / 33.9 (scaling by the
    smallest, 8.5, would have asked for 106 deg)."""
    from quadlift.gcs.payload_vehicle import PayloadVehicle

    from quadlift.mission import load_mission

    link = GcsLink(36596)
    pv = PayloadVehicle(load_mission(ROOT / "missions" / "hexa.toml"), "127.0.0.1", 36696, "127.0.0.1", 36596)
    try:
        assert pv.params["QL_CABLE_ANG"] == pytest.approx(33.85, abs=0.01)
        pv.serve(time.monotonic())
        assert wait(link, "HEARTBEAT", timeout=2.0)
        link.send(100, M.MAVLink_param_set_message(100, 1, b"QL_CABLE_ANG", 30.0, M.MAV_PARAM_TYPE_REAL32))
        end, value = time.monotonic() + 2.0, None
        while value is None and time.monotonic() < end:
            pv.serve(time.monotonic())
            m = link.recv_match("PARAM_VALUE", 100, None, 0.05)
            value = None if m is None else m.param_value
        assert value == 30.0 and pv.requests == [("set", "QL_CABLE_ANG", 30.0)]
        assert 30.0 / pv.angle0_deg == pytest.approx(0.886, abs=0.001)
    finally:
        pv.close()
        link.close()
