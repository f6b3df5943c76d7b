"""The ground station through the protocol boundary: real `quadlift sitl` and `quadlift gcs` processes.

Lockstep flights must agree with the in-process run (one controller code path) and with
each other (determinism); in real time the station must survive its own death and a
frozen simulator; bad input gets the exact error a user sees.
"""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import payload_wire, px4
from quadlift.mavlink_bridge.gcs_link import GcsLink

from quadlift.commands.run import mission_for
from quadlift.inprocess import run_mission
from quadlift.mission import load_mission
from quadlift.reference import reference_track
from tests.sitl_proc import ROOT, SitlProc

ENV = dict(os.environ, MAVLINK20="1", PYTHONPATH=str(ROOT))
# wall-clock measurements and transport counts (heartbeats go out at 1 Hz of wall time):
# everything else in summary.json must be identical between two lockstep flights
WALL_FIELDS = {"wall_s", "realtime_factor", "loop_jitter_p99_ms", "loop_period_median_ms",
               "latency_median_ms", "latency_p99_ms", "fly_wall_s", "sim", "mission_source",
               "link_counters", "payload_counters", "payload_vehicle_link_counters", "resent_ticks",
               "keeping_up"}


def short_paper(tmp_path, duration=14.0):
    """The paper's scenario cut to ``duration`` s: no payload drop, one window 8 s .. end."""
    keep, skipping = ["events = []"], False
    for line in (ROOT / "missions" / "paper.toml").read_text().splitlines():
        if line.startswith("["):
            skipping = line.startswith(("[[events]]", "[[windows]]"))
        if not skipping:
            keep.append(line.replace("duration_s = 100.0", f"duration_s = {duration}"))
    keep += ["[[windows]]", 'name = "short"', "t0_s = 8.0", f"t1_s = {duration}"]
    path = tmp_path / "short.toml"
    path.write_text("\n".join(keep) + "\n")
    return path


def fly(mission, out, *args, offset=0, timeout=240):
    cmd = [sys.executable, "-m", "quadlift.cli", "fly", str(mission), "--out", str(out), "--quiet",
           "--port-offset", str(offset), *args]
    return subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=timeout)


def gcs_proc(mission, out, base, endpoint, *args):
    """A `quadlift gcs` against a SitlProc(base) (its API links are base+200+i, from base+300+i)."""
    cmd = [sys.executable, "-m", "quadlift.cli", "gcs", str(mission), "--out", str(out), "--quiet",
           "--api-base", str(base + 200), "--vehicle-base", str(base + 300), "--zenoh", endpoint, *args]
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def control_numbers(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_FIELDS}


def rms(summary: dict) -> list[float]:
    return [w["rms_m"]["norm"] for w in summary["windows"]]


# ---------------------------------------------------------------------------------------------


def test_sixteen_vehicles_fly_through_the_protocol_boundary(tmp_path):
    """Past PX4's ten-instance port plan (vehicle 11's API link would be the GCS port): 16
    vehicles arm, take OFFBOARD and fly the circle in lockstep, and the path matches the
    in-process run's within 5 mm (MAVLink's float32 fields)."""
    text = (ROOT / "missions" / "hexa.toml").read_text().replace("count = 6", "count = 16")
    text = text.replace("duration_s = 60.0", "duration_s = 4.0").replace("t1_s = 60.0", "t1_s = 4.0")
    mission = tmp_path / "sixteen.toml"
    # (the start-up climb of the +50 % mass error takes the payload metres above the circle: a
    # wide envelope, as this test is about the ports)
    mission.write_text(text.replace("t0_s = 20.0", "t0_s = 2.0") + "\n[safety]\npayload_error_m = 20.0\n")
    r = fly(mission, tmp_path / "fly", "--lockstep", offset=1500)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.splitlines()[0] == "status: completed"
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert s["ticks"] == 800 and s["missed_ticks"] == 0
    assert "gcs: armed, OFFBOARD at sim time 0.000 s" in r.stderr
    assert (tmp_path / "fly" / "vehicle16.tlog").stat().st_size > 0
    _, ref_log = run_mission(mission_for(mission))
    path = np.load(tmp_path / "fly" / "flight.npz")["fast_payload_pos"]
    assert np.linalg.norm(path - ref_log.arrays()["fast_payload_pos"], axis=1).max() < 5e-3


