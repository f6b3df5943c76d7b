"""Items handed from a library's callback thread (Zenoh's) to a single-threaded select loop.

The callback queues each item under a lock and writes one byte to a socket pair, so the loop's
``select`` wakes on them as on its datagrams (``fileno``). Items go into lanes, taken together:
an item of one lane is never seen before an item of another that was put ahead of it.
"""

import socket
import threading
from collections import deque


class Inbox:
    def __init__(self, lanes: int = 1, maxlen: int = 4096):
        self._lock = threading.Lock()
        self._lanes = tuple(deque(maxlen=maxlen) for _ in range(lanes))
        self._rx, self._tx = socket.socketpair()
        self._rx.setblocking(False)
        self._tx.setblocking(False)

    def put(self, item, lane: int = 0) -> None:
        with self._lock:
            self._lanes[lane].append(item)
        try:
            self._tx.send(b"\0")
        except BlockingIOError:  # the loop is behind; it takes everything queued anyway
            pass

    def fileno(self) -> int:
        return self._rx.fileno()

    def take(self) -> tuple[list, ...]:
        """Every lane's items since the last call, oldest first."""
        try:
            self._rx.recv(4096)  # one wake-up byte per item; more than 4096 wake select again
        except BlockingIOError:
            pass
        with self._lock:
            out = tuple(list(q) for q in self._lanes)
            for q in self._lanes:
                q.clear()
        return out

    def close(self) -> None:
        self._rx.close()
        self._tx.close()
