"""MAVLink .tlog files: each record is an 8-byte big-endian unix time in microseconds
followed by the raw frame. pymavlink (``mavutil.mavlink_connection(path)``,
mavlogdump), MAVProxy and QGC read them."""

import struct
import time

_TS = struct.Struct(">Q")


class TlogWriter:
    """Buffered .tlog writer; ``flush`` and ``close`` are safe to call any time, twice."""

    def __init__(self, path, buffer_bytes: int = 1 << 16):
        self.path = str(path)
        self._f = open(self.path, "wb", buffering=buffer_bytes)  # noqa: SIM115
        self.records = 0

    def write(self, frame: bytes, unix_us: int | None = None) -> None:
        if self._f is None:
            return
        if unix_us is None:
            unix_us = int(time.time() * 1e6)
        self._f.write(_TS.pack(unix_us) + bytes(frame))
        self.records += 1

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None