def test_lockstep_fly_matches_the_in_process_run(tmp_path):
    """missions/paper.toml, seed 1: the payload's path the same as `quadlift run`'s (within 1 um)
    until a cable first goes slack after the drop (measured 1.7e-8 m until 69.8 s), and both
    windows' RMS within 1 mm over the 100 s. A slack cable is a kink in the plant: there the
    station's float32 telemetry (tensions ~1e-5 N apart) grows to ~1 cm of path
    (measured 11 mm at 88 s, the after-drop RMS 0.2 mm apart)."""
    r = fly(ROOT / "missions" / "paper.toml", tmp_path / "fly", "--lockstep", offset=1100)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    ref, ref_log = run_mission(mission_for(ROOT / "missions" / "paper.toml"))
    a = ref_log.arrays()
    slack = a["t"][(a["t"] > 60.0) & (a["tension"].min(axis=1) <= 0.0)]
    until = a["fast_t"] < (slack[0] if slack.size else np.inf)
    path = np.load(tmp_path / "fly" / "flight.npz")["fast_payload_pos"]
    gap = np.linalg.norm(path - a["fast_payload_pos"], axis=1)
    assert gap[until].max() < 1e-6 and until.sum() > 0.6 * until.size, (gap[until].max(), until.sum())
    for got, want in zip(rms(s), rms(ref), strict=True):
        assert abs(got - want) < 1e-3, (rms(s), rms(ref))
    assert s["clock"] == "lockstep" and s["status"] == "completed" and s["finite"]
    assert s["ticks"] == 20000 and s["missed_ticks"] == 0
    assert s["control_start_s"] == 0.0
    assert s["sim"]["sim_time_s"] >= 100.0 and s["saturation_s"] is not None
    for key in ("loop_jitter_p99_ms", "latency_median_ms"):
        assert s[key] > 0.0
    out = tmp_path / "fly"
    for name in ("flight.npz", "gcs.tlog", "vehicle1.tlog", "vehicle4.tlog", "sitl_summary.json"):
        assert (out / name).stat().st_size > 0, name
    log = np.load(out / "flight.npz")
    assert log["fast_payload_pos"].shape == (20000, 3)
    assert np.isfinite(log["tension"]).all() and np.isfinite(log["rotor_mean"][5:]).all()
    assert np.isfinite(log["gains_attitude"][5:]).all()
    assert "| ASM | before" in r.stdout


def test_two_lockstep_flights_give_identical_numbers(tmp_path):
    mission = short_paper(tmp_path)
    a = fly(mission, tmp_path / "a", "--lockstep", offset=1200)
    b = fly(mission, tmp_path / "b", "--lockstep", offset=1300)
    assert a.returncode == 0 and b.returncode == 0, (a.stderr[-2000:], b.stderr[-2000:])
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    sb = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert control_numbers(sa) == control_numbers(sb)
    pa, pb = (np.load(tmp_path / d / "flight.npz")["fast_payload_pos"] for d in "ab")
    np.testing.assert_array_equal(pa, pb)


class PayloadWatch:
    """A third-party Zenoh subscriber of the payload (what the test judges the flight by)."""

    def __init__(self, fleet, endpoint):
        import zenoh

        self.samples = []
        self.session = None
        for _ in range(50):
            try:
                config = zenoh.Config.from_json5(payload_wire.peer_config(connect=[endpoint]))
                self.session = zenoh.open(config)
                break
            except Exception:  # noqa: BLE001  the simulator's listener may not be up yet
                time.sleep(0.1)
        self.sub = self.session.declare_subscriber(
            payload_wire.payload_key(fleet),
            lambda s: self.samples.append(payload_wire.decode(bytes(s.payload))))

    def latest(self):
        return self.samples[-1]

    def since(self, t):
        return [s for s in list(self.samples) if s.t >= t]

    def close(self):
        self.sub.undeclare()
        self.session.close()


