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
                         controllers must not use them, MODEL.md section 3)

A lockstep simulator with link impairments also publishes, every tick, a clock record
on ``quadlift/<fleet>/lockstep/clock`` (:func:`clock_key`), which no impairment touches::

    0      2     uint16  version (= 1)
    2      2     uint16  n, number of vehicles
    4      4     uint32  payload records released so far (put on the payload key)
    8      8     uint64  t_us, the tick's sim time
    16     4n    n x uint32  datagrams released so far on each vehicle's API link

The station answers tick t_us once it has received that many records and datagrams, so
what it knows at a tick is what the impaired link delivered by then, bit for bit.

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


CLOCK = struct.Struct("<HHIQ")


def payload_key(fleet: str) -> str:
    return f"quadlift/{fleet}/payload/state"


def clock_key(fleet: str) -> str:
    return f"quadlift/{fleet}/lockstep/clock"


@dataclass
class Clock:
    t_us: int
    payload_released: int
    api_released: tuple[int, ...]


def encode_clock(t_us: int, payload_released: int, api_released) -> bytes:
    n = len(api_released)
    return CLOCK.pack(VERSION, n, payload_released & 0xFFFFFFFF, int(t_us)) + struct.pack(
        f"<{n}I", *(c & 0xFFFFFFFF for c in api_released))


def decode_clock(data: bytes) -> Clock:
    """Parse one clock record; raises ValueError on a wrong version or length."""
    data = bytes(data)
    if len(data) < CLOCK.size:
        raise ValueError(f"clock record too short: {len(data)} bytes")
    version, n, released, t_us = CLOCK.unpack_from(data)
    if version != VERSION or len(data) != CLOCK.size + 4 * n:
        raise ValueError(f"clock record version {version}, length {len(data)}: not version {VERSION} "
                         f"with {CLOCK.size} + 4 x {n} bytes")
    return Clock(t_us, released, struct.unpack_from(f"<{n}I", data, CLOCK.size))


def peer_config(listen=None, connect=None) -> str:
    """Zenoh peer-mode config (JSON5) with multicast scouting off: only the given endpoints."""
    c = {"mode": "peer", "scouting": {"multicast": {"enabled": False}}}
    if listen:
        c["listen"] = {"endpoints": list(listen)}
    if connect:
        c["connect"] = {"endpoints": list(connect)}
    return json.dumps(c)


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
