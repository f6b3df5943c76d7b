"""The fuzz campaign: 100,000 bad datagrams at every vehicle port, at the station and at the
payload vehicle during a signed lockstep flight. Random bytes, mutated valid frames (bit flips,
truncation), valid frames of other systems (sysid 200-250: a quadrotor's HEARTBEAT,
LOCAL_POSITION_NED, SET_ATTITUDE_TARGET, STATUSTEXT, a forced disarm), frames signed with a
wrong key, and the station's own signed frames replayed from an earlier flight. Nothing
crashes, the bad frames are counted, and the flight's numbers are those of the same flight left
alone."""

import json
import os
import random
import socket
import threading
import time

from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.ports import api_port
from quadlift.mavlink_bridge.signing import secret

from quadlift.commands.fly import ports as fly_ports
from tests.test_gcs import WALL_FIELDS, fly, short_paper

FRAMES = 100_000
PASSPHRASE = "fuzz-campaign-key"
BAD_KINDS = ("garbage", "bad_crc", "bad_length", "truncated", "unknown_msgid", "parser_error",
             "bad_frame", "unsigned_refused", "bad_signature")


def _foreign_frames(rnd):
    """Valid MAVLink 2 frames of other systems, unsigned and signed with a key that is not the fleet's."""
    msgs = [M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3),
            M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
            M.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3),
            M.MAVLink_set_attitude_target_message(1000, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.9),
            M.MAVLink_statustext_message(M.MAV_SEVERITY_CRITICAL, b"fuzz", 0, 0),
            M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)]
    out = []
    for sysid in range(200, 251, 10):
        plain = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        forged = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        forged.signing.secret_key, forged.signing.sign_outgoing = secret("not the key"), True
        forged.signing.timestamp = rnd.randrange(1 << 40)
        out += [m.pack(mav) for m in msgs for mav in (plain, forged)]
    return out


def _replayed_frames(tlog) -> list[bytes]:
    """The station's own signed frames from an earlier flight's gcs.tlog (8-byte stamp + frame)."""
    data, out, pos = tlog.read_bytes(), [], 0
    while pos + 8 + 12 <= len(data):
        at = pos + 8  # (indexed, not sliced: a slice of the rest per frame took 50 s of a 90 s log)
        if data[at] != 0xFD:
            break
        size = 12 + data[at + 1] + (13 if data[at + 2] & 1 else 0)
        if data[at + 2] & 1:
            out.append(data[at:at + size])
        pos += 8 + size
    return out


def bound_udp_ports() -> set[int]:
    """The local ports of this machine's bound IPv4 UDP sockets (Linux's /proc/net/udp)."""
    with open("/proc/net/udp") as f:
        return {int(line.split()[1].rsplit(":", 1)[1], 16) for line in f.readlines()[1:]}


def test_a_fuzzed_signed_flight_flies_as_if_left_alone(tmp_path):
    # 90 s of sim: the fuzzer needs ~6 s of wall time from when the ports are bound (4-6 s after
    # the launch), and a 90 s lockstep flight takes 12 s or more (at 10,000 frames a second, a
    # 60 s flight once ended with 99,300 of the 100,000 sent)
    mission = short_paper(tmp_path, duration=90.0)
    key = tmp_path / "key"
    key.write_text(PASSPHRASE + "\n")
    off = 720
    r0 = fly(mission, tmp_path / "calm", "--lockstep", "--sign-key", str(key), offset=off)
    assert r0.returncode == 0 and r0.stdout.splitlines()[0] == "status: completed", r0.stdout + r0.stderr
    rnd = random.Random(7)
    foreign = _foreign_frames(rnd)
    replay = _replayed_frames(tmp_path / "calm" / "gcs.tlog")
    assert len(replay) > 1000
    at = fly_ports(off)
    ports = ([at[link] + i for link in ("gcs_local", "vehicle") for i in range(4)]  # the vehicles' GCS
             + [api_port(at["api"], i) for i in range(4)]  # and API links; the station's links
             + [at["payload"]])  # the payload vehicle's (signed too: it takes orders)
    stop, sent = threading.Event(), {"n": 0}

    def fuzz():
        # a datagram to a port not yet bound is lost, never heard: wait for the last of them (the
        # payload vehicle's, 4-6 s after the launch), then for the station to fly (its signed
        # streams newer than the replays)
        end = time.monotonic() + 120.0
        while not stop.is_set() and not set(ports) <= bound_udp_ports() and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(1.0)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while not stop.is_set() and sent["n"] < FRAMES:
            kind = rnd.randrange(5)
            f = rnd.choice(foreign)
            if kind == 0:
                data = rnd.randbytes(rnd.randrange(1, 300))
            elif kind == 1:
                data = bytes(b ^ (1 << rnd.randrange(8)) if rnd.random() < 0.05 else b for b in f)
            elif kind == 2:
                data = f[:rnd.randrange(1, len(f))]
            elif kind == 3:
                data = f
            else:
                data = rnd.choice(replay)
            sock.sendto(data, ("127.0.0.1", rnd.choice(ports)))
            sent["n"] += 1
            if sent["n"] % 200 == 0:
                time.sleep(0.009)  # ~20,000 a second: the receivers parse them without the kernel dropping

    th = threading.Thread(target=fuzz, daemon=True)
    th.start()
    try:
        r = fly(mission, tmp_path / "fuzzed", "--lockstep", "--sign-key", str(key), offset=off, timeout=400)
    finally:
        stop.set()
        th.join(5.0)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    assert sent["n"] == FRAMES, f"the flight ended after {sent['n']} of {FRAMES} fuzz frames"
    calm = json.loads((tmp_path / "calm" / "summary.json").read_text())
    fuzzed = json.loads((tmp_path / "fuzzed" / "summary.json").read_text())
    payload, payload_calm = fuzzed.pop("payload_vehicle"), calm.pop("payload_vehicle")
    assert {k: v for k, v in fuzzed.items() if k not in WALL_FIELDS} == \
        {k: v for k, v in calm.items() if k not in WALL_FIELDS}
    untouched = ("mission_items", "started", "reached", "commands", "bad_input", "uploads")
    assert {k: payload[k] for k in untouched} == {k: payload_calm[k] for k in untouched}  # no order got in
    sim = json.loads((tmp_path / "fuzzed" / "sitl_summary.json").read_text())["link_counters"]
    station, at_payload = fuzzed["link_counters"], fuzzed["payload_vehicle_link_counters"]
    bad = sum(sim.get(k, 0) + station.get(k, 0) + at_payload.get(k, 0) for k in BAD_KINDS)
    calm_sim = json.loads((tmp_path / "calm" / "sitl_summary.json").read_text())["link_counters"]
    heard = (sim["rx_datagrams"] - calm_sim["rx_datagrams"]
             + station["rx_datagrams"] - calm["link_counters"]["rx_datagrams"]
             + at_payload.get("rx_datagrams", 0)
             - calm["payload_vehicle_link_counters"].get("rx_datagrams", 0))
    assert heard > 0.99 * FRAMES, (heard, sim, station)  # (UDP may drop a few under load)
    assert bad >= 0.95 * heard, (bad, heard, sim, station)  # every bad datagram counted, once or more
    assert sim["bad_signature"] > 0 and sim["unsigned_refused"] > 0 and station["unsigned_refused"] > 0
    assert at_payload["unsigned_refused"] > 0 and at_payload["bad_signature"] > 0
    assert os.path.getsize(tmp_path / "fuzzed" / "flight.npz") > 0