def _dead(p) -> str:
    """What a station that should be flying said, for the assertion message."""
    if p.poll() is None:
        return "station still running"
    return f"station exited {p.returncode}: {p.stderr.read()[-3000:]}"


def wait_modes(link, mode, n=4, timeout=10.0):
    """sysids whose HEARTBEAT showed ``mode`` within ``timeout`` s."""
    seen = set()
    end = time.monotonic() + timeout
    while len(seen) < n and time.monotonic() < end:
        hb = link.recv_match("HEARTBEAT", None, lambda m: m.custom_mode == mode, 0.5)
        if hb is not None:
            seen.add(hb.get_srcSystem())
    return seen


@pytest.mark.parametrize("mass_error, base", [(0.5, 31550), (-0.5, 39550)])
def test_killed_station_falls_back_to_hold_and_a_restart_resumes(tmp_path, mass_error, base):
    endpoint = f"tcp/127.0.0.1:{base - 103}"
    mission = ROOT / "missions" / "paper.toml"
    e = ("--mass-error", f"{mass_error:+g}")
    sitl = SitlProc(base, "--speedup", "2", "--zenoh", endpoint, "--fleet", "k", *e,
                    mission="missions/paper.toml")
    gcs = gcs2 = watch = link = None
    try:
        sitl.wait_ready()
        link = GcsLink(sitl.gcs_port)
        watch = PayloadWatch("k", endpoint)
        gcs = gcs_proc(mission, tmp_path / "g1", base, endpoint, "--fleet", "k", *e)
        assert wait_modes(link, px4.OFFBOARD_MODE, timeout=30.0) == {1, 2, 3, 4}, _dead(gcs)
        assert watch.latest().t < 14.0
        # the payload never moves slower than 0.75 m/s on the paper's path, and a vehicle keeps
        # its last setpoint for the whole timeout (PX4's rule): at the default 1.0 s the coast
        # alone is 0.75-1.0 m, measured 0.2-1.05 m in all; the test flies a 0.5 s timeout
        for i in range(1, 5):
            link.send(i, M.MAVLink_param_set_message(i, 1, b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32))
            echo = link.recv_match("PARAM_VALUE", i, lambda m: m.param_id == "COM_OF_LOSS_T", 3.0)
            assert echo is not None and abs(echo.param_value - 0.5) < 1e-6
        while watch.latest().t < 20.0:  # past the climb; the reference moves at ~0.75 m/s here
            time.sleep(0.05)
            assert gcs.poll() is None, _dead(gcs)
        os.kill(gcs.pid, signal.SIGKILL)
        gcs.wait()
        kill = watch.latest()
        link.drain()
        held = wait_modes(link, px4.HOLD, timeout=3.0)  # COM_OF_LOSS_T 1 s sim = 0.5 s wall
        assert held == {1, 2, 3, 4}
        while watch.latest().t < kill.t + 20.0:
            time.sleep(0.2)
        after = watch.since(kill.t)
        dev = max(np.linalg.norm(s.position - kill.position) for s in after)
        assert dev < 1.0, dev
        assert all(np.isfinite(s.position).all() for s in after)
        gcs2 = gcs_proc(mission, tmp_path / "g2", base, endpoint, "--fleet", "k", *e)
        link.drain()  # forget the OFFBOARD heartbeats sent before the failsafe
        assert wait_modes(link, px4.OFFBOARD_MODE, timeout=30.0) == {1, 2, 3, 4}, _dead(gcs2)
        t_back = watch.latest().t
        while watch.latest().t < t_back + 10.5:
            time.sleep(0.2)
            assert gcs2.poll() is None, gcs2.stderr.read()
        os.kill(gcs2.pid, signal.SIGTERM)  # a clean stop: files written, exit 130
        assert gcs2.wait(20) == 130
        s = json.loads((tmp_path / "g2" / "summary.json").read_text())
        # 10 s of sim time at 200 Hz is 2000 ticks; a loaded machine may make it skip some
        assert s["status"] == "stopped" and s["ticks"] > 1000 and s["control_start_s"] > kill.t
        assert np.isfinite([x.position for x in watch.since(t_back)]).all()
        # issue 27: it takes over where the fleet left the payload on its route (not where the
        # route has run on to: the latest pass of the route there; the figure-eight passes the
        # point the fleet held at ~20 s again at ~40 s), says so, and joins it without a bump
        joined = s["take_over"]
        assert kill.t - 2.0 < joined["route_time_s"] < s["control_start_s"] and joined["distance_m"] < 0.3
        said = gcs2.stderr.read()
        assert f"joined the route at mission time {joined['route_time_s']:.2f} s" in said, said
        d = np.load(tmp_path / "g2" / "flight.npz")
        ok = ~np.isnan(d["fast_t"])
        t, ref_t = d["fast_t"][ok], d["fast_ref_t"][ok]
        ref = reference_track(load_mission(mission).reference, ref_t)[0]
        err = np.linalg.norm(ref - d["fast_payload_pos"][ok], axis=1)
        assert t[-1] - t[0] > 9.5 and err.max() <= 0.3, err.max()
        assert sitl.alive()
    finally:
        for p in (gcs, gcs2):
            if p is not None and p.poll() is None:
                p.kill()
        if watch:
            watch.close()
        if link:
            link.close()
        assert sitl.stop() == 0


