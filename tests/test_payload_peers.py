"""MAVProxy and MAVSDK (the real tools) plan and fly the payload vehicle (system 100).

Each test starts `quadlift fly missions/lift.toml --await-mission` and lets the tool upload a
route to the payload vehicle on the GCS port, read it back (MAVProxy) and start it; the flight
must then complete with every waypoint passed within its acceptance radius. MAVProxy runs
with commands typed on its stdin (`wp load`, `wp list`, `long DO_SET_MODE`); the MAVSDK client runs
in its own process (this file as a script) and prints what it saw as one JSON line.
"""

import asyncio
import contextlib
import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tests.test_payload_vehicle import start_fly, stop

ROOT = Path(__file__).resolve().parent.parent
LAT0, LON0 = 47.397742, 8.545594  # missions/lift.toml's origin (PX4 SITL's home)
R_EARTH = 6378137.0
WAYPOINTS = [(0.0, 3.0, 5.0), (3.0, 3.0, 5.0), (3.0, -1.0, 5.0)]  # ENU m, altitude over home
LAND_AT = (1.5, 1.5)


def geo(e, n):
    """Flat earth about the origin, by hand (not quadlift's frames)."""
    return (LAT0 + math.degrees(n / R_EARTH),
            LON0 + math.degrees(e / (R_EARTH * math.cos(math.radians(LAT0)))))


def finish(fly, tmp_path):
    """The flight's end: completed, every phase done, the waypoints passed within 0.3 m."""
    out, err = fly.communicate(timeout=600)
    assert fly.returncode == 0 and out.splitlines()[0] == "status: completed", out + err[-3000:]
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert all(p["outcome"] == "completed" for p in s["operation"]["phases"])
    p = np.load(tmp_path / "fly" / "flight.npz")["payload_pos"]
    for e, n, z in WAYPOINTS:
        assert np.linalg.norm(p - (e, n, z), axis=1).min() < 0.3, (e, n, z)
    assert np.linalg.norm(p[-1, :2] - LAND_AT) < 0.3
    return s, err


