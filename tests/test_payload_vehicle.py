"""The payload as a MAVLink vehicle (gcs.payload_vehicle), with real peers over real sockets.

A pymavlink script acts as QGroundControl on the GCS port: it sees the four vehicles and the
payload (system 100), uploads a mission to the payload (take-off, five waypoints, land), reads
it back, starts it, and watches MISSION_CURRENT and MISSION_ITEM_REACHED while
`quadlift fly --lockstep --await-mission` flies it from the ground and back.
"""

import json
import math
import subprocess
import sys
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.frames import ned_to_geodetic
from quadlift.mavlink_bridge.gcs_link import GcsLink

from tests.sitl_proc import ROOT
from tests.test_gcs import ENV

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0  # missions/lift.toml's origin (PX4 SITL's home)
WAYPOINTS = [(0.0, 3.0, 5.0), (3.0, 3.0, 5.0), (3.0, -1.0, 6.0), (0.0, -2.0, 5.0), (-2.0, 0.0, 5.0)]  # ENU


START = M.MAVLink_command_long_message(100, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
TAKEOFF, MISSION, LAND = ((4 << 16) | (sub << 24) for sub in (2, 4, 6))  # PX4's AUTO.* custom modes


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


def item_msg(seq, it):
    cmd, frame, p, x, y, z = it
    return M.MAVLink_mission_item_int_message(100, 1, seq, frame, cmd, 0, 1, *p, x, y, z, 0)


def wait(link, kind, pred=lambda m: True, timeout=10.0):
    m = link.recv_match(kind, 100, pred, timeout)
    assert m is not None, f"no {kind} from the payload vehicle in {timeout} s"
    return m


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


def test_a_mission_uploaded_to_the_payload_vehicle_flies_from_the_ground_and_back(tmp_path):
    offset = 2300
    link = GcsLink(14550 + offset)
    cmd = [sys.executable, "-m", "quadlift.cli", "fly", "missions/lift.toml", "--lockstep", "--quiet",
           "--out", str(tmp_path / "fly"), "--port-offset", str(offset), "--await-mission", "120"]
    fly = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen, end = set(), time.monotonic() + 60.0
        while seen != {1, 2, 3, 4, 100} and time.monotonic() < end:
            hb = link.recv_match("HEARTBEAT", None, None, 1.0)
            if hb is not None:
                seen.add(hb.get_srcSystem())
        assert seen == {1, 2, 3, 4, 100}, (seen, fly.poll())
        hb = wait(link, "HEARTBEAT")
        assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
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
        reached, current, modes = [], set(), set()
        stop = threading.Event()

        def watch():
            while not stop.is_set():
                m = link.recv_match(("MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"), 100, None, 0.5)
                if m is None:
                    continue
                if m.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(m.seq)
                elif m.get_type() == "MISSION_CURRENT":
                    current.add(m.seq)
                else:
                    modes.add(m.custom_mode)

        t = threading.Thread(target=watch, daemon=True)
        t.start()
        out, err = fly.communicate(timeout=600)
        stop.set()
        t.join()
    finally:
        if fly.poll() is None:
            fly.kill()
        link.close()
    assert fly.returncode == 0 and out.splitlines()[0] == "status: completed", out + err[-3000:]
    assert "mission started: 8 items" in err
    nav = [k for k, it in enumerate(mission) if it[0] != M.MAV_CMD_DO_CHANGE_SPEED]
    assert reached == nav, reached  # every item reached, in order
    assert current >= set(range(len(mission)))
    assert {TAKEOFF, MISSION, LAND} <= modes
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert all(p["outcome"] == "completed" for p in s["operation"]["phases"])
    assert s["payload_vehicle"]["uploads"] == 1 and s["payload_vehicle"]["refused"] == 1
    p = np.load(tmp_path / "fly" / "flight.npz")["payload_pos"]
    for w in WAYPOINTS:  # within the 0.3 m acceptance radius
        assert np.linalg.norm(p - w, axis=1).min() < 0.3, w
    assert np.linalg.norm(p[-1, :2] - (2.0, 2.0)) < 0.3 and abs(p[-1, 2] - 0.5) < 0.01
