"""MAVSDK (the real C++ library, Python binding ``mavsdk`` >= 4) against vehicle 1's API link.

mavsdk 4.x runs MAVSDK in-process (no ``mavsdk_server``). The client runs in its own
process (this file run as a script), so the library's threads and sockets die with it and
the test can stop it by PID if it hangs; it prints its observations as one JSON line and
the test checks them against the plant's initial state, converted here from ENU/FLU to
NED/FRD by hand (independently of ``quadlift.mavlink_bridge.frames``):

* telemetry (the mission has its own ``[origin]``): home, position, local position,
  attitude (Euler and quaternion), armed, in-air, flight mode Hold, health, the parameter
  ``QL_MAX_THRUST``;
* the Offboard attitude flow of MAVSDK's examples: ``set_attitude`` (one setpoint, then
  20 Hz), ``start`` at once, the vehicle reports OFFBOARD and tracks the attitude,
  ``stop`` -> Hold, still armed, still flying.
"""

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ORIGIN = (45.5, -73.6, 30.0)  # the mission's [origin], not PX4's default, so it is seen to be used
R_EARTH = 6378137.0
D_ROLL, D_YAW = 3.0, 4.0  # deg, the offboard attitude step (NED yaw: clockwise seen from above)


# ---------------------------------------------------------------- the client (own process)
async def _first(gen, timeout=5.0):
    try:
        return await asyncio.wait_for(gen.__anext__(), timeout)
    finally:
        await gen.aclose()


async def _until(gen, pred, timeout):
    """First value of a subscription that satisfies ``pred`` within ``timeout`` s, else None."""
    end = time.monotonic() + timeout
    try:
        while (left := end - time.monotonic()) > 0:
            try:
                v = await asyncio.wait_for(gen.__anext__(), left)
            except TimeoutError:
                return None
            if pred(v):
                return v
        return None
    finally:
        await gen.aclose()


async def client(port: int, thrust: float) -> dict:
    from mavsdk import LogLevel, log_subscribe
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    warnings = []
    log_subscribe(lambda lvl, msg, _f, _l: (warnings.append(msg) if lvl >= LogLevel.WARN else None,
                                            True)[1])
    out: dict = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")  # the vehicle sends to this port
        sysm = await m.first_autopilot(timeout_s=10.0)
        assert sysm is not None, "no autopilot discovered"
        out["sysid"] = await sysm.get_system_id()
        out["autopilot"] = int(await sysm.autopilot_type())
        tel, off, par = TelemetryAsync(sysm), OffboardAsync(sysm), ParamAsync(sysm)
        names = ("home", "position", "position_velocity_ned", "attitude_euler", "attitude_quaternion",
                 "armed", "in_air", "landed_state", "flight_mode")
        vals = await asyncio.gather(*(_first(getattr(tel, "subscribe_" + n)()) for n in names))
        for n, v in zip(names, vals, strict=True):
            out[n] = _plain(v)
        # the first Health value may predate the first SYS_STATUS: wait for the checks to pass
        ok = await _until(tel.subscribe_health(), lambda h: h.is_local_position_ok
                          and h.is_global_position_ok and h.is_home_position_ok, 5.0)
        out["health_ok"] = ok is not None
        out["max_thrust"] = await par.get_param_float("QL_MAX_THRUST")

        e = await _first(tel.subscribe_attitude_euler())
        out["before_offboard"] = _plain(e)
        cmd = (e.roll_deg + D_ROLL, e.pitch_deg, (e.yaw_deg + D_YAW + 180.0) % 360.0 - 180.0)
        out["offboard_cmd"] = cmd
        await off.set_attitude(Attitude(cmd[0], cmd[1], cmd[2], thrust))
        await off.start()  # right after the first setpoint, as in MAVSDK's examples
        mode = await _until(tel.subscribe_flight_mode(), lambda v: v == FlightMode.OFFBOARD, 3.0)
        out["offboard_mode"] = mode is not None
        out["offboard_active"] = await off.is_active()
        await asyncio.sleep(2.5)
        out["offboard_attitude"] = _plain(await _first(tel.subscribe_attitude_euler()))
        await off.stop()  # MAVSDK: "the vehicle will be put into Hold mode"
        mode = await _until(tel.subscribe_flight_mode(), lambda v: v == FlightMode.HOLD, 3.0)
        out["hold_after_stop"] = mode is not None
        out["active_after_stop"] = await off.is_active()
        await asyncio.sleep(2.0)  # the stream is gone; Hold flies on its own
        out["armed_after"] = await _first(tel.subscribe_armed())
        out["mode_after"] = int(await _first(tel.subscribe_flight_mode()))
        out["local_after"] = _plain(await _first(tel.subscribe_position_velocity_ned()))
    out["warnings"] = warnings
    return out


