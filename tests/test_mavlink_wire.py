"""Parameter encoding, the payload-state record, PX4 custom modes, tlog and link parsing."""

import math
import os
import struct

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401
from quadlift.mavlink_bridge import payload_wire, px4
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.mavlink_bridge.params import INT32, REAL32, ParamTable, int_to_wire, wire_to_int
from quadlift.mavlink_bridge.tlog import TlogWriter


def test_bytewise_int_encoding():
    assert wire_to_int(int_to_wire(4001)) == 4001
    assert struct.pack("<f", int_to_wire(7)) == struct.pack("<i", 7)


def test_param_table_validates():
    t = ParamTable()
    t.add("A", REAL32, 1.0, 0.0, 2.0)
    t.add("B", INT32, 3, 0, 10)
    t.add("RO", INT32, 1, readonly=True)
    assert t.set("A", 1.5) and t["A"] == 1.5
    assert not t.set("A", 5.0) and t["A"] == 1.5
    assert not t.set("A", math.nan) and t["A"] == 1.5
    assert t.set("B", int_to_wire(7), INT32) and t["B"] == 7
    assert not t.set("RO", int_to_wire(2), INT32) and t["RO"] == 1
    assert not t.set("NOPE", 1.0)
    assert [p.name for p in t] == ["A", "B", "RO"] and t.index("B") == 1
    with pytest.raises(ValueError, match="^parameter name 'XXXXXXXXXXXXXXXXX' is longer than 16 characters$"):
        t.add("X" * 17, REAL32, 0.0)


def test_custom_mode_layout():
    assert px4.OFFBOARD_MODE == 6 << 16
    assert px4.HOLD == (4 << 16) | (3 << 24)
    assert px4.split_custom_mode(px4.HOLD) == (4, 3)
    assert px4.mode_name(px4.HOLD) == "AUTO.LOITER"
    assert len({px4.uid_for(i) for i in range(1, 9)}) == 8


def test_payload_record_roundtrip_and_layout():
    data = payload_wire.encode(7, 1_234_567, [1, 2, 3], [4, 5, 6], [1, 0, 0, 0], [0.1, 0.2, 0.3],
                               [10.0, 20.0, 30.0, 40.0])
    assert len(data) == 120 + 32
    assert struct.unpack_from("<HHIQ", data) == (1, 4, 7, 1_234_567)
    s = payload_wire.decode(data)
    assert s.seq == 7 and s.t == pytest.approx(1.234567)
    np.testing.assert_array_equal(s.position, [1, 2, 3])
    np.testing.assert_array_equal(s.tensions, [10, 20, 30, 40])
    with pytest.raises(ValueError, match=r"^payload record length 151 != 120 \+ 8 x 4$"):
        payload_wire.decode(data[:-1])
    with pytest.raises(ValueError, match="^payload record version 2, this reader knows 1$"):
        payload_wire.decode(struct.pack("<H", 2) + data[2:])
    assert payload_wire.payload_key("f") == "quadlift/f/payload/state"


def test_tlog_roundtrip(tmp_path):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=3, srcComponent=1)
    frame = m.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3).pack(mav)
    w = TlogWriter(tmp_path / "a.tlog")
    w.write(frame, 1_700_000_000_000_000)
    w.close()
    w.close()
    raw = (tmp_path / "a.tlog").read_bytes()
    assert raw[:8] == struct.pack(">Q", 1_700_000_000_000_000) and raw[8:] == frame
    c = mavutil.mavlink_connection(str(tmp_path / "a.tlog"))
    msg = c.recv_match(type="HEARTBEAT")
    assert msg.get_srcSystem() == 3 and msg.autopilot == 12


def test_link_counts_bad_frames():
    from pymavlink.dialects.v20 import common as m

    a = UdpLink("127.0.0.1", 0, "127.0.0.1", 9, 1)
    mav = m.MAVLink(None, srcSystem=200, srcComponent=1)
    good = m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7] = 0xEE  # message id 0x..EE: not in the dialect (CRC is not even checked)
    assert len(a.parse_datagram(good)) == 1
    assert a.parse_datagram(bytes(bad_crc)) == []
    assert a.parse_datagram(b"\x00garbage\x01") == []
    assert a.parse_datagram(bytes(unknown)) == []
    assert a.parse_datagram(good[:7]) == []  # truncated: next datagram parses cleanly
    assert len(a.parse_datagram(good + good)) == 2
    rng = np.random.default_rng(0)
    for _ in range(200):
        a.parse_datagram(os.urandom(int(rng.integers(1, 300))))
    s = a.stats
    assert s["rx"] == 3 and s["bad_crc"] >= 1 and s["garbage"] >= 1 and s["unknown_msgid"] >= 1
    assert s["truncated"] >= 1
    a.close()
