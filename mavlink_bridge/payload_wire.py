"""The payload-state record published over Zenoh (the payload has no MAVLink identity).

Key: ``quadlift/<fleet>/payload/state`` (:func:`payload_key`). One record per sample,
little-endian, fixed header then N tensions::

    offset size  field
    0      2     uint16  version (= 1)
    2      2     uint16  n, number of cables (tensions that follow)
    4      4     uint32  seq, sample counter from 0
    8      8     uint64  t_us, sim time in microseconds (same clock as MAVLink time_boot_ms)
    16     24    3 x f64 position r_P, m, ENU
    40     24    3 x f64 velocity, m/s, ENU
    64     32    4 x f64 attitude quaternion (w, x, y, z), payload body -> ENU
    96     24    3 x f64 body angular rate, rad/s, payload body frame
    120    8n    n x f64 simulated cable tensions, N (for logging and analysis only:
                         controllers must not use them, docs/MODEL.md section 3)

A lockstep simulator with link impairments also puts, every tick and after the records
that tick released, a 12-byte clock record on the same key (``version`` = CLOCK_VERSION,
then uint16 0, then uint64 t_us), and each vehicle sends SYSTEM_TIME on its API link after
that tick's datagrams; neither is impaired. Zenoh keeps a key's samples in order and a
loopback UDP socket its datagrams, so a station that holds the clock record of t_us and
every vehicle's SYSTEM_TIME of t_us has everything the impaired link delivered by t_us:
an impaired lockstep flight repeats bit for bit.

Frames are the project's (ENU inertial, payload body axes) since no MAVLink tool reads it.
A reader must check ``version`` and reject records whose length is not 120 + 8 n.
"""

import json
import struct
from dataclasses import dataclass

import numpy as np

VERSION = 1
HEADER = struct.Struct("<HHIQ13d")
HEADER_SIZE = HEADER.size  # 120


CLOCK = struct.Struct("<HHQ")
CLOCK_VERSION = 0xC10C


def payload_key(fleet: str) -> str:
    return f"quadlift/{fleet}/payload/state"


def peer_config(listen=None, connect=None) -> str:
    """Zenoh peer-mode config (JSON5) with multicast scouting off: only the given endpoints."""
    c = {"mode": "peer", "scouting": {"multicast": {"enabled": False}}}
    if listen:
        c["listen"] = {"endpoints": list(listen)}
    if connect:
        c["connect"] = {"endpoints": list(connect)}
    return json.dumps(c)


def encode_clock(t_us: int) -> bytes:
    return CLOCK.pack(CLOCK_VERSION, 0, int(t_us))


def clock_time(data: bytes) -> int | None:
    """t_us of a clock record, or None if ``data`` is not one."""
    if len(data) == CLOCK.size:
        version, _, t_us = CLOCK.unpack(data)
        if version == CLOCK_VERSION:
            return t_us
    return None


@dataclass
class PayloadSample:
    seq: int
    t_us: int
    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    rate: np.ndarray
    tensions: np.ndarray

    @property
    def t(self) -> float:
        return self.t_us * 1e-6


def encode(seq: int, t_us: int, position, velocity, quaternion, rate, tensions) -> bytes:
    tensions = np.asarray(tensions, dtype="<f8")
    head = HEADER.pack(VERSION, tensions.size, seq & 0xFFFFFFFF, int(t_us), *position, *velocity,
                       *quaternion, *rate)
    return head + tensions.tobytes()


def decode(data: bytes) -> PayloadSample:
    """Parse one record; raises ValueError on a wrong version or length."""
    data = bytes(data)
    if len(data) < HEADER_SIZE:
        raise ValueError(f"payload record too short: {len(data)} bytes, need >= {HEADER_SIZE}")
    version, n, seq, t_us, *vals = HEADER.unpack_from(data)
    if version != VERSION:
        raise ValueError(f"payload record version {version}, this reader knows {VERSION}")
    if len(data) != HEADER_SIZE + 8 * n:
        raise ValueError(f"payload record length {len(data)} != {HEADER_SIZE} + 8 x {n}")
    v = np.array(vals)
    ten = np.frombuffer(data, dtype="<f8", count=n, offset=HEADER_SIZE).copy()
    return PayloadSample(seq, t_us, v[0:3], v[3:6], v[6:10], v[10:13], ten)