def test_a_frozen_simulator_makes_the_station_hold_then_resume(tmp_path):
    """SIGSTOP the simulator: the station sees stale data, commands Hold, and re-engages after SIGCONT."""
    base, endpoint = 32550, "tcp/127.0.0.1:32447"
    mission = short_paper(tmp_path, duration=16.0)
    sitl = SitlProc(base, "--speedup", "2", "--zenoh", endpoint, "--fleet", "f", mission=str(mission))
    gcs = None
    try:
        sitl.wait_ready()
        gcs = gcs_proc(mission, tmp_path / "g", base, endpoint, "--fleet", "f")
        err = []
        while True:
            line = gcs.stderr.readline()
            err.append(line)
            assert line, "".join(err)
            if "OFFBOARD at sim time" in line:
                break
        time.sleep(2.0)
        os.kill(sitl.p.pid, signal.SIGSTOP)
        time.sleep(1.5)
        os.kill(sitl.p.pid, signal.SIGCONT)
        out, rest = gcs.communicate(timeout=60)
        err.append(rest)
        assert gcs.returncode == 0, "".join(err)
        text = "".join(err)
        assert "payload stream silent" in text and "commanding Hold" in text
        assert "data fresh again: re-engaging OFFBOARD" in text
        s = json.loads((tmp_path / "g" / "summary.json").read_text())
        assert s["stale_events"] == 1 and s["reengaged"] == 1 and s["status"] == "completed", text
        # the station's estimate of the simulator's clock ran on through the freeze: it starts again
        assert s["clock_resets"] >= 1, s["clock_resets"]
    finally:
        if gcs is not None and gcs.poll() is None:
            gcs.kill()
        if sitl.p.poll() is None:
            os.kill(sitl.p.pid, signal.SIGCONT)
        sitl.stop()


