"""A ground station over an impaired link: retransmission, determinism, the envelope, junk.

Real processes and sockets: `quadlift fly` starts `quadlift sitl` and `quadlift gcs`; the
retransmission test puts a pymavlink vehicle that ignores the first two commands on a
real UDP socket against the station's FleetLink.
"""

import json
import os
import random
import socket
import subprocess
import sys
import threading
import time

import quadlift.mavlink_bridge  # noqa: F401
from pymavlink.dialects.v20 import common as M
from quadlift.gcs.fleet_link import FleetLink

from tests.sitl_proc import ROOT
from tests.test_gcs import ENV, WALL_FIELDS, fly, short_paper


def test_a_command_is_retransmitted_with_its_confirmation_counted_up():
    """A vehicle that drops the first two COMMAND_LONGs: the third (confirmation 2) is acked,
    and servicing never blocks (the station streams setpoints meanwhile)."""
    veh = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    veh.bind(("127.0.0.1", 0))
    veh.settimeout(0.05)
    vport = veh.getsockname()[1]
    fl = FleetLink(1, "127.0.0.1", 0, "127.0.0.1", vport)
    parser, out = M.MAVLink(None), M.MAVLink(None, srcSystem=1, srcComponent=1)
    seen, stop = [], threading.Event()

    def vehicle():
        while not stop.is_set():
            try:
                data, addr = veh.recvfrom(2048)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG":
                    seen.append(m.confirmation)
                    if len(seen) > 2:
                        veh.sendto(M.MAVLink_command_ack_message(m.command, 0).pack(out), addr)

    th = threading.Thread(target=vehicle, daemon=True)
    th.start()
    try:
        t0 = time.perf_counter()
        pend = fl.start_command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1,), None, t0, timeout_s=0.1, tries=5)
        calls, longest = 0, 0.0
        while not pend.service(time.perf_counter()) and time.perf_counter() - t0 < 3.0:
            c0 = time.perf_counter()
            fl.poll(0.005)
            longest = max(longest, time.perf_counter() - c0)
            calls += 1
        assert pend.result == {0: M.MAV_RESULT_ACCEPTED}
        assert seen[:3] == [0, 1, 2]
        assert fl.counters["command_retries"] == 2
        assert calls > 20 and longest < 0.05  # never waited for the answer inside a call
    finally:
        stop.set()
        th.join(1.0)
        fl.close()
        veh.close()


def _impaired_args():
    return ["--lockstep", "--link-delay", "10", "--link-jitter", "3", "--link-loss", "0.05",
            "--link-duplicate", "0.02", "--link-reorder", "0.02", "--link-seed", "4"]


def test_an_impaired_lockstep_flight_repeats_bit_for_bit(tmp_path):
    mission = short_paper(tmp_path, duration=10.0)
    runs = []
    for k in range(2):
        r = fly(mission, tmp_path / f"run{k}", *_impaired_args(), offset=610)
        assert r.returncode == 0, r.stdout + r.stderr
        assert r.stdout.splitlines()[0] == "status: completed"
        runs.append(json.loads((tmp_path / f"run{k}" / "summary.json").read_text()))
    a, b = ({k: v for k, v in s.items() if k not in WALL_FIELDS} for s in runs)
    assert a == b
    imp = [s["sim"]["impairments"] for s in runs]
    assert imp[0] == imp[1] and imp[0]["api_down"]["lost"] > 0 and imp[0]["payload"]["mean_delay_ms"] > 5
    assert a["link_delay"]["uplink_ms"] == 10.0


def test_leaving_the_envelope_ends_diverged_with_the_fleet_in_hold(tmp_path):
    mission = short_paper(tmp_path, duration=10.0)
    text = mission.read_text().replace("[safety]", "[safety]\ncheck_from_s = 1.0")
    mission.write_text(text.replace("payload_error_m = 2.0", "payload_error_m = 0.001"))
    r = fly(mission, tmp_path / "out", "--lockstep", offset=620)
    assert r.returncode == 5, r.stdout + r.stderr
    first = r.stdout.splitlines()[0]
    assert first.startswith("status: diverged: payload ") and "(bound 0.001 m)" in first
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "diverged" and s["held_vehicles"] == [1, 2, 3, 4]
    assert 1.0 <= s["duration_s"] < 1.1


