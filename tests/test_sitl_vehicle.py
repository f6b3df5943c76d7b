"""One vehicle's firmware without sockets: commands, modes, setpoints, failsafe, params."""

import math

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import frames, px4
from quadlift.mavlink_bridge.params import int_to_wire
from quadlift.sim.fleet import Onboard
from quadlift.sim.layout import quad_offset
from quadlift.sim.model import PlantModel
from quadlift.sim.sitl.vehicle import Vehicle
from quadlift.sim.state import initial_state

from quadlift.mission import load_mission


class ListLink:
    def __init__(self):
        self.out = []

    def send(self, msg):
        self.out.append(msg)

    def types(self):
        return [m.get_type() for m in self.out]


def make_vehicle(mission_path):
    """Vehicle 1 of the mission, on list links, holding at its start state."""
    mission = load_mission(mission_path)
    model = PlantModel.from_mission(mission)
    x0, w0, _ = initial_state(mission, model)
    arr = Onboard(mission, mission.controller.kind, x0, 4.0 * model.quads[:, 5] * w0[:, 0] ** 2)
    links = [ListLink(), ListLink()]
    v = Vehicle(0, mission, arr, links)
    o = quad_offset(0)
    v.hold.engage(x0[o:o + 3], x0[o + 6:o + 10], arr.targets[0, 3])
    v._x = x0
    v.step = lambda t_us: v.update(t_us, x0[o:o + 3], x0[o + 3:o + 6], x0[o + 6:o + 10],
                                   x0[o + 10:o + 13], 0.005)
    v.step(0)
    return v


@pytest.fixture
def veh(repo_root):
    return make_vehicle(repo_root / "missions" / "hover.toml")


def _msg(m, src=245):
    mav = M.MAVLink(None, srcSystem=src, srcComponent=190)
    buf = m.pack(mav)
    return mav.decode(bytearray(buf))


def cmd(v, command, *params, link=0, target=1):
    p = list(params) + [0.0] * (7 - len(params))
    v.handle(_msg(M.MAVLink_command_long_message(target, 1, command, 0, *p)), link)


def sat(v, q=(1.0, 0.0, 0.0, 0.0), thrust=0.5, t_ms=0, mask=7, rates=(0.0, 0.0, 0.0)):
    v.handle(_msg(M.MAVLink_set_attitude_target_message(t_ms, 1, 1, mask, list(q), *rates, thrust)), 1)


def acks(link):
    return [m for m in link.out if m.get_type() == "COMMAND_ACK"]


def test_one_ack_per_command(veh):
    for c in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_NAV_TAKEOFF, 31337, M.MAV_CMD_DO_SET_MODE,
              M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_SET_MESSAGE_INTERVAL):
        veh.links[0].out.clear()
        cmd(veh, c, math.nan, math.nan)
        a = acks(veh.links[0])
        assert len(a) == 1 and a[0].command == c and a[0].target_system == 245
    veh.links[0].out.clear()
    cmd(veh, M.MAV_CMD_NAV_TAKEOFF, target=7)  # another system: ignored, no ack
    assert acks(veh.links[0]) == []
    assert veh.counters["bad_command"] >= 1


