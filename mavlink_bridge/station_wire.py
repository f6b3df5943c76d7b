"""The ground station's view record, published over Zenoh for viewers (``quadlift view``).

Key: ``quadlift/<fleet>/gcs/row`` (:func:`row_key`). One record per full flight-log row of
the station (``quadlift.flightlog``: 50 Hz of sim time by default), so a viewer shows what
the station measured and commanded, and a viewer on another host needs nothing but Zenoh.
Little-endian: a 6-byte header, then float64 columns in the order of :data:`COLUMNS`::

    offset size  field
    0      2     uint16  version (= 1)
    2      2     uint16  n, number of vehicles
    4      2     uint16  phase: index into PHASES (0 = no operation: the paper's in-air flight)
    6      8 k   k = 18 + 13 n float64: the columns below, each flattened row-major

The columns are the flight log's (same names, units and frames) plus ``active`` (1.0 while a
vehicle carries its cable, 0.0 once released). A reader checks ``version`` and the length.
"""

import struct

import numpy as np

VERSION = 1
HEADER = struct.Struct("<HHH")
#: name -> shape (n: vehicles); the flight log's columns a viewer draws, then ``active``
COLUMNS = (
    ("t", ()), ("ref_t", ()), ("payload_pos", (3,)), ("payload_quat", (4,)), ("payload_ref", (3,)),
    ("quad_pos", ("n", 3)), ("quad_quat", ("n", 4)), ("tension", ("n",)), ("tension_d", ("n",)),
    ("desired_dir", ("n", 3)), ("gains_payload", (2, 3)), ("active", ("n",)),
)
#: operation phases (quadlift.control.operation), after "flying" (no operation); an operator's
#: detours last, so the indices of the others stay as they were
PHASES = ("flying", "takeoff", "pickup", "climb", "route", "transfer", "setdown", "slacken", "land", "done",
          "goto", "return", "rejoin")


def row_key(fleet: str) -> str:
    return f"quadlift/{fleet}/gcs/row"


def _shapes(n: int):
    return [(name, tuple(n if d == "n" else d for d in shape)) for name, shape in COLUMNS]


def values_per_row(n: int) -> int:
    return 18 + 13 * n


def encode_row(row: dict, phase: str | None, active) -> bytes:
    """One record from a flight-log row (``FlightLog.row``), its phase and the active mask."""
    n = len(active)
    parts = [np.ravel(row[name]) if name != "active" else np.asarray(active, float)
             for name, _ in COLUMNS]
    head = HEADER.pack(VERSION, n, PHASES.index(phase or "flying"))
    return head + np.concatenate(parts).astype("<f8").tobytes()


def decode_row(data: bytes) -> tuple[dict, str] | None:
    """(row, phase) of one record, or None if it is not a version-1 record of a valid length."""
    if len(data) < HEADER.size:
        return None
    version, n, phase = HEADER.unpack_from(data)
    if version != VERSION or phase >= len(PHASES) or len(data) != HEADER.size + 8 * values_per_row(n):
        return None
    flat = np.frombuffer(data, "<f8", offset=HEADER.size)
    row, k = {}, 0
    for name, shape in _shapes(n):
        size = int(np.prod(shape)) if shape else 1
        row[name] = flat[k] if not shape else flat[k:k + size].reshape(shape)
        k += size
    return row, PHASES[phase]
