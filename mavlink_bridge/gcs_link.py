"""A ground-station-side UDP endpoint that talks to many vehicles on one port (like QGC on 14550).

It binds ``port``, remembers the address each system id sends from, and sends to a
vehicle at that address. ``recv_match`` waits for a message by type, system id and an
optional predicate, keeping everything else it reads in a backlog of the newest
``BACKLOG_PER_TYPE`` of each type. Kept by type, a wait looks only at the kind it waits for: a
single list of everything (four vehicles' telemetry) took each wait through 20,000 messages,
and a test reading a lockstep flight fell seconds behind it (3 MB queued in the socket).
"""

import select
import socket
import time
from collections import deque
from itertools import count

from pymavlink.dialects.v20 import common as mavlink

BACKLOG_PER_TYPE = 2000


class _Sink:
    def __init__(self):
        self.buf = b""

    def write(self, b):
        self.buf = bytes(b)


class GcsLink:
    def __init__(self, port: int = 14550, host: str = "127.0.0.1", sysid: int = 245, compid: int = 190):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.sysid, self.compid = sysid, compid
        self._sink = _Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.peers: dict[int, tuple] = {}
        self.backlog: dict[str, deque] = {}  # type -> (arrival number, message), oldest first
        self._arrivals = count()

    def encode(self, msg) -> bytes:
        self.mav.send(msg)
        return self._sink.buf

    def send(self, target: int, msg) -> None:
        self.send_raw(target, self.encode(msg))

    def send_raw(self, target: int, data: bytes) -> None:
        self.sock.sendto(data, self.peers[target])

    def _read(self, timeout: float) -> list:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        out = []
        if not r:
            return out
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            for m in self._parser.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    continue
                self.peers.setdefault(m.get_srcSystem(), addr)
                out.append(m)
        return out

    def pump(self, timeout: float = 0.0) -> None:
        for m in self._read(timeout):
            self._keep(m)

    def _keep(self, m) -> None:
        kept = self.backlog.get(t := m.get_type())
        if kept is None:
            kept = self.backlog[t] = deque(maxlen=BACKLOG_PER_TYPE)
        kept.append((next(self._arrivals), m))

    def recv_match(self, mtype=None, sysid=None, cond=None, timeout: float = 3.0):
        types = (mtype,) if isinstance(mtype, str) else mtype
        end = time.monotonic() + timeout

        def ok(m):
            return ((types is None or m.get_type() in types)
                    and (sysid is None or m.get_srcSystem() == sysid)
                    and (cond is None or cond(m)))

        oldest = None  # (kept deque, (arrival, message)) of the earliest kept match
        for name in list(self.backlog) if types is None else types:
            for entry in self.backlog.get(name, ()):
                if ok(entry[1]):
                    if oldest is None or entry[0] < oldest[1][0]:
                        oldest = (self.backlog[name], entry)
                    break
        if oldest is not None:
            kept, entry = oldest
            kept.remove(entry)
            return entry[1]
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            for k, m in enumerate(msgs := self._read(min(left, 0.05))):
                if ok(m):
                    for rest in msgs[k + 1:]:
                        self._keep(rest)
                    return m
                self._keep(m)

    def drop(self, mtype: str) -> None:
        """Forget the kept messages of one type (older than what a wait is about)."""
        self.backlog.pop(mtype, None)

    def drain(self) -> None:
        self.backlog.clear()
        while self._read(0.0):
            pass

    def wait_vehicles(self, n: int, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while len(self.peers) < n and time.monotonic() < end:
            self.pump(0.05)
        return len(self.peers) >= n

    def close(self) -> None:
        self.sock.close()