def _plain(v):
    """MAVSDK result objects -> JSON-able dicts (nested), enums -> ints."""
    if isinstance(v, bool | int | float | str) or v is None:
        return int(v) if hasattr(v, "value") else v
    if hasattr(v, "__dict__"):
        return {k: _plain(x) for k, x in vars(v).items() if not k.startswith("_")}
    return v


# ---------------------------------------------------------------- the test
def _expected_vehicle1():
    """Vehicle 1's start state in MAVLink frames, computed here from the plant's ENU/FLU state."""
    import numpy as np
    from quadlift.sim.layout import POS, QUAT, quad_offset
    from quadlift.sim.model import PlantModel
    from quadlift.sim.state import initial_state

    from quadlift.mission import load_mission

    mission = load_mission(ROOT / "missions" / "hover.toml")
    model = PlantModel.from_mission(mission)
    x0, w0, _ = initial_state(mission, model)
    o = quad_offset(0)
    e, n, u = x0[o + POS:o + POS + 3]
    w, x, y, z = x0[o + QUAT:o + QUAT + 4]
    r_enu_flu = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    enu_to_ned = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    frd_to_flu = np.diag([1, -1, -1])
    r = enu_to_ned @ r_enu_flu @ frd_to_flu  # body FRD -> NED
    euler = (math.degrees(math.atan2(r[2, 1], r[2, 2])), math.degrees(-math.asin(r[2, 0])),
             math.degrees(math.atan2(r[1, 0], r[0, 0])))
    lat0, lon0, alt0 = ORIGIN
    geo = (lat0 + math.degrees(n / R_EARTH),
           lon0 + math.degrees(e / (R_EARTH * math.cos(math.radians(lat0)))), alt0 + u)
    thrust = 4.0 * model.quads[0, 5] * w0[0, 0] ** 2 / mission.vehicle.max_thrust_n
    return dict(ned=(n, e, -u), euler=euler, geo=geo, thrust=float(thrust),
                max_thrust=mission.vehicle.max_thrust_n)