def test_a_vehicle_that_stops_talking_is_named_and_the_flight_resumes(tmp_path):
    """Another peer turns off vehicle 3's LOCAL_POSITION_NED on its API link for 1.5 s: the
    station names the silent vehicle, holds, and re-engages when the stream is back. The silence
    comes after the paper's 16 m climb (sim time ~12 s): held during the climb's transient the
    cables swing past the envelope's 60 deg on some runs (the silence at ~8 s failed 4 runs of 7
    on a loaded machine, the code before this test's change as well)."""
    base, endpoint = 34550, "tcp/127.0.0.1:34447"
    mission = short_paper(tmp_path, duration=24.0)
    sitl = SitlProc(base, "--speedup", "2", "--zenoh", endpoint, "--fleet", "v", mission=str(mission))
    gcs = None
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    mav = M.MAVLink(None, srcSystem=200, srcComponent=190)

    def lpn_interval(us):
        cmd = M.MAVLink_command_long_message(3, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                             M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, us, 0, 0, 0, 0, 0)
        other.sendto(cmd.pack(mav), ("127.0.0.1", sitl.api_local + 2))

    try:
        sitl.wait_ready()
        gcs = gcs_proc(mission, tmp_path / "g", base, endpoint, "--fleet", "v")
        err = []
        while "OFFBOARD at sim time" not in (line := gcs.stderr.readline()):
            err.append(line)
            assert line, "".join(err)
        time.sleep(4.5)  # 9 s of sim time at the simulator's 2x
        lpn_interval(-1)
        time.sleep(1.5)
        lpn_interval(5000)
        _, rest = gcs.communicate(timeout=60)
        text = "".join(err) + rest
        assert gcs.returncode == 0, text
        assert "vehicle 3 silent for" in text and "commanding Hold" in text, text
        assert "data fresh again: re-engaging OFFBOARD" in text
        s = json.loads((tmp_path / "g" / "summary.json").read_text())
        assert s["stale_events"] == 1 and s["reengaged"] == 1 and s["status"] == "completed", text
    finally:
        other.close()
        if gcs is not None and gcs.poll() is None:
            gcs.kill()
        sitl.stop()


# ---------------------------------------------------------------------------------------------
# bad input and missing peers: the exact message


def run_cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "quadlift.cli", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, message", [
    (["gcs", "--stale", "0"], "error: --stale: got 0.0; must be a positive number"),
    (["gcs", "--api-base", "70000"], "error: --api-base: 70000 must be in 1..65531 (4 vehicles)"),
    (["fly", "--speedup", "-2"], "error: --speedup: got -2.0; must be a positive number"),
    (["fly", "--port-offset", "50000"], "error: --port-offset: got 50000; must be in 0..40000"),
    (["telemetry", "--hz", "0"], "error: --hz: got 0.0; must be a positive number"),
])
def test_bad_flags_exit_2_with_the_message(args, message):
    r = run_cli(*args)
    assert r.returncode == 2 and r.stderr.strip().endswith(message), r.stderr


def test_no_vehicles_is_reported_and_files_are_still_written(tmp_path):
    r = run_cli("gcs", "--api-base", "33540", "--connect-timeout", "1", "--out", str(tmp_path), "--quiet")
    assert r.returncode == 3
    assert ("gcs: no HEARTBEAT from vehicle(s) [1, 2, 3, 4] on UDP 127.0.0.1 ports 33540, 33541, 33542, "
            "33543 within 1 s"
            in r.stderr), r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "lost" and s["ticks"] == 0


def test_a_vehicle_that_is_not_px4_is_refused(tmp_path):
    """Four ArduPilot-looking heartbeats: the station names the vehicle and what it expected."""
    gcs = subprocess.Popen([sys.executable, "-m", "quadlift.cli", "gcs", "--api-base", "33640",
                            "--connect-timeout", "20", "--out", str(tmp_path), "--quiet"],
                           cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    socks = []
    try:
        for i in range(4):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append((s, M.MAVLink(None, srcSystem=i + 1, srcComponent=1)))
        end = time.monotonic() + 30
        while gcs.poll() is None and time.monotonic() < end:
            for i, (s, mav) in enumerate(socks):
                hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                 0, 0, M.MAV_STATE_ACTIVE, 3)
                s.sendto(hb.pack(mav), ("127.0.0.1", 33640 + i))
            time.sleep(0.2)
        _, err = gcs.communicate(timeout=10)
    finally:
        if gcs.poll() is None:
            gcs.kill()
        for s, _ in socks:
            s.close()
    assert gcs.returncode == 3
    assert "gcs: vehicle 1: autopilot 3, type 2; this ground station flies PX4 (12) quadrotors (2)" in err


