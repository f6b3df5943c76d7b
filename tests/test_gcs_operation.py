"""The operation from the ground and back through the protocol boundary: the vehicles start
landed and disarmed, the station arms them on the ground, flies the phases, and they land and
disarm themselves (AUTO.LAND); a vehicle that fails to arm leaves the payload on the ground."""

import json
import re

import quadlift.mavlink_bridge  # noqa: F401  (MAVLink 2)
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.gcs_link import GcsLink

from quadlift.commands.run import mission_for
from quadlift.inprocess import run_mission
from tests.sitl_proc import ROOT, SitlProc
from tests.test_gcs import fly, gcs_proc


def short_lift(tmp_path):
    """missions/lift.toml with a 10 s route (climb and transfer 8 s): ~50 s of sim time."""
    text = (ROOT / "missions" / "lift.toml").read_text()
    for a, b in (("climb_s = 15.0", "climb_s = 8.0"), ("route_s = 60.0", "route_s = 10.0"),
                 ("transfer_s = 15.0", "transfer_s = 8.0"), ("t0_s = 10.0", "t0_s = 2.0"),
                 ("t1_s = 60.0", "t1_s = 10.0"), ("duration_s = 180.0", "duration_s = 90.0")):
        assert a in text
        text = text.replace(a, b)
    path = tmp_path / "lift.toml"
    path.write_text(text)
    return path


def test_the_lift_flies_through_mavlink_as_in_process(tmp_path):
    """Lockstep: the same phases at the same times as in process, the route within 5 mm, no
    crash, and the flight completes only once every vehicle has landed and disarmed."""
    mission = short_lift(tmp_path)
    r = fly(mission, tmp_path / "fly", "--lockstep", offset=1700)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "every vehicle landed and disarmed" in r.stderr
    assert all(f"vehicle {i} says: Disarmed by landing" in r.stderr for i in range(1, 5)), r.stderr[-3000:]
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    ref, _ = run_mission(mission_for(str(mission)))
    assert s["status"] == "completed" and s["sim"]["crashes"] == []
    got = [(p["phase"], p["start_s"]) for p in s["operation"]["phases"]]
    want = [(p["phase"], p["start_s"]) for p in ref["operation"]["phases"]]
    assert [g[0] for g in got] == [w[0] for w in want]
    assert all(abs(g[1] - w[1]) <= 0.05 for g, w in zip(got, want, strict=True)), (got, want)
    assert abs(s["windows"][0]["rms_m"]["norm"] - ref["windows"][0]["rms_m"]["norm"]) < 0.005
    assert s["operation"]["liftoff"]["ratio"] <= 2.0
    assert s["operation"]["touchdown"]["payload_m_s"] <= 0.5


def test_a_vehicle_that_fails_to_arm_leaves_the_payload_on_the_ground(tmp_path):
    """Vehicle 2 cannot hover on its thrust (QL_MAX_THRUST set to 10 N over QGroundControl's
    link): it refuses to arm, the station says which and why, disarms the others and exits 3."""
    base, endpoint = 37550, "tcp/127.0.0.1:37447"
    mission = short_lift(tmp_path)
    sitl = SitlProc(base, "--lockstep", "--zenoh", endpoint, "--fleet", "arm", mission=str(mission))
    g = None
    try:
        sitl.wait_ready()
        g = GcsLink(sitl.gcs_port)
        assert g.wait_vehicles(4, 10.0)
        g.send(2, M.MAVLink_param_set_message(2, 1, b"QL_MAX_THRUST", 10.0, M.MAV_PARAM_TYPE_REAL32))
        pv = g.recv_match("PARAM_VALUE", 2, lambda m: m.param_id == "QL_MAX_THRUST", timeout=3.0)
        assert pv is not None and pv.param_value == 10.0
        gcs = gcs_proc(mission, tmp_path / "g", base, endpoint, "--fleet", "arm", "--lockstep")
        out, err = gcs.communicate(timeout=120)
        assert gcs.returncode == 3, err[-3000:]
        assert "vehicle 2 says: Arming denied: QL_MAX_THRUST below hover" in err
        assert re.match(r"status: lost: arm refused or unanswered \(vehicle: MAV_RESULT\): \{2: 2\}; "
                        r"the payload stays on the ground, the other vehicles are disarmed\n", out), out[:500]
        assert "disarmed on the ground: vehicle(s) [1, 3, 4]" in err
        for sysid in range(1, 5):
            g.drain()
            hb = g.recv_match("HEARTBEAT", sysid, timeout=3.0)
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, sysid
    finally:
        if g is not None:
            g.close()
        sitl.stop()
