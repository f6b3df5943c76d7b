"""MAVLink 2 signing (mavlink_bridge.signing): the links' rule, a signed flight under attack,
and MAVProxy with and without the key. Real sockets and processes throughout."""

import importlib.util
import json
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.mavlink_bridge.signing import KEY_ENV, secret

from tests.sitl_proc import ROOT, run_mavproxy
from tests.test_gcs import ENV, WALL_FIELDS, fly, short_paper

GCS_HB = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
FORCE_DISARM = M.MAVLink_command_long_message(0, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                              0, 0, 0, 0, 0)


def _pair(port, passphrase_a="one phrase", passphrase_b="one phrase"):
    a = UdpLink("127.0.0.1", port, "127.0.0.1", port + 1, 1, name="a")
    b = UdpLink("127.0.0.1", port + 1, "127.0.0.1", port, 255, name="b")
    a.enable_signing(passphrase_a)
    b.enable_signing(passphrase_b)
    return a, b


def _take(link, wait=0.05):
    time.sleep(wait)
    return [m.get_type() for m in link.receive()]


def test_a_signed_link_takes_signed_frames_and_counts_the_rest():
    """Signed with the key: accepted. Unsigned, signed with another key, replayed: refused and
    counted apart. RADIO_STATUS unsigned: accepted, as PX4 accepts it."""
    a, b = _pair(42101)
    other = UdpLink("127.0.0.1", 42103, "127.0.0.1", 42101, 200, name="other")
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        b.send(GCS_HB)
        assert _take(a) == ["HEARTBEAT"]
        other.send(GCS_HB)
        assert _take(a) == [] and a.stats["unsigned_refused"] == 1
        other.enable_signing("another phrase")
        other.send(FORCE_DISARM)
        assert _take(a) == [] and a.stats["bad_signature"] == 1
        frame = GCS_HB.pack(b.mav)  # signed with the key, once
        raw.sendto(frame, ("127.0.0.1", 42101))
        assert _take(a) == ["HEARTBEAT"]
        raw.sendto(frame, ("127.0.0.1", 42101))  # the same frame again: a replay
        assert _take(a) == [] and a.stats["bad_signature"] == 2
        UdpLink("127.0.0.1", 42104, "127.0.0.1", 42101, 51).send(
            M.MAVLink_radio_status_message(200, 190, 80, 3, 7, 0, 0))
        assert _take(a) == ["RADIO_STATUS"]
        assert a.stats["rx"] == 3
    finally:
        for link in (a, b, other):
            link.close()
        raw.close()


def test_a_forged_future_timestamp_cannot_shut_a_stream_out():
    """A frame with the right header, a far-future timestamp and a wrong signature must not move
    the stream's clock (pymavlink's own check would, and then refuse every honest frame)."""
    a, b = _pair(42111)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        b.send(GCS_HB)
        assert _take(a) == ["HEARTBEAT"]
        frame = bytearray(GCS_HB.pack(b.mav))
        frame[-12:-6] = (2**47).to_bytes(6, "little")  # the timestamp, years ahead
        raw.sendto(bytes(frame), ("127.0.0.1", 42111))
        assert _take(a) == [] and a.stats["bad_signature"] == 1
        b.send(GCS_HB)
        assert _take(a) == ["HEARTBEAT"]
    finally:
        a.close()
        b.close()
        raw.close()


def test_the_key_file_and_its_errors(tmp_path):
    """The key is a passphrase: from a file's first line, or the environment; an empty or
    unreadable file is a one-line error naming it."""
    key = tmp_path / "key"
    key.write_text("")
    cmd = [sys.executable, "-m", "quadlift.cli", "fly", "--lockstep", "--sign-key", str(key),
           "--out", str(tmp_path / "out")]
    r = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().endswith(f"--sign-key {key}: the file is empty; its first line is the passphrase")
    cmd[cmd.index(str(key))] = str(tmp_path / "missing")
    r = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "cannot read it (No such file or directory)" in r.stderr
    assert secret("abc") == bytes.fromhex("ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad")


