"""PX4-style landing and take-off over real sockets: a fleet hovering its payload over a
``[ground]`` lands on MAV_CMD_NAV_LAND (AUTO.LAND, landed state, auto-disarm), and a landed
vehicle re-arms and climbs on MAV_CMD_NAV_TAKEOFF (AUTO.TAKEOFF, then Hold)."""

import json
import time

import pytest
import quadlift.mavlink_bridge  # noqa: F401  (MAVLink 2)
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import px4
from quadlift.mavlink_bridge.gcs_link import GcsLink

from tests.sitl_proc import ROOT, SitlProc
from tests.test_sitl_udp import command

BASE = 27550
ORIGIN_ALT = 488.0  # the default [origin]: PX4 SITL's home, m AMSL


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ground")
    text = (ROOT / "missions" / "hover.toml").read_text().replace("enabled = true", "enabled = false")
    mission = tmp / "ground.toml"
    mission.write_text(text.replace("duration_s = 30.0", "duration_s = 120.0") + "\n[ground]\n")
    s = SitlProc(BASE, "--speedup", "4", mission=mission, log_dir=tmp)
    s.wait_ready()
    g = GcsLink(s.gcs_port)
    assert g.wait_vehicles(4, 10.0), f"heard only {sorted(g.peers)}"
    yield s, g, tmp
    g.close()
    s.stop()


def landed_state(g, sysid, timeout=3.0):
    g.drain()  # the newest report, not one queued before
    m = g.recv_match("EXTENDED_SYS_STATE", sysid, timeout=timeout)
    return None if m is None else m.landed_state


def wait_for(g, sysid, pred, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        hb = g.recv_match("HEARTBEAT", sysid, timeout=1.0)
        if hb is not None and pred(hb):
            return hb
    return None


def test_land_detect_and_auto_disarm_then_take_off_again(fleet):
    sitl, g, tmp = fleet
    for sysid in range(1, 5):
        assert landed_state(g, sysid) == M.MAV_LANDED_STATE_IN_AIR
        ack = command(g, sysid, M.MAV_CMD_NAV_LAND)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert landed_state(g, 1) == M.MAV_LANDED_STATE_LANDING
    # 5.8 m down at 0.7 m/s, the detector's 0.35 s and COM_DISARM_LAND's 2 s: ~11 s sim, 4x
    for sysid in range(1, 5):
        hb = wait_for(g, sysid, lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 20.0)
        assert hb is not None, f"vehicle {sysid} never disarmed"
        assert landed_state(g, sysid) == M.MAV_LANDED_STATE_ON_GROUND
    # arming on the ground keeps it there (rotors idle), take-off climbs to 2 m over home
    ack = command(g, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert landed_state(g, 1) == M.MAV_LANDED_STATE_ON_GROUND
    ack = command(g, 2, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                  ORIGIN_ALT + 2.0)  # disarmed: refused, as PX4 does
    assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    ack = command(g, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                  ORIGIN_ALT + 2.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    hold = wait_for(g, 1, lambda h: h.custom_mode == px4.HOLD, 10.0)
    assert hold is not None, "take-off never handed over to Hold"
    assert landed_state(g, 1) == M.MAV_LANDED_STATE_IN_AIR
    g.drain()
    lp = g.recv_match("LOCAL_POSITION_NED", 1, timeout=3.0)
    assert -lp.z == pytest.approx(2.0, abs=0.3)  # NED down; over home on the ground (z = 0)
    sitl.stop()
    log = (tmp / "sitl.log").read_text()
    assert all(f"vehicle {i}: landed, disarmed" in log for i in range(1, 5)), log[-2000:]
    assert "vehicle 1: take-off done -> Hold" in log
    s = json.loads((tmp / "sitl_summary.json").read_text())
    assert s["crashes"] == []  # 0.7 m/s touch-downs, below the 3 m/s crash speed


def test_a_fleet_on_the_ground_connects_landed_and_disarmed(tmp_path):
    """missions/lift.toml's fleet sits on the ground: QGroundControl's connect sequence passes and
    every vehicle shows a disarmed PX4 quadrotor, landed (EXTENDED_SYS_STATE), at ground level."""
    from tests.test_sitl_udp import qgc_connect

    s = SitlProc(BASE + 1000, "--speedup", "4", mission="missions/lift.toml")
    g = None
    try:
        s.wait_ready()
        g = GcsLink(s.gcs_port)
        assert g.wait_vehicles(4, 10.0), f"heard only {sorted(g.peers)}"
        for sysid in range(1, 5):
            qgc_connect(g, sysid)
            hb = g.recv_match("HEARTBEAT", sysid, timeout=3.0)
            assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.system_status == M.MAV_STATE_STANDBY
            assert landed_state(g, sysid) == M.MAV_LANDED_STATE_ON_GROUND
            lp = g.recv_match("LOCAL_POSITION_NED", sysid, timeout=2.0)
            assert abs(lp.z + 0.2) < 0.02 and abs(lp.vz) < 0.01  # on its feet (gear 0.2 m)
    finally:
        if g is not None:
            g.close()
        s.stop()
