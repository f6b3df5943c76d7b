"""The SITL fleet over real UDP on loopback, driven by pymavlink like QGC/MAVSDK would."""

import math
import os
import random
import time

import pytest
import quadlift.mavlink_bridge  # noqa: F401  (MAVLink 2)
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import px4
from quadlift.mavlink_bridge.gcs_link import GcsLink

from tests.sitl_proc import SitlProc

N = 4
BASE = 25550  # ports 25550, 25650.., 25750.., 25850..


@pytest.fixture(scope="module")
def sitl():
    s = SitlProc(BASE)
    s.wait_ready()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def gcs(sitl):
    g = GcsLink(sitl.gcs_port)
    assert g.wait_vehicles(N, 10.0), f"heard only {sorted(g.peers)}"
    yield g
    g.close()


def command(g, sysid, cmd, *p, timeout=2.0):
    p = list(p) + [0.0] * (7 - len(p))
    g.drain()
    g.send(sysid, M.MAVLink_command_long_message(sysid, 1, cmd, 0, *p))
    return g.recv_match("COMMAND_ACK", sysid, lambda m: m.command == cmd, timeout)


def test_heartbeat_identity(gcs):
    for sysid in range(1, N + 1):
        hb = gcs.recv_match("HEARTBEAT", sysid, timeout=3.0)
        assert hb is not None
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.custom_mode == px4.HOLD
        assert hb.get_srcComponent() == 1