def test_request_autopilot_version(veh):
    cmd(veh, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    out = veh.links[0].out
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == M.MAV_RESULT_ACCEPTED
    av = out[1]
    assert av.get_type() == "AUTOPILOT_VERSION"
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert av.uid == px4.uid_for(1)


def test_offboard_needs_stream_and_falls_back_to_hold(veh):
    cmd(veh, M.MAV_CMD_DO_SET_MODE, 1, px4.OFFBOARD)
    assert acks(veh.links[0])[-1].result != M.MAV_RESULT_ACCEPTED
    assert veh.mode == px4.HOLD
    q = frames.quat_enu_flu_to_ned_frd(frames.euler_to_quat(0.05, -0.1, 0.3))
    for k in range(4):
        veh.step(k * 100_000)
        sat(veh, q, 0.25, t_ms=k * 100, rates=(0.1, 0.2, 0.3), mask=0)
    cmd(veh, M.MAV_CMD_DO_SET_MODE, 1, px4.OFFBOARD)
    assert acks(veh.links[0])[-1].result == M.MAV_RESULT_ACCEPTED
    veh.step(400_000)
    assert veh.mode == px4.OFFBOARD_MODE
    tgt = veh.arr.targets[0]
    np.testing.assert_allclose(tgt[:3], (0.05, -0.1, 0.3), atol=1e-9)
    assert tgt[3] == pytest.approx(0.25 * veh.params["QL_MAX_THRUST"])
    np.testing.assert_allclose(veh.arr.rate_ff[0], (0.1, -0.2, -0.3))  # FRD -> FLU
    veh.step(300_000 + 1_000_001)  # COM_OF_LOSS_T = 1 s after the last setpoint
    assert veh.mode == px4.HOLD and veh.counters["offboard_loss"] == 1
    assert veh.heartbeat_msg().custom_mode == px4.HOLD
    assert any(m.get_type() == "STATUSTEXT" for m in veh.links[0].out)


def test_bad_setpoints_never_reach_targets(veh):
    before = veh.arr.targets[0].copy()
    for q, thr in [((math.nan, 0, 0, 0), 0.5), ((2.0, 0, 0, 0), 0.5), ((1, 0, 0, 0), 1.5),
                   ((1, 0, 0, 0), -0.1), ((1, 0, 0, 0), math.inf)]:
        sat(veh, q, thr)
    assert veh.counters["bad_setpoint"] == 5 and veh.counters["setpoints"] == 0
    veh.step(5000)
    np.testing.assert_allclose(veh.arr.targets[0], before, atol=0.5)


def test_params_list_read_set(veh):
    n = len(veh.params)
    veh.handle(_msg(M.MAVLink_param_request_list_message(1, 1)), 0)
    pv = [m for m in veh.links[0].out if m.get_type() == "PARAM_VALUE"]
    assert sorted(m.param_index for m in pv) == list(range(n)) and all(m.param_count == n for m in pv)
    veh.links[0].out.clear()
    veh.handle(_msg(M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32)), 0)
    echo = [m for m in veh.links[0].out if m.get_type() == "PARAM_VALUE"][-1]
    assert echo.param_id == "COM_OF_LOSS_T" and echo.param_value == 2.5
    veh.handle(_msg(M.MAVLink_param_set_message(1, 1, b"QL_ATT_R_LAM", 42.0, M.MAV_PARAM_TYPE_REAL32)), 0)
    assert veh.arr.par[0][0, 0] == 42.0 and veh.arr.par[0][0, 1] != 42.0
    veh.handle(_msg(M.MAVLink_param_set_message(1, 1, b"MAV_SYS_ID", int_to_wire(9),
                                                M.MAV_PARAM_TYPE_INT32)), 0)
    assert veh.params["MAV_SYS_ID"] == 1
    veh.handle(_msg(M.MAVLink_param_set_message(1, 1, b"QL_MAX_THRUST", math.nan,
                                                M.MAV_PARAM_TYPE_REAL32)), 0)
    assert veh.params["QL_MAX_THRUST"] > 1 and veh.counters["bad_param"] >= 2


def test_mission_ftp_timesync(veh):
    veh.handle(_msg(M.MAVLink_mission_request_list_message(1, 1, 0)), 0)
    mc = veh.links[0].out[-1]
    assert mc.get_type() == "MISSION_COUNT" and mc.count == 0 and mc.target_system == 245
    payload = [0] * 251
    payload[0], payload[3] = 5, 4  # seq 5, OpenFileRO
    veh.handle(_msg(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload)), 0)
    ftp = veh.links[0].out[-1]
    assert ftp.get_type() == "FILE_TRANSFER_PROTOCOL" and ftp.payload[3] == 129 and ftp.payload[0] == 6
    veh.handle(_msg(M.MAVLink_timesync_message(0, 1234)), 0)
    assert veh.links[0].out[-1].ts1 == 1234


def test_arm_rules(veh):
    cmd(veh, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert acks(veh.links[0])[-1].result == M.MAV_RESULT_DENIED and veh.armed
    cmd(veh, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    assert acks(veh.links[0])[-1].result == M.MAV_RESULT_ACCEPTED and not veh.armed
    assert not veh.heartbeat_msg().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    cmd(veh, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert acks(veh.links[0])[-1].result == M.MAV_RESULT_ACCEPTED and veh.armed
    assert veh.heartbeat_msg().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_message_interval_per_link(veh):
    cmd(veh, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 5000, link=1)
    assert veh.schedules[1].interval_us("ATTITUDE") == 5000
    assert veh.schedules[0].interval_us("ATTITUDE") == 20000
    cmd(veh, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1, link=1)
    assert veh.schedules[1].interval_us("ATTITUDE") == 0
    cmd(veh, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0, link=1)
    assert veh.schedules[1].interval_us("ATTITUDE") == 20000


def test_a_vehicle_hovering_alone_is_not_taken_for_landed(veh):
    # hover.toml flies +50 % nominal masses: a vehicle whose cable went slack holds its own
    # weight, 1/1.5 of the hover it believes in; still, level and in Hold for 2 s it is in the air
    weight = 4.0 * 9.81  # the true 4 kg, newtons
    for k in range(400):
        veh.arr.targets[0, 3] = weight
        veh.now_us = k * 5000
        veh._detect_landing(np.zeros(3))
    assert not veh.landed and veh.landed_state() == M.MAV_LANDED_STATE_IN_AIR
    veh.arr.targets[0, 3] = 0.2 * veh.hover_n  # near idle, as on the ground
    for k in range(400, 480):
        veh.now_us = k * 5000
        veh._detect_landing(np.zeros(3))
    assert veh.landed and veh.landed_state() == M.MAV_LANDED_STATE_ON_GROUND