def test_junk_cannot_hang_a_lockstep_flight(tmp_path):
    """Random, truncated, bit-flipped and replayed frames at every port of both processes: the
    flight ends by itself (completed, or lost within the station's give-up bound)."""
    mission = short_paper(tmp_path, duration=10.0)
    off = 630
    ports = [p + off + i for p in (18570, 14580, 14540) for i in range(4)]
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
    frames = [hb.pack(M.MAVLink(None, srcSystem=s, srcComponent=1)) for s in (1, 2, 255, 200)]
    stop = threading.Event()

    def junk():
        rnd, sock, sent = random.Random(1), socket.socket(socket.AF_INET, socket.SOCK_DGRAM), 0
        while not stop.is_set() and sent < 60000:
            f = rnd.choice(frames)
            kind = rnd.randrange(4)
            data = (rnd.randbytes(rnd.randrange(1, 300)) if kind == 0 else f[:rnd.randrange(1, len(f))]
                    if kind == 1 else bytes(b ^ (1 << rnd.randrange(8)) if rnd.random() < 0.05 else b
                                            for b in f) if kind == 2 else f)
            sock.sendto(data, ("127.0.0.1", rnd.choice(ports)))
            sent += 1
            if sent % 200 == 0:
                time.sleep(0.01)

    th = threading.Thread(target=junk, daemon=True)
    th.start()
    t0 = time.perf_counter()
    try:
        r = fly(mission, tmp_path / "out", "--lockstep", offset=off, timeout=200)
    finally:
        stop.set()
        th.join(2.0)
    assert time.perf_counter() - t0 < 150
    assert r.returncode in (0, 3), r.stdout + r.stderr
    assert r.stdout.splitlines()[0].startswith(("status: completed", "status: lost"))
    vc = json.loads((tmp_path / "out" / "sitl_summary.json").read_text())["vehicle_counters"]
    assert vc["other_heartbeats"] > 0  # the junk's valid quadrotor heartbeats: not a ground station's