def qgc_connect(gcs, sysid) -> int:
    """QGroundControl's connect sequence against one vehicle (../shared/MAVLINK.md); its uid."""
    # AUTOPILOT_VERSION via REQUEST_MESSAGE: the ack and the message
    gcs.drain()
    gcs.send(sysid, M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                   M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    ack = gcs.recv_match("COMMAND_ACK", sysid, timeout=2.0)
    av = gcs.recv_match("AUTOPILOT_VERSION", sysid, timeout=2.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == gcs.sysid
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # full parameter download; drop one index and re-request it by index
    gcs.drain()
    gcs.send(sysid, M.MAVLink_param_request_list_message(sysid, 1))
    got, count = {}, None
    end = time.monotonic() + 5.0
    while time.monotonic() < end and (count is None or len(got) < count - 1):
        m = gcs.recv_match("PARAM_VALUE", sysid, timeout=1.0)
        if m is None:
            break
        count = m.param_count
        if m.param_index != 5:  # pretend index 5 was lost
            got[m.param_index] = m
    assert count and count > 40 and sorted(got) == [i for i in range(count) if i != 5]
    gcs.send(sysid, M.MAVLink_param_request_read_message(sysid, 1, b"", 5))
    m = gcs.recv_match("PARAM_VALUE", sysid, lambda m: m.param_index == 5, timeout=2.0)
    assert m is not None and m.param_count == count
    # mission download: count 0 with the same mission type
    gcs.send(sysid, M.MAVLink_mission_request_list_message(sysid, 1, 0))
    mc = gcs.recv_match("MISSION_COUNT", sysid, timeout=2.0)
    assert mc.count == 0 and mc.mission_type == 0
    # HOME_POSITION on request
    ack = command(gcs, sysid, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.recv_match("HOME_POSITION", sysid, timeout=2.0) is not None
    return av.uid


def test_qgc_connect_sequence_every_vehicle(gcs):
    assert len({qgc_connect(gcs, sysid) for sysid in range(1, N + 1)}) == N


def test_telemetry_streams_and_frames(gcs):
    want = ["ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
            "GPS_RAW_INT", "SYS_STATUS", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "SYSTEM_TIME",
            "ATTITUDE_TARGET"]
    for t in want:
        assert gcs.recv_match(t, 2, timeout=3.0) is not None, t
    lp = gcs.recv_match("LOCAL_POSITION_NED", 1, timeout=2.0)
    assert lp.z < -4.0  # hover.toml: vehicles above 5 m up -> NED z negative
    gp = gcs.recv_match("GLOBAL_POSITION_INT", 1, timeout=2.0)
    assert abs(gp.lat / 1e7 - 47.3977) < 0.01 and gp.relative_alt == pytest.approx(0, abs=500)
    gps = gcs.recv_match("GPS_RAW_INT", 1, timeout=2.0)
    assert gps.fix_type == 3
    ts = gcs.recv_match("TIMESYNC", None, timeout=0.01)  # vehicles do not send TIMESYNC unasked
    assert ts is None
    gcs.send(1, M.MAVLink_timesync_message(0, 4242))
    ts = gcs.recv_match("TIMESYNC", 1, timeout=2.0)
    assert ts.ts1 == 4242 and ts.tc1 > 0


def test_set_message_interval(gcs):
    ack = command(gcs, 3, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYSTEM_TIME, 50_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.drain()
    t0, k = time.monotonic(), 0
    while time.monotonic() - t0 < 1.0:
        if gcs.recv_match("SYSTEM_TIME", 3, timeout=0.2):
            k += 1
    assert 12 <= k <= 25  # ~20 Hz
    command(gcs, 3, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYSTEM_TIME, 0)


def test_exactly_one_ack_per_command(gcs):
    cmds = [M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_SET_MODE, 4321,
            M.MAV_CMD_GET_MESSAGE_INTERVAL]
    gcs.drain()
    for c in cmds:
        gcs.send(2, M.MAVLink_command_long_message(2, 1, c, 0, 1, 0, 0, 0, 0, 0, 0))
        gcs.send(2, M.MAVLink_command_int_message(2, 1, 0, c, 0, 0, 1, 0, 0, 0, 0, 0, 0))
    gcs.send(2, M.MAVLink_command_long_message(3, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0))
    end, acks = time.monotonic() + 1.5, []
    while time.monotonic() < end:
        m = gcs.recv_match("COMMAND_ACK", None, timeout=0.2)
        if m is not None:
            acks.append((m.get_srcSystem(), m.command))
    assert sorted(acks) == sorted([(2, c) for c in cmds] * 2)


def test_param_set_get_roundtrip(gcs):
    gcs.drain()
    gcs.send(4, M.MAVLink_param_set_message(4, 1, b"QL_HOLD_KI", 2.5, M.MAV_PARAM_TYPE_REAL32))
    echo = gcs.recv_match("PARAM_VALUE", 4, lambda m: m.param_id == "QL_HOLD_KI", timeout=2.0)
    assert echo.param_value == 2.5
    gcs.send(4, M.MAVLink_param_request_read_message(4, 1, b"QL_HOLD_KI", -1))
    m = gcs.recv_match("PARAM_VALUE", 4, lambda m: m.param_id == "QL_HOLD_KI", timeout=2.0)
    assert m.param_value == 2.5
    gcs.send(4, M.MAVLink_param_set_message(4, 1, b"QL_HOLD_KI", 2.0, M.MAV_PARAM_TYPE_REAL32))
    assert gcs.recv_match("PARAM_VALUE", 4, lambda m: m.param_id == "QL_HOLD_KI", timeout=2.0)


def test_ftp_nak(gcs):
    payload = [0] * 251
    payload[3] = 4  # OpenFileRO @PARAM/param.pck
    gcs.drain()
    gcs.send(1, M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))
    m = gcs.recv_match("FILE_TRANSFER_PROTOCOL", 1, timeout=1.0)
    assert m.payload[3] == 129


def _hover_attitude_q(gcs, sysid):
    att = gcs.recv_match("ATTITUDE_TARGET", sysid, timeout=2.0)
    return list(att.q), att.thrust


def test_offboard_entry_and_loss_to_hold(gcs):
    sysid = 2
    ack = command(gcs, sysid, M.MAV_CMD_DO_SET_MODE, 1, px4.OFFBOARD)
    assert ack.result != M.MAV_RESULT_ACCEPTED  # no setpoint stream yet
    q, thrust = _hover_attitude_q(gcs, sysid)
    assert sum(c * c for c in q) == pytest.approx(1.0, abs=1e-4) and 0.0 < thrust < 1.0
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:  # 20 Hz like MAVSDK, type_mask 7
        gcs.send(sysid, M.MAVLink_set_attitude_target_message(0, sysid, 1, 7, q, 0, 0, 0, thrust))
        time.sleep(0.05)
    ack = command(gcs, sysid, M.MAV_CMD_DO_SET_MODE, 1, px4.OFFBOARD)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    for _ in range(10):
        gcs.send(sysid, M.MAVLink_set_attitude_target_message(0, sysid, 1, 7, q, 0, 0, 0, thrust))
        time.sleep(0.05)
    hb = gcs.recv_match("HEARTBEAT", sysid, timeout=2.0)
    assert hb.custom_mode == px4.OFFBOARD_MODE
    # stop streaming: after COM_OF_LOSS_T (1 s) the heartbeat shows Hold
    hb = gcs.recv_match("HEARTBEAT", sysid, lambda m: m.custom_mode == px4.HOLD, timeout=4.0)
    assert hb is not None
    st = gcs.recv_match("STATUSTEXT", sysid, lambda m: "offboard" in m.text.lower(), timeout=1.0)
    assert st is not None


def test_set_mode_message(gcs):
    gcs.send(3, M.MAVLink_set_mode_message(3, 1, px4.POSCTL_MODE))
    assert gcs.recv_match("HEARTBEAT", 3, lambda m: m.custom_mode == px4.POSCTL_MODE, timeout=3.0)
    gcs.send(3, M.MAVLink_set_mode_message(3, 1, px4.HOLD))
    assert gcs.recv_match("HEARTBEAT", 3, lambda m: m.custom_mode == px4.HOLD, timeout=3.0)


def _fuzz_frames(gcs, rng, k):
    """A mix of random bytes, mutated valid frames, and valid-CRC frames with hostile values."""
    mav = M.MAVLink(None, srcSystem=rng.randint(1, 255), srcComponent=rng.randint(0, 255))
    nan = float("nan")
    kind = k % 6
    if kind == 0:
        return os.urandom(rng.randint(1, 280))
    if kind in (1, 2):  # SET_ATTITUDE_TARGET with bad q/thrust (CRC valid)
        q = rng.choice([[nan, 0, 0, 0], [2.0, 0, 0, 0], [0, 0, 0, 0], [1e30, 1, 1, 1],
                        [rng.uniform(-3, 3) for _ in range(4)]])
        thr = rng.choice([nan, -1.0, 1.5, float("inf"), rng.uniform(1.01, 100)])
        m = M.MAVLink_set_attitude_target_message(rng.randint(0, 2**32 - 1), 1, 1, rng.randint(0, 255), q,
                                                  rng.uniform(-1e9, 1e9), nan, 0, thr)
        return m.pack(mav)
    if kind == 3:  # mutated valid frames: bit flips, truncation, length lies
        vals = [rng.uniform(-1e6, 1e6) for _ in range(7)]
        m = M.MAVLink_command_long_message(1, 1, rng.randint(0, 65535), 0, *vals)
        b = bytearray(m.pack(mav))
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b[:rng.randint(1, len(b))]) if rng.random() < 0.3 else bytes(b)
    if kind == 4:  # unknown message id with a plausible header
        b = bytearray(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mav))
        b[7], b[8], b[9] = rng.randint(0, 255), rng.randint(200, 255), rng.randint(1, 255)
        return bytes(b)
    # valid-CRC hostile commands/params: NaN params, unknown names, other systems
    choice = rng.randrange(4)
    if choice == 0:
        m = M.MAVLink_command_long_message(rng.choice([0, 1, 7]), 1, rng.choice([176, 400, 511, 512]), 0,
                                           nan, nan, nan, 0, 0, 0, 0)
    elif choice == 1:
        m = M.MAVLink_param_set_message(1, 1, rng.choice([b"QL_MAX_THRUST", b"NOPE", b"QL_ATT_R_LAM"]),
                                        rng.choice([nan, -5.0, 1e12]), M.MAV_PARAM_TYPE_REAL32)
    elif choice == 2:
        m = M.MAVLink_set_mode_message(1, rng.randint(0, 255), rng.randint(0, 2**32 - 1) & ~(6 << 16))
    else:
        m = M.MAVLink_file_transfer_protocol_message(0, 1, 1, [rng.randint(0, 255) for _ in range(251)])
    return m.pack(mav)


def test_fuzz_while_hovering(sitl, gcs):
    sysid = 1
    lp0 = gcs.recv_match("LOCAL_POSITION_NED", sysid, timeout=2.0)
    rng = random.Random(4)
    sent = 0
    while sent < 12000:
        gcs.send_raw(sysid, _fuzz_frames(gcs, rng, sent))
        sent += 1
        if sent % 200 == 0:
            gcs.drain()
            time.sleep(0.005)
    time.sleep(0.5)
    gcs.drain()
    assert sitl.alive()
    hb = gcs.recv_match("HEARTBEAT", sysid, timeout=3.0)
    assert hb.custom_mode == px4.HOLD and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    lp = gcs.recv_match("LOCAL_POSITION_NED", sysid, timeout=2.0)
    assert math.dist((lp.x, lp.y, lp.z), (lp0.x, lp0.y, lp0.z)) < 0.5
    assert math.hypot(lp.vx, lp.vy, lp.vz) < 0.5
    ss = gcs.recv_match("SYS_STATUS", sysid, timeout=3.0)
    assert ss.errors_comm > 1000  # vehicle-level drops are visible in SYS_STATUS
    # params unharmed
    gcs.send(sysid, M.MAVLink_param_request_read_message(sysid, 1, b"QL_ATT_R_LAM", -1))
    m = gcs.recv_match("PARAM_VALUE", sysid, lambda m: m.param_id == "QL_ATT_R_LAM", timeout=2.0)
    assert m.param_value == 60.0


def test_arming_in_air(tmp_path):
    """Separate process: a forced disarm drops the fleet."""
    s = SitlProc(BASE + 1000, log_dir=tmp_path)
    try:
        s.wait_ready()
        g = GcsLink(s.gcs_port)
        assert g.wait_vehicles(1, 10.0)
        ack = command(g, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert ack.result == M.MAV_RESULT_DENIED  # in the air
        ack = command(g, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert g.recv_match("HEARTBEAT", 1, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 3.0)
        ack = command(g, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert g.recv_match("HEARTBEAT", 1, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 3.0)
        g.close()
    finally:
        assert s.stop() == 0
    # the tlog of each vehicle, flushed on SIGTERM, reads back with pymavlink
    from pymavlink import mavutil

    for i in range(1, N + 1):
        c = mavutil.mavlink_connection(str(tmp_path / f"vehicle{i}.tlog"))
        types = set()
        while (m := c.recv_match()) is not None:
            types.add(m.get_type())
        assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"} <= types
        if i == 1:
            assert "COMMAND_LONG" in types and "COMMAND_ACK" in types
    assert "final:" in (tmp_path / "sitl.log").read_text()