def _angle_err(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_mavsdk_telemetry_and_offboard_attitude(tmp_path):
    import pytest

    from tests.sitl_proc import SitlProc

    try:
        import mavsdk
    except ImportError:
        pytest.fail("mavsdk is not installed; it is in the test extra: pip install -e '.[test]'")
    assert int(mavsdk.__version__.split(".")[0]) >= 4, mavsdk.__version__
    exp = _expected_vehicle1()
    mission = tmp_path / "hover_origin.toml"  # hover.toml with a geodetic [origin] of its own
    mission.write_text((ROOT / "missions" / "hover.toml").read_text()
                       + "\n[origin]\nlat_deg = {}\nlon_deg = {}\nalt_m = {}\n".format(*ORIGIN))
    s = SitlProc(31550, mission=str(mission))
    cl = None
    try:
        s.wait_ready()
        cl = subprocess.Popen([sys.executable, __file__, str(s.api_remote), repr(exp["thrust"])],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)))
        try:
            so, se = cl.communicate(timeout=45)
        except subprocess.TimeoutExpired:
            os.kill(cl.pid, signal.SIGKILL)
            so, se = cl.communicate()
            pytest.fail(f"MAVSDK client hung; stderr: {se[-2000:]}")
        assert s.alive(), "the SITL died during the MAVSDK session"
    finally:
        if cl is not None and cl.poll() is None:
            os.kill(cl.pid, signal.SIGKILL)
            cl.wait()
        s.stop()
    assert cl.returncode == 0, se[-3000:]
    r = json.loads(so.strip().splitlines()[-1])

    assert r["sysid"] == 1 and r["autopilot"] == 1  # mavsdk.Autopilot.PX4
    # home = the start position, exact up to the int32 1e-7 deg / mm encoding
    h = r["home"]
    assert (h["local_north_m"], h["local_east_m"], h["local_down_m"]) == pytest.approx(exp["ned"], abs=1e-3)
    assert h["latitude_deg"] == pytest.approx(exp["geo"][0], abs=2e-7)
    assert h["longitude_deg"] == pytest.approx(exp["geo"][1], abs=2e-7)
    assert h["absolute_altitude_m"] == pytest.approx(exp["geo"][2], abs=2e-3)
    # live state a few seconds into Hold: near the start (drift from gusts only)
    p = r["position"]
    assert p["latitude_deg"] == pytest.approx(exp["geo"][0], abs=0.75 / 111e3)
    assert p["longitude_deg"] == pytest.approx(exp["geo"][1], abs=0.75 / 78e3)
    assert p["absolute_altitude_m"] == pytest.approx(exp["geo"][2], abs=0.75)
    assert p["relative_altitude_m"] == pytest.approx(0.0, abs=0.75)
    lp = r["position_velocity_ned"]["position"]
    assert (lp["north_m"], lp["east_m"], lp["down_m"]) == pytest.approx(exp["ned"], abs=0.75)
    a = r["attitude_euler"]
    for got, want in zip((a["roll_deg"], a["pitch_deg"], a["yaw_deg"]), exp["euler"], strict=True):
        assert _angle_err(got, want) < 4.0, (a, exp["euler"])
    q = r["attitude_quaternion"]
    assert math.isclose(math.hypot(q["w"], q["x"], q["y"], q["z"]), 1.0, abs_tol=1e-4)
    assert r["armed"] is True and r["in_air"] is True and r["landed_state"] == 2  # IN_AIR
    assert r["flight_mode"] == 3  # FlightMode.HOLD
    assert r["health_ok"]
    assert r["max_thrust"] == pytest.approx(exp["max_thrust"], rel=1e-6)
    # offboard attitude
    assert r["offboard_mode"] and r["offboard_active"]
    # roll/pitch settle fast; this attitude loop's yaw is slow (~1 deg/s), so after 2.5 s it has
    # covered more than half of its step, in the commanded (clockwise) direction
    cmd, att, before = r["offboard_cmd"], r["offboard_attitude"], r["before_offboard"]
    assert _angle_err(att["roll_deg"], cmd[0]) < 0.75 and _angle_err(att["pitch_deg"], cmd[1]) < 0.75, att
    turned = (att["yaw_deg"] - before["yaw_deg"] + 180.0) % 360.0 - 180.0
    assert D_YAW / 2 < turned < D_YAW + 0.5, (att, before)
    assert r["hold_after_stop"] and not r["active_after_stop"]
    assert r["armed_after"] is True and r["mode_after"] == 3
    la = r["local_after"]["position"]
    assert (la["north_m"], la["east_m"], la["down_m"]) == pytest.approx(exp["ned"], abs=1.5)
    assert not r["warnings"], r["warnings"]


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    result = asyncio.run(client(int(sys.argv[1]), float(sys.argv[2])))
    print(json.dumps(result), flush=True)