def test_bad_link_flags_get_one_line_errors(tmp_path):
    cmd = [sys.executable, "-m", "quadlift.cli", "fly", "--link-loss", "1.5", "--out", str(tmp_path)]
    r = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "--link-loss" in r.stderr and "got 1.5" in r.stderr
    cmd[4:6] = ["--link-outage", "soon"]
    r = subprocess.run(cmd, cwd=ROOT, env=dict(ENV, PYTHONPATH=str(ROOT)), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "--link-outage: got 'soon'" in r.stderr
    assert os.path.isdir(tmp_path)


def test_the_smith_predictor_flies_a_radio_link_that_diverges_without_it(tmp_path):
    """25 +- 5 ms one way (a 50 ms round trip), +50 % mass error: the formation loop's 20 rad/s
    velocity loop loses its phase margin to the delay unless the station carries the states
    through what it commanded (quadlift.control.align.CommandHistory)."""
    mission = short_paper(tmp_path, duration=14.0)
    link = ["--lockstep", "--link-delay", "25", "--link-jitter", "5"]
    r = fly(mission, tmp_path / "smith", *link, offset=630)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    s = json.loads((tmp_path / "smith" / "summary.json").read_text())
    assert s["windows"][0]["rms_m"]["norm"] < 0.15
    r = fly(mission, tmp_path / "raw", *link, "--no-predict", offset=640)
    assert r.returncode == 5 and r.stdout.startswith("status: diverged: "), r.stdout + r.stderr


def test_an_outage_holds_the_fleet_pauses_the_mission_and_eases_it_back_in(tmp_path):
    """2 s with every link cut at t = 9 s: the station holds the fleet, pauses the mission's
    clock, takes the fleet back (the Hold it was still retrying dropped, or it would land after
    the OFFBOARD request), eases the clock back in from where the payload is on its path and
    flies on, the payload within 1 m of its reference."""
    import numpy as np

    from quadlift.control.clock import EASE_S as RESUME_EASE_S
    from quadlift.mission import load_mission
    from quadlift.reference import reference_track

    mission = short_paper(tmp_path, duration=14.0)
    r = fly(mission, tmp_path / "out", "--lockstep", "--link-outage", "9:2", offset=660)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["stale_events"] == 1 and s["reengaged"] == 1
    assert 0.5 * RESUME_EASE_S < s["reference_paused_s"] < 2.0 + 0.5 * RESUME_EASE_S
    d = np.load(tmp_path / "out" / "flight.npz")
    ok = ~np.isnan(d["fast_t"])
    t, ref_t = d["fast_t"][ok], d["fast_ref_t"][ok]
    assert np.all(ref_t[t < 9.0] == t[t < 9.0]) and np.allclose(t[-1] - ref_t[-1], s["reference_paused_s"])
    ref = reference_track(load_mission(mission).reference, ref_t)[0]
    err = np.linalg.norm(ref - d["fast_payload_pos"][ok], axis=1)
    assert err[t >= 8.0].max() < 1.0
    log = (tmp_path / "out" / "sitl.log").read_text()
    assert log.count("-> OFFBOARD") == 8  # engaged once, taken back once: never held twice


def test_re_engaging_after_an_outage_with_half_the_true_masses_is_bumpless(tmp_path):
    """Issue 14's bound: 2 s with every link cut at 30 s, on the paper's path (0.75 m/s, curving),
    nominal masses 50 % low, no wind: in the 10 s after the station takes the fleet back, the
    payload stays within 0.3 m of its reference (measured 0.16 m; 0.47 m while a vehicle's
    failsafe flew back to where its setpoints had stopped and set the payload swinging)."""
    import numpy as np

    from quadlift.mission import load_mission
    from quadlift.reference import reference_track

    mission = short_paper(tmp_path, duration=42.0)
    r = fly(mission, tmp_path / "out", "--lockstep", "--mass-error", "-0.5", "--set", "wind.enabled=false",
            "--link-outage", "30:2", offset=670)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    d = np.load(tmp_path / "out" / "flight.npz")
    ok = ~np.isnan(d["fast_t"])
    t, ref_t = d["fast_t"][ok], d["fast_ref_t"][ok]
    back = t[t > 30.0].min()  # the first sample the station had again
    assert 31.9 < back < 32.5, back
    ref = reference_track(load_mission(mission).reference, ref_t)[0]
    err = np.linalg.norm(ref - d["fast_payload_pos"][ok], axis=1)
    window = (t >= back) & (t < back + 10.0)
    assert err[window].max() < 0.3, err[window].max()


def test_a_vehicle_link_moves_only_to_a_ground_station_heartbeat():
    """Whom a vehicle's link answers (mavlink_bridge/link.py): a stray quadrotor's HEARTBEAT from
    elsewhere never takes it; a GCS HEARTBEAT does, but not while the current peer talks."""
    from quadlift.mavlink_bridge.link import PEER_HOLD_S, UdpLink

    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    link = UdpLink("127.0.0.1", 0, "127.0.0.1", station.getsockname()[1], 1)
    here = ("127.0.0.1", link.sock.getsockname()[1])
    others = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    stray, qgc = others
    for s in (stray, qgc, station):
        s.settimeout(1.0)
    stray.bind(("127.0.0.1", 0))
    qgc.bind(("127.0.0.1", 0))

    def heartbeat(sock, mav_type, sysid):
        hb = M.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        sock.sendto(hb.pack(M.MAVLink(None, srcSystem=sysid, srcComponent=1)), here)
        time.sleep(0.05)
        return link.receive()

    def answered(sock):
        link.send(M.MAVLink_system_time_message(0, 0))
        try:
            return bool(sock.recv(1000))
        except TimeoutError:
            return False

    try:
        assert heartbeat(stray, M.MAV_TYPE_QUADROTOR, 200)  # received, acted on...
        assert link.remote == station.getsockname() and answered(station)  # ...but not answered
        assert heartbeat(qgc, M.MAV_TYPE_GCS, 255)  # no ground station heard yet: QGC takes it
        assert link.remote == qgc.getsockname() and answered(qgc)
        heartbeat(station, M.MAV_TYPE_GCS, 255)  # QGC talks: the station waits its turn
        assert link.remote == qgc.getsockname()
        time.sleep(PEER_HOLD_S + 0.1)
        heartbeat(stray, M.MAV_TYPE_QUADROTOR, 200)  # QGC quiet: still only a GCS may take it
        assert link.remote == qgc.getsockname()
        setpoint = M.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)
        stray.sendto(setpoint.pack(M.MAVLink(None, srcSystem=200, srcComponent=1)), here)  # a hot frame
        time.sleep(0.05)
        assert [m.get_type() for m in link.receive()] == ["SET_ATTITUDE_TARGET"]  # no raise, no move
        assert link.remote == qgc.getsockname()
        heartbeat(station, M.MAV_TYPE_GCS, 255)
        assert link.remote == station.getsockname() and answered(station)
        assert link.stats["peer_changes"] == 2 and link.stats["other_peer"] == 4
    finally:
        link.close()
        for s in (stray, qgc, station):
            s.close()
