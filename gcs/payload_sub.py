"""The payload state over Zenoh (mavlink_bridge.payload_wire), as the ground station reads it.

A peer session (multicast scouting off) *connects* to the simulator's endpoint. Zenoh
delivers samples on its own thread; the callback decodes them, keeps them in a short
queue and writes one byte to a socket pair, so the ground station's single ``select``
wakes on payload data as on MAVLink datagrams. Records that fail to decode (wrong
version or length) or hold non-finite values are dropped and counted.

The lockstep clock records of an impaired simulator (payload_wire) arrive on the same
key, in order after the records of their tick, and go to ``clocks`` (their t_us).
"""

import math
import socket
import threading
from collections import Counter, deque

from quadlift.mavlink_bridge import payload_wire


class PayloadSubscriber:
    def __init__(self, fleet: str, endpoint: str = "tcp/127.0.0.1:7447"):
        import zenoh  # heavy: only when subscribing

        self.key = payload_wire.payload_key(fleet)
        self.endpoint = endpoint
        self.counters: Counter = Counter()
        self._lock = threading.Lock()
        self._queue: deque = deque(maxlen=4096)
        self._rx, self._tx = socket.socketpair()
        self._rx.setblocking(False)
        self._tx.setblocking(False)
        self.session = zenoh.open(zenoh.Config.from_json5(payload_wire.peer_config(connect=[endpoint])))
        self.clocks: deque = deque(maxlen=4096)
        self.sub = self.session.declare_subscriber(self.key, self._on_sample)

    def _wake(self) -> None:
        try:
            self._tx.send(b"\0")
        except BlockingIOError:  # the main loop is behind; it drains the queue anyway
            pass

    def _on_sample(self, sample) -> None:
        data = bytes(sample.payload)
        if len(data) == payload_wire.CLOCK.size and (t := payload_wire.clock_time(data)) is not None:
            with self._lock:
                self.clocks.append(t)
            self._wake()
            return
        try:
            rec = payload_wire.decode(data)
        except ValueError:
            self.counters["bad_record"] += 1
            return
        # on the path a lockstep tick waits on: two reductions, not four numpy calls (a sum
        # is finite iff every term is; |q|^2 within 2e-3 of 1 is |q| within 1e-3)
        q = rec.quaternion
        if not (math.isfinite(rec.position.sum() + rec.velocity.sum()) and abs(float(q @ q) - 1.0) < 2e-3):
            self.counters["bad_value"] += 1
            return
        with self._lock:
            self._queue.append(rec)
        self.counters["samples"] += 1
        self._wake()

    def fileno(self) -> int:
        return self._rx.fileno()

    def take(self) -> tuple[list, list]:
        """(samples, clock times) received since the last call, oldest first, taken together: a
        clock record is never seen before a sample that arrived ahead of it."""
        try:
            self._rx.recv(4096)  # one wake-up byte per sample; more than 4096 wake select again
        except BlockingIOError:
            pass
        with self._lock:
            out, clocks = list(self._queue), list(self.clocks)
            self._queue.clear()
            self.clocks.clear()
        return out, clocks

    def close(self) -> None:
        for end in (self.sub.undeclare, self.session.close):
            try:
                end()
            except Exception:  # noqa: BLE001  closing a broken session must not hide the run's result
                pass
        self._rx.close()
        self._tx.close()