def test_a_signed_flight_ignores_forced_disarms_and_flies_unchanged(tmp_path):
    """`fly --sign` in lockstep while a second sender on loopback sends forced disarms to every
    vehicle port, unsigned and signed with a forged key: every one refused and counted, the
    vehicles say once that they refused unsigned frames, and the flight's numbers are those of
    the same signed flight left alone."""
    mission = short_paper(tmp_path, duration=10.0)
    off = 700
    ports = [p + off + i for p in (18570, 14580) for i in range(4)]
    stop = threading.Event()
    sent = {"n": 0}

    def attack():
        plain = M.MAVLink(None, srcSystem=255, srcComponent=190)
        forged = M.MAVLink(None, srcSystem=255, srcComponent=190)
        forged.signing.secret_key, forged.signing.sign_outgoing = secret("a guess"), True
        forged.signing.timestamp = 2**40
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while not stop.is_set():
            for mav in (plain, forged):
                for tgt, port in enumerate(ports):
                    FORCE_DISARM.target_system = tgt % 4 + 1
                    sock.sendto(FORCE_DISARM.pack(mav), ("127.0.0.1", port))
                    sent["n"] += 1
            time.sleep(0.02)

    r0 = fly(mission, tmp_path / "calm", "--lockstep", "--sign", offset=off)
    assert r0.returncode == 0 and r0.stdout.splitlines()[0] == "status: completed", r0.stdout + r0.stderr
    th = threading.Thread(target=attack, daemon=True)
    th.start()
    try:
        r = fly(mission, tmp_path / "attacked", "--lockstep", "--sign", offset=off)
    finally:
        stop.set()
        th.join(2.0)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    calm = json.loads((tmp_path / "calm" / "summary.json").read_text())
    hit = json.loads((tmp_path / "attacked" / "summary.json").read_text())
    assert hit["signed"] is True
    same = {k: v for k, v in calm.items() if k not in WALL_FIELDS}
    assert {k: v for k, v in hit.items() if k not in WALL_FIELDS} == same
    lc = json.loads((tmp_path / "attacked" / "sitl_summary.json").read_text())["link_counters"]
    assert lc["unsigned_refused"] > 100 and lc["bad_signature"] > 100, lc
    assert lc["unsigned_refused"] + lc["bad_signature"] <= sent["n"]
    assert "says: Unsigned MAVLink refused: signing on" in r.stderr, r.stderr[-2000:]  # the station relays it


def test_mavproxy_with_the_key_reads_parameters_and_without_it_is_refused(tmp_path):
    """A signed fleet (`quadlift sitl` with the key in QUADLIFT_SIGNING_KEY): MAVProxy given the
    same passphrase (`signing key PASSPHRASE`) downloads vehicle 4's parameters; without it its
    requests are refused and counted, and vehicle 4 says why."""
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.fail("MAVProxy is not installed; it is in the test extra: pip install -e '.[test]'")
    from tests.sitl_proc import SitlProc
    from tests.test_sitl_vehicle import make_vehicle

    n_params = len(make_vehicle(ROOT / "missions" / "hover.toml").params)
    phrase = "mavproxy-shares-this"  # one word: MAVProxy splits its commands on spaces
    s = SitlProc(34550, log_dir=tmp_path / "sitl", env={KEY_ENV: phrase})
    try:
        s.wait_ready()
        got = f"Received {n_params} parameters"
        keyed = run_mavproxy(tmp_path / "keyed", s.gcs_port, f"signing key {phrase}; vehicle 4",
                          lambda t: got in t, seconds=40.0)
        bare = run_mavproxy(tmp_path / "bare", s.gcs_port, "vehicle 4", lambda t: False, seconds=8.0)
    finally:
        s.stop()
    status = json.loads((tmp_path / "sitl" / "sitl_summary.json").read_text())["link_counters"]
    assert got in keyed, keyed[-2000:]
    assert got not in bare, bare[-2000:]
    assert "Unsigned MAVLink refused: signing on" in bare, bare[-2000:]
    assert status.get("unsigned_refused", 0) > 0, status


def test_with_signing_on_the_payload_vehicle_takes_orders_signed_with_the_key_only():
    """The payload vehicle takes orders (Land, go-to, parameters): with signing on, as the
    station turns it on with --sign, an unsigned or wrongly signed Land is refused and counted,
    never carried out; the same Land signed with the key is acknowledged and queued."""
    import numpy as np
    from quadlift.gcs.payload_vehicle import PayloadVehicle

    from quadlift.mission import load_mission

    pv = PayloadVehicle(load_mission(ROOT / "missions" / "lift.toml"), "127.0.0.1", 36710, "127.0.0.1", 36711)
    pv.link.enable_signing("payload key")
    pv.update(30.0, [0.0, 3.0, 5.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0], "route", True)
    land = M.MAVLink_command_long_message(100, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    try:
        for port, key in ((36712, None), (36713, "another key"), (36714, "payload key")):
            client = UdpLink("127.0.0.1", port, "127.0.0.1", 36710, 255, name="qgc")
            if key is not None:
                client.enable_signing(key)
            client.send(GCS_HB)  # (a ground station's heartbeat: the vehicle answers where it comes from)
            client.send(land)
            acks = []
            end = time.monotonic() + 1.0
            while time.monotonic() < end and not acks:
                pv.serve(time.monotonic())
                acks = [m for m in client.receive() if m.get_type() == "COMMAND_ACK"]
                time.sleep(0.01)
            client.close()
            if key == "payload key":
                assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED]
            else:
                assert not acks and not pv.requests, (key, acks, pv.requests)
        assert pv.requests == [("land",)]
        assert pv.link.stats["unsigned_refused"] >= 1 and pv.link.stats["bad_signature"] >= 1, pv.link.stats
    finally:
        pv.close()
