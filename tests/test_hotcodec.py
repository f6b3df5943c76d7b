"""The per-tick frames' codec against pymavlink, both directions, and its fallbacks."""

import time

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401
from pymavlink.dialects.v20 import common as M
from quadlift.mavlink_bridge import hotcodec
from quadlift.mavlink_bridge.link import UdpLink


def _random_messages(rng, n):
    for _ in range(n):
        f = [float(np.float32(x)) for x in rng.normal(0.0, 50.0, 8)]
        t = int(rng.integers(0, 2**32))
        if rng.random() < 0.2:
            f[3:] = [0.0] * 5  # trailing zeros: MAVLink 2 trims them from the payload
        yield M.MAVLink_local_position_ned_message(t, *f[:6])
        q = [f[0], f[1], f[2], f[3]]
        yield M.MAVLink_set_attitude_target_message(t, int(rng.integers(0, 256)), int(rng.integers(0, 256)),
                                                    int(rng.integers(0, 256)) if rng.random() < 0.8 else 0,
                                                    q, f[4], f[5], f[6], f[7] if rng.random() < 0.8 else 0.0)
        yield M.MAVLink_actuator_output_status_message(t, 15, f[:4] + [0.0] * 28)
        name = bytes(rng.integers(65, 91, int(rng.integers(0, 11))).astype(np.uint8))
        yield M.MAVLink_debug_float_array_message(t, name, int(rng.integers(0, 2**16)), f[:6] + [0.0] * 52)


def test_pack_is_byte_identical_to_pymavlink():
    rng = np.random.default_rng(1)
    mav = M.MAVLink(None, srcSystem=7, srcComponent=1)
    for k, msg in enumerate(_random_messages(rng, 500)):
        mav.seq = k % 256
        ours = hotcodec.HOT[msg.id].pack(msg, k % 256, 7, 1)
        assert ours == msg.pack(mav)


def test_parse_matches_pymavlink_field_by_field():
    rng = np.random.default_rng(2)
    mav = M.MAVLink(None, srcSystem=3, srcComponent=1)
    parser = M.MAVLink(None)
    for msg in _random_messages(rng, 500):
        frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        ours, end = hotcodec.parse_hot(frame, 0)
        ref = parser.parse_buffer(frame)[0]
        assert end == len(frame) and ours.get_type() == ref.get_type()
        assert (ours.get_srcSystem(), ours.get_srcComponent(), ours.get_seq()) == (3, 1, ref.get_seq())
        assert ours.get_msgbuf() == bytes(ref.get_msgbuf())
        for name in ref.fieldnames:
            assert getattr(ours, name) == getattr(ref, name), name


def test_everything_else_is_left_to_pymavlink():
    mav = M.MAVLink(None, srcSystem=3, srcComponent=1)
    good = M.MAVLink_local_position_ned_message(5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.5).pack(mav)
    bad_crc = bytearray(good)
    bad_crc[-2] ^= 0x01
    longer = bytearray(good)  # a newer dialect's extension: longer than this one's layout
    longer[1] = hotcodec.HOT[32].size + 4
    heartbeat = M.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3).pack(mav)
    for frame in (bytes(bad_crc), bytes(longer), heartbeat, good[:-1], b"\xfe" + good[1:], b""):
        assert hotcodec.parse_hot(frame, 0) == (None, 0)


def test_link_mixes_both_paths_and_counts_bad_frames():
    a = UdpLink("127.0.0.1", 0, "127.0.0.1", 9, 1)
    mav = M.MAVLink(None, srcSystem=3, srcComponent=1)
    lpn = M.MAVLink_local_position_ned_message(5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.5).pack(mav)
    hb = M.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3).pack(mav)
    bad = bytearray(lpn)
    bad[-1] ^= 0xFF
    got = a.parse_datagram(lpn + lpn + hb + lpn)
    assert [m.get_type() for m in got] == ["LOCAL_POSITION_NED"] * 2 + ["HEARTBEAT", "LOCAL_POSITION_NED"]
    assert got[-1].z == 3.0 and got[-1].vz == 0.5
    assert [m.get_type() for m in a.parse_datagram(lpn + bytes(bad) + lpn)] == ["LOCAL_POSITION_NED"] * 2
    assert a.stats["bad_crc"] == 1 and a.stats["rx"] == 6
    a.close()


