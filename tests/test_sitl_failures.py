"""Failure injection over real sockets, PX4's interface (MAV_CMD_INJECT_FAILURE): refused while
SYS_FAILURE_EN = 0; then a motor off (its rotor winds down, the others spin), the position stream
off and back, a vehicle's link off and back, each said in a STATUSTEXT and kept in
sitl_summary.json; and the physics of a degraded motor in the compiled fleet kernel."""

import json
import time

import numpy as np
import quadlift.mavlink_bridge  # noqa: F401  (MAVLink 2)
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.gcs_link import GcsLink
from quadlift.mavlink_bridge.params import int_to_wire

from tests.sitl_proc import SitlProc
from tests.test_sitl_udp import command

BASE = 38550
INJECT = M.MAV_CMD_INJECT_FAILURE


def statustext(g, sysid, start, timeout=2.0):
    m = g.recv_match("STATUSTEXT", sysid, lambda m: m.text.startswith(start), timeout)
    return None if m is None else m.text


def silent(g, sysid, name, seconds):
    g.drain()
    return g.recv_match(name, sysid, timeout=seconds) is None


def test_failures_are_refused_until_enabled_then_act_and_are_recorded(tmp_path):
    s = SitlProc(BASE, "--speedup", "2", log_dir=tmp_path)
    g = None
    try:
        s.wait_ready()
        g = GcsLink(s.gcs_port)
        assert g.wait_vehicles(4, 10.0)
        ack = command(g, 1, INJECT, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 2)
        assert ack.result == M.MAV_RESULT_DENIED
        assert statustext(g, 1, "Failure injection disabled") is not None
        for sysid in (1, 2, 3):
            g.send(sysid, M.MAVLink_param_set_message(sysid, 1, b"SYS_FAILURE_EN", int_to_wire(1),
                                                      M.MAV_PARAM_TYPE_INT32))
            assert g.recv_match("PARAM_VALUE", sysid, lambda m: m.param_id == "SYS_FAILURE_EN", 3.0)
        # motor 2 of vehicle 1 off: its rotor winds down, the other three spin on
        ack = command(g, 1, INJECT, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 2)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert statustext(g, 1, "Failure injected: motor 2 off") is not None
        time.sleep(0.5)
        g.drain()
        out = g.recv_match("ACTUATOR_OUTPUT_STATUS", 1, timeout=2.0).actuator
        assert out[1] < 50.0 and min(out[0], out[2], out[3]) > 200.0, out[:4]
        # vehicle 2's position stream off, then back
        assert command(g, 2, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0).result == 0
        assert silent(g, 2, "LOCAL_POSITION_NED", 1.0)
        assert g.recv_match("ATTITUDE", 2, timeout=1.0) is not None  # the rest streams on
        assert command(g, 2, INJECT, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK, 0).result == 0
        assert g.recv_match("LOCAL_POSITION_NED", 2, timeout=1.0) is not None
        # vehicle 3's link off: silent (it cannot even answer); an OK restores it
        g.drain()
        g.send(3, M.MAVLink_command_long_message(3, 1, INJECT, 0, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL,
                                                 M.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0))
        time.sleep(0.3)
        assert silent(g, 3, "HEARTBEAT", 1.5)
        g.send(3, M.MAVLink_command_long_message(3, 1, INJECT, 0, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL,
                                                 M.FAILURE_TYPE_OK, 0, 0, 0, 0, 0))
        assert g.recv_match("HEARTBEAT", 3, timeout=2.0) is not None
        # what is not simulated is refused as such
        assert command(g, 1, INJECT, M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_TYPE_OFF, 0).result == \
            M.MAV_RESULT_UNSUPPORTED
    finally:
        if g is not None:
            g.close()
        s.stop()
    faults = json.loads((tmp_path / "sitl_summary.json").read_text())["faults"]
    got = [(f["vehicle"], f["unit"], f["type"]) for f in faults]
    assert got == [(1, "motor", "off"), (2, "position", "off"), (2, "position", "ok"), (3, "link", "off"),
                   (3, "link", "ok")], got
    assert all(f["t_s"] > 0.0 for f in faults)


def test_a_degraded_motor_reaches_sqrt_eff_of_its_command_so_eff_of_its_thrust():
    """In the compiled fleet kernel: motor 3 scaled to sqrt(0.5) of its command settles at that
    fraction of the firmware's commanded speed (first-order lag), so its thrust is halved."""
    from quadlift.sim.fleet import Onboard
    from quadlift.sim.layout import ROTORS, quad_offset
    from quadlift.sim.model import PlantModel
    from quadlift.sim.simulator import Plant
    from quadlift.sim.state import initial_state

    from quadlift.mission import load_mission

    m = load_mission("missions/hover.toml")
    model = PlantModel.from_mission(m)
    x0, w0, _ = initial_state(m, model)
    plant = Plant(model, x0, m.rates.physics_dt_s, wcmd=w0)
    onboard = Onboard(m, "asm", x0, 4.0 * model.quads[:, 5] * w0[:, 0] ** 2)
    onboard.motor_scale[0, 2] = np.sqrt(0.5)
    onboard.fly(plant, 300)  # 0.3 s: six rotor time constants
    o = quad_offset(0)
    w = plant.x[o + ROTORS:o + ROTORS + 4]
    ratio = w[2] / plant.wcmd[0, 2]
    assert abs(ratio - 1.0) < 0.01  # the plant's rotor reaches what it is sent...
    assert abs(plant.wcmd[0, 2] / onboard.w_est[0, 2] - np.sqrt(0.5)) < 0.05  # ...sqrt(0.5) of the firmware's