def test_mavproxy_loads_lists_and_starts_a_route_on_the_payload_vehicle(tmp_path):
    from tests.sitl_proc import MavproxySession

    offset = 2400
    gcs_port = 14550 + offset
    lines = ["QGC WPL 110"]
    lat, lon = geo(0.0, 0.0)
    lines.append(f"0\t0\t3\t22\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t5.0\t1")  # take-off to 5 m over home
    for k, (e, n, z) in enumerate(WAYPOINTS, start=1):
        lat, lon = geo(e, n)
        lines.append(f"{k}\t0\t3\t16\t0\t0.3\t0\t0\t{lat:.8f}\t{lon:.8f}\t{z}\t1")
    lat, lon = geo(*LAND_AT)
    lines.append(f"{len(WAYPOINTS) + 1}\t0\t3\t21\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    route = tmp_path / "route.txt"
    route.write_text("\n".join(lines) + "\n")
    n_items = len(lines) - 1

    fly = start_fly(tmp_path, offset, "--lockstep")
    mp = MavproxySession(tmp_path / "mp", gcs_port, ["--target-system", "100"])
    try:
        assert mp.expect("Detected vehicle 100:1", 60.0), mp.text[-3000:]
        mp.send(f"wp load {route}")
        assert mp.expect(f"Sent all {n_items} waypoints", 30.0), mp.text[-3000:]
        mp.send("wp list")
        assert mp.expect(f"Saved {n_items} waypoints", 30.0), mp.text[-3000:]
        saved = next((tmp_path / "mp").rglob("way_100.txt")).read_text().splitlines()
        assert [ln.split("\t")[3] for ln in saved[1:]] == ["22", "16", "16", "16", "21"], saved
        # AUTO.MISSION as PX4 takes it; MAVProxy's own `mode MISSION` cannot send it to a PX4
        # system (1.8.x passes pymavlink's px4_map tuple where a number goes: "ERROR in command
        # ['MISSION']: required argument is not a float"), so the command a user types instead
        mp.send("long DO_SET_MODE 1 4 4")
        assert mp.expect("Mission start: taking off", 30.0), mp.text[-3000:]
        mp.close()
        s, err = finish(fly, tmp_path)
    finally:
        mp.close()
        stop(fly)
    assert "mission started: 5 items" in err
    assert s["payload_vehicle"]["uploads"] == 1 and s["payload_vehicle"]["downloads"] == 1


# ---------------------------------------------------------------- the MAVSDK client (own process)
@contextlib.asynccontextmanager
async def payload_system(port: int):
    """MAVSDK as a ground station on ``port``, and its system 100 once discovered (10 s)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        for _ in range(100):
            for system in await m.get_systems():
                if await system.get_system_id() == 100:
                    yield system
                    return
            await asyncio.sleep(0.1)
        raise AssertionError("system 100 not discovered")


async def client(port: int) -> dict:
    from mavsdk.asyncio.plugins.mission import MissionAsync
    from mavsdk.plugins.mission import MissionItem, MissionPlan

    out: dict = {}
    async with payload_system(port) as payload:
        out["autopilot"] = int(await payload.autopilot_type())
        mission = MissionAsync(payload)

        def item(e, n, alt, action, speed=None):
            lat, lon = geo(e, n)
            return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=alt, speed_m_s=speed,
                               acceptance_radius_m=0.3, vehicle_action=action)

        take, land, none = (MissionItem.VehicleAction.TAKEOFF, MissionItem.VehicleAction.LAND,
                            MissionItem.VehicleAction.NONE)
        plan = MissionPlan([item(0.0, 0.0, 5.0, take), *(item(e, n, z, none, 1.2) for e, n, z in WAYPOINTS),
                            item(*LAND_AT, 5.0, land)])  # (MAVSDK flies there at that altitude first)
        await mission.upload_mission(plan)
        out["uploaded"] = len(plan.mission_items)
        await mission.start_mission()
        out["started"] = True
        progress = []
        try:
            async for p in mission.subscribe_mission_progress():
                progress.append([p.current, p.total])
                if p.total and p.current >= p.total:
                    break
        except Exception as e:  # noqa: BLE001  the vehicle goes away at the end of the flight
            out["progress_error"] = repr(e)
        out["progress"] = progress
    return out


@contextlib.contextmanager
def vehicle_on_route(port: int, gcs_port: int):
    """A payload vehicle alone (no fleet, no station), told the route flies, served in a thread."""
    from quadlift.gcs.payload_vehicle import PayloadVehicle

    from quadlift.mission import load_mission

    mission = load_mission(ROOT / "missions" / "lift.toml")
    pv = PayloadVehicle(mission, "127.0.0.1", port, "127.0.0.1", gcs_port)
    pv.update(30.0, [0.0, 3.0, 5.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], "route", True)
    done = threading.Event()

    def serve():
        while not done.is_set():
            pv.serve(time.monotonic())
            time.sleep(0.005)

    worker = threading.Thread(target=serve, daemon=True)
    worker.start()
    try:
        yield pv
    finally:
        done.set()
        worker.join()
        pv.close()


def test_mavproxy_sends_the_payload_vehicle_a_go_to_and_a_return(tmp_path):
    """In flight (the payload vehicle told the route flies), MAVProxy's typed `long DO_REPOSITION`
    (its `guided` is ArduPilot's guided-mode item, which PX4 does not take) and `long
    NAV_RETURN_TO_LAUNCH` are acknowledged and become the orders the station carries out."""
    from tests.sitl_proc import MavproxySession

    with vehicle_on_route(36660, 36570) as pv:
        mp = MavproxySession(tmp_path / "mp", 36570, ["--target-system", "100"])
        try:
            assert mp.expect("Detected vehicle 100:1", 60.0), mp.text[-3000:]
            lat, lon = geo(4.0, 2.0)
            mp.send(f"long DO_REPOSITION -1 0 0 nan {lat:.7f} {lon:.7f} {488.0 + 6.0}")  # AMSL
            assert mp.expect("DO_REPOSITION: ACCEPTED", 20.0), mp.text[-3000:]
            mp.send("long NAV_RETURN_TO_LAUNCH")
            assert mp.expect("NAV_RETURN_TO_LAUNCH: ACCEPTED", 20.0), mp.text[-3000:]
        finally:
            mp.close()
    (goto, goal, speed, accel), rtl = pv.requests
    # (COMMAND_LONG carries degrees as float32: 47.4 deg to ~4e-6 deg, 0.4 m; COMMAND_INT is exact)
    assert goto == "goto" and np.allclose(goal, (4.0, 2.0, 6.0), atol=0.5) and (speed, accel) == (1.0, 0.5)
    assert rtl == ("rtl", 1.0, 0.5)


def test_mavsdk_uploads_and_starts_a_mission_on_the_payload_vehicle(tmp_path):
    pytest.importorskip("mavsdk")
    offset = 2500
    fly = start_fly(tmp_path, offset, "--lockstep")
    try:
        r = subprocess.run([sys.executable, "-m", "tests.test_payload_peers", str(14550 + offset)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        seen = json.loads(r.stdout.strip().splitlines()[-1])
        assert seen["autopilot"] > 0 and seen["uploaded"] == 5 and seen["started"]
        assert seen["progress"] and seen["progress"][-1][0] == seen["progress"][-1][1] == 5, seen
        s, _ = finish(fly, tmp_path)
    finally:
        stop(fly)
    assert s["payload_vehicle"]["uploads"] == 1


async def action_client(port: int) -> dict:
    """MAVSDK's action plugin: a go-to (its goto_location), then a return (return_to_launch)."""
    from mavsdk.asyncio.plugins.action import ActionAsync

    out: dict = {}
    async with payload_system(port) as payload:
        action = ActionAsync(payload)
        lat, lon = geo(4.0, 2.0)
        await action.goto_location(lat, lon, 488.0 + 6.0, math.nan)
        out["goto"] = True
        await action.return_to_launch()
        out["rtl"] = True
    return out


def test_mavsdk_sends_the_payload_vehicle_a_go_to_and_a_return():
    """MAVSDK's action plugin (goto_location, return_to_launch) against a payload vehicle told
    the route flies: both succeed (acknowledged ACCEPTED) and become the station's orders."""
    pytest.importorskip("mavsdk")
    with vehicle_on_route(36680, 36580) as pv:
        r = subprocess.run([sys.executable, "-m", "tests.test_payload_peers", "36580", "action"], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert json.loads(r.stdout.strip().splitlines()[-1]) == {"goto": True, "rtl": True}
    orders = [q for q in pv.requests if q[0] != "hold"]  # (MAVSDK may ask for Hold first)
    (goto, goal, *_), rtl = orders
    assert goto == "goto" and np.allclose(goal, (4.0, 2.0, 6.0), atol=0.01), goal  # (COMMAND_INT: exact)
    assert rtl == ("rtl", 1.0, 0.5)


if __name__ == "__main__":
    job, limit_s = (action_client, 100) if sys.argv[2:] == ["action"] else (client, 500)
    print(json.dumps(asyncio.run(asyncio.wait_for(job(int(sys.argv[1])), limit_s))))