def test_link_sends_hot_and_pymavlink_frames_on_one_sequence():
    rx = UdpLink("127.0.0.1", 0, "127.0.0.1", 9, 1)
    tx = UdpLink("127.0.0.1", 0, "127.0.0.1", rx.sock.getsockname()[1], 9)
    for k in range(300):
        if k % 3:
            tx.send(M.MAVLink_set_attitude_target_message(k, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5))
        else:
            tx.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    got, end = [], time.monotonic() + 2.0
    while len(got) < 300 and time.monotonic() < end:
        got.extend(rx.receive())
    assert [m.get_seq() for m in got] == [k % 256 for k in range(300)]
    assert [m.time_boot_ms for m in got if m.get_type() == "SET_ATTITUDE_TARGET"] == \
        [k for k in range(300) if k % 3]
    assert all(m.get_srcSystem() == 9 for m in got)
    tx.close()
    rx.close()


def test_signed_links_keep_pymavlink():
    tx = UdpLink("127.0.0.1", 0, "127.0.0.1", 9, 9)
    tx.mav.signing.sign_outgoing = True
    tx.mav.signing.secret_key = bytes(32)
    tx.mav.signing.link_id = 1
    frames = []
    tx._emit = frames.append
    tx.send(M.MAVLink_local_position_ned_message(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
    assert frames[0][2] & M.MAVLINK_IFLAG_SIGNED and hotcodec.parse_hot(frames[0], 0) == (None, 0)
    tx.close()


def _fields(m):
    names = getattr(M, f"MAVLink_{m.get_type().lower()}_message").fieldnames
    return m.get_type(), m.get_seq(), [getattr(m, f) for f in names]


def test_mutated_frames_decode_as_pymavlink_does():
    """Byte flips, truncations and length lies in datagrams of hot frames: the link returns
    exactly the messages pymavlink alone returns, and never raises."""
    rng = np.random.default_rng(3)
    mav = M.MAVLink(None, srcSystem=3, srcComponent=1)
    frames = [m.pack(mav) for m in _random_messages(rng, 50)]
    link = UdpLink("127.0.0.1", 0, "127.0.0.1", 9, 1)
    for _ in range(3000):
        k = int(rng.integers(1, 4))
        data = bytearray(b"".join(frames[int(i)] for i in rng.integers(0, len(frames), k)))
        for _ in range(int(rng.integers(0, 3))):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        if rng.random() < 0.2:
            data = data[:int(rng.integers(1, len(data)))]
        data = bytes(data)
        ref = M.MAVLink(None)
        ref.robust_parsing = True
        want = [_fields(m) for m in ref.parse_buffer(data) or []
                if m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN_")]
        got = [_fields(m) for m in link.parse_datagram(data)]
        assert [(t, s) for t, s, _ in got] == [(t, s) for t, s, _ in want]
        for (_, _, a), (_, _, b) in zip(got, want, strict=True):
            np.testing.assert_array_equal(np.array(a, dtype=object), np.array(b, dtype=object))
    link.close()


def test_signed_hot_frames_are_pymavlinks_bytes_and_are_checked_on_the_way_in():
    """With signing, the hot codec packs the frame pymavlink packs (signature block and clock
    step included) and parses a signed frame only when the link's verifier accepts it."""
    from quadlift.mavlink_bridge.signing import secret, verifier

    msg = M.MAVLink_set_attitude_target_message(1000, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.9)
    ref, ours = (M.MAVLink(None, srcSystem=255, srcComponent=190) for _ in range(2))
    for mav in (ref, ours):
        mav.signing.secret_key, mav.signing.sign_outgoing = secret("k"), True
        mav.signing.timestamp, mav.signing.link_id = 10**9, 3
    frame = hotcodec.HOT[msg.id].pack(msg, 0, 255, 190, ours.signing)
    assert frame == msg.pack(ref) and ours.signing.timestamp == ref.signing.timestamp
    rx = M.MAVLink(None)
    rx.signing.secret_key, rx.signing.timestamp = secret("k"), 10**9
    check = verifier(rx)
    m, end = hotcodec.parse_hot(frame, 0, check)
    assert m.get_type() == "SET_ATTITUDE_TARGET" and end == len(frame) and m.thrust == pytest.approx(0.9)
    assert hotcodec.parse_hot(frame, 0, check) == (None, 0)  # the same frame again: a replay
    assert hotcodec.parse_hot(frame, 0) == (None, 0)  # a signed frame on a link without a key: pymavlink's
    unsigned = hotcodec.HOT[msg.id].pack(msg, 0, 255, 190)
    assert hotcodec.parse_hot(unsigned, 0, check) == (None, 0)  # unsigned on a signed link: refused there