def test_the_ground_station_never_imports_the_simulator():
    code = ("import sys, quadlift.gcs.station, quadlift.gcs.fleet_link, quadlift.gcs.payload_sub, "
            "quadlift.commands.gcs, quadlift.commands.fly, quadlift.commands.telemetry; "
            "bad = sorted(m for m in sys.modules if m == 'quadlift.sim' or m.startswith('quadlift.sim.')); "
            "assert not bad, bad")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_telemetry_prints_the_live_payload_stream():
    endpoint = "tcp/127.0.0.1:33747"
    sitl = SitlProc(33750, "--speedup", "2", "--zenoh", endpoint, "--fleet", "tl")
    try:
        sitl.wait_ready()
        r = run_cli("telemetry", "--zenoh", endpoint, "--fleet", "tl", "--count", "3", "--hz", "20")
    finally:
        sitl.stop()
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("# quadlift/tl/payload/state via tcp/127.0.0.1:33747")
    rows = [[float(x) for x in ln.replace("|", " ").split()] for ln in lines[1:]]
    assert len(rows) == 3 and all(len(r) == 1 + 3 + 3 + 3 + 4 for r in rows)
    assert rows[0][0] < rows[1][0] < rows[2][0]
    assert all(abs(r[3] - 5.0) < 0.5 for r in rows)  # hover.toml: payload at z = 5 m


def test_ctrl_c_stops_both_processes_and_keeps_the_logs(tmp_path):
    """SIGINT to `quadlift fly`: both children stop cleanly, summary and .tlogs are readable."""
    from pymavlink import mavutil

    mission = short_paper(tmp_path, duration=60.0)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "quadlift.cli", "fly", str(mission), "--lockstep",
                          "--out", str(out), "--port-offset", "1400"],
                         cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        sitl_out = out / "sitl.out"
        while time.monotonic() < end and not (sitl_out.exists() and "ready" in sitl_out.read_text()):
            time.sleep(0.2)
        time.sleep(8.0)  # the station connects and flies a few seconds
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "stopped" and s["ticks"] > 0 and s["duration_s"] < 60.0 and s["sim"]["finite"]
    for name in ("gcs.tlog", "vehicle1.tlog"):
        log = mavutil.mavlink_connection(str(out / name))
        types = set()
        while (m := log.recv_match()) is not None:
            types.add(m.get_type())
        assert {"HEARTBEAT", "LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET"} <= types, (name, types)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs to place threads on")
def test_fly_moves_a_ready_childs_helper_threads_but_not_its_main_thread():
    from quadlift.commands.fly import _pin_helper_threads

    cpus = sorted(os.sched_getaffinity(0))
    code = ("import threading, time; t = threading.Thread(target=time.sleep, args=(10,)); t.start(); "
            "print('ready', flush=True); t.join()")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        os.sched_setaffinity(p.pid, {cpus[0]})
        _pin_helper_threads(p, cpus, 1)
        placed = {int(t): os.sched_getaffinity(int(t)) for t in os.listdir(f"/proc/{p.pid}/task")}
        assert placed.pop(p.pid) == {cpus[0]}
        assert placed and all(a == {cpus[1]} for a in placed.values())
    finally:
        p.kill()
        p.wait()


