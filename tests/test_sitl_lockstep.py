"""Lockstep: the plant advances one ground tick only when every vehicle has its setpoint for it."""

import time

import quadlift.mavlink_bridge  # noqa: F401
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.gcs_link import GcsLink

from tests.sitl_proc import SitlProc

N = 4
TICK_MS = 5  # hover.toml: ground_hz = 200


def test_lockstep_gates_time_on_setpoints():
    s = SitlProc(29550, "--lockstep")
    try:
        s.wait_ready()
        g = GcsLink(s.gcs_port)
        assert g.wait_vehicles(N, 10.0)
        for i in range(1, N + 1):
            g.send(i, M.MAVLink_command_long_message(i, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                     M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, TICK_MS * 1000,
                                                     0, 0, 0, 0, 0))
        for i in range(1, N + 1):
            assert g.recv_match("COMMAND_ACK", i, timeout=2.0).result == M.MAV_RESULT_ACCEPTED
        t_ms = 0
        rounds = 200
        for _ in range(rounds):
            for i in range(1, N + 1):
                m = g.recv_match("ATTITUDE_QUATERNION", i, lambda m, t=t_ms: m.time_boot_ms == t, 3.0)
                assert m is not None, (i, t_ms)
                g.send(i, M.MAVLink_set_attitude_target_message(t_ms, i, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.2))
            t_ms += TICK_MS
        for i in range(1, N + 1):
            assert g.recv_match("ATTITUDE_QUATERNION", i, lambda m, t=t_ms: m.time_boot_ms == t, 3.0)
        # answer only three vehicles: time must not move on
        for i in range(1, N):
            g.send(i, M.MAVLink_set_attitude_target_message(t_ms, i, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.2))
        assert g.recv_match("ATTITUDE_QUATERNION", None, lambda m: m.time_boot_ms > t_ms, 1.2) is None
        # a stale stamp from the fourth does not release it either; the right one does
        g.send(N, M.MAVLink_set_attitude_target_message(t_ms - TICK_MS, N, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.2))
        assert g.recv_match("ATTITUDE_QUATERNION", None, lambda m: m.time_boot_ms > t_ms, 0.5) is None
        g.send(N, M.MAVLink_set_attitude_target_message(t_ms, N, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.2))
        m = g.recv_match("ATTITUDE_QUATERNION", 1, lambda m: m.time_boot_ms > t_ms, 2.0)
        assert m is not None and m.time_boot_ms == t_ms + TICK_MS
        g.close()
    finally:
        assert s.stop() == 0


def test_speedup_clock():
    """--speedup 5: sim time advances about 5x wall time (SYSTEM_TIME.time_boot_ms)."""
    s = SitlProc(29650, "--speedup", "5")
    try:
        s.wait_ready()
        g = GcsLink(s.gcs_port)
        a = g.recv_match("ATTITUDE", 1, timeout=5.0)
        w0 = time.monotonic()
        time.sleep(1.0)
        g.drain()
        b = g.recv_match("ATTITUDE", 1, timeout=2.0)
        w1 = time.monotonic()
        ratio = (b.time_boot_ms - a.time_boot_ms) / 1000.0 / (w1 - w0)
        # the clock's meaning, not a speed target: never ahead of the 5x asked for, and ahead
        # of real time (how close to 5x a loaded host gets is `quadlift bench`'s business)
        assert 1.2 < ratio < 5.5, ratio
        g.close()
    finally:
        s.stop()