def test_bad_payload_records_are_dropped_and_counted():
    """Over a real Zenoh peer link: non-finite values, a non-unit quaternion, a wrong version
    and a short record are counted and never reach the station; good ones arrive in order."""
    import zenoh
    from quadlift.gcs.payload_sub import PayloadSubscriber

    endpoint = "tcp/127.0.0.1:9147"
    pub_session = zenoh.open(zenoh.Config.from_json5(payload_wire.peer_config(listen=[endpoint])))
    sub = None
    try:
        pub = pub_session.declare_publisher(payload_wire.payload_key("t"), express=True)
        sub = PayloadSubscriber("t", endpoint)
        good = dict(position=[1.0, 2.0, 3.0], velocity=[0.0, 0.0, 0.0], quaternion=[1.0, 0.0, 0.0, 0.0],
                    rate=[0.0, 0.0, 0.0], tensions=[9.0] * 4)

        def record(seq, **change):
            f = {**good, **change}
            return payload_wire.encode(seq, 1000 * seq, f["position"], f["velocity"], f["quaternion"],
                                       f["rate"], f["tensions"])

        end = time.monotonic() + 10.0  # the peer link comes up asynchronously
        while not sub.counters["samples"] and time.monotonic() < end:
            pub.put(record(0))
            time.sleep(0.05)
        assert sub.counters["samples"] >= 1
        time.sleep(0.2)  # the last good record(0) puts land
        sub.take()
        base = sub.counters["samples"]
        wrong_version = b"\x09\x00" + record(3)[2:]
        for data in (record(1, position=[math.nan, 0.0, 0.0]), record(2, velocity=[0.0, math.inf, 0.0]),
                     record(4, quaternion=[0.9, 0.0, 0.0, 0.0]), wrong_version, record(5)[:50], record(6)):
            pub.put(data)
        end = time.monotonic() + 5.0
        c = sub.counters
        while (c["samples"] < base + 1 or c["bad_value"] + c["bad_record"] < 5) and time.monotonic() < end:
            time.sleep(0.01)
        got, _ = sub.take()
        assert [s.seq for s in got] == [6]
        assert sub.counters["bad_value"] == 3 and sub.counters["bad_record"] == 2
    finally:
        if sub is not None:
            sub.close()
        pub_session.close()


def test_fly_in_real_time_takes_over_at_sim_time_zero(tmp_path):
    """`quadlift fly` at a speed-up starts the simulator paused until the fleet is in OFFBOARD, so
    the station takes over at sim time 0 as in lockstep, ticks on its own clock, and leaves the
    fleet in Hold at the end (no force-disarm in the air: no crash)."""
    mission = short_paper(tmp_path, duration=10.0)
    r = fly(mission, tmp_path / "rt", "--speedup", "2", offset=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((tmp_path / "rt" / "summary.json").read_text())
    # (0.0 on a quiet machine; under load the OFFBOARD acks can be read a tick after the clock
    # started: 0.005 s seen once in a CI run)
    assert s["status"] == "completed" and s["control_start_s"] <= 0.010
    assert s["sim"]["crashes"] == [] and s["held_vehicles"] == [1, 2, 3, 4]
    assert s["keeping_up"]["payload_samples_per_tick"] > 0.5  # ticks on its clock, on the newest samples
    assert "force-disarm" not in r.stderr


def test_a_flight_too_fast_for_the_machine_says_so_in_its_status_line(tmp_path):
    """At 60x real time (the chain flies ~6x in lockstep on two cores) the station answers about
    half its ticks and the payload swings out of the envelope: the status line gives the breach,
    then that the station could not keep up, and what to do."""
    r = fly(short_paper(tmp_path), tmp_path / "fast", "--speedup", "60", offset=2200)
    first = r.stdout.splitlines()[0]
    assert r.returncode != 0 and not first.startswith("status: completed"), r.stdout
    assert first.endswith(": fly slower, or in --lockstep") and \
        "; the station could not keep up at speedup 60: control at " in first, first
    s = json.loads((tmp_path / "fast" / "summary.json").read_text())
    assert "could not keep up" in s["reason"]
