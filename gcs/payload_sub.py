"""The payload state over Zenoh (mavlink_bridge.payload_wire), as the ground station reads it.

A peer session (multicast scouting off) *connects* to the simulator's endpoint. Zenoh
delivers samples on its own thread; the callback decodes them and hands them over through an
``Inbox`` (mavlink_bridge.inbox), so the ground station's single ``select`` wakes on payload
data as on MAVLink datagrams. Records that fail to decode (wrong
version or length) or hold non-finite values are dropped and counted.

The lockstep clock records of an impaired simulator (payload_wire) arrive on the same
key, in order after the records of their tick, and go to ``clocks`` (their t_us).
"""

import math
from collections import Counter

from quadlift.mavlink_bridge import payload_wire
from quadlift.mavlink_bridge.inbox import Inbox

SAMPLES, CLOCKS = 0, 1  # the inbox's lanes


class PayloadSubscriber:
    def __init__(self, fleet: str, endpoint: str = "tcp/127.0.0.1:7447"):
        import zenoh  # heavy: only when subscribing

        self.key = payload_wire.payload_key(fleet)
        self.endpoint = endpoint
        self.counters: Counter = Counter()
        self._inbox = Inbox(lanes=2)
        self.session = zenoh.open(zenoh.Config.from_json5(payload_wire.peer_config(connect=[endpoint])))
        self.sub = self.session.declare_subscriber(self.key, self._on_sample)

    def _on_sample(self, sample) -> None:
        data = bytes(sample.payload)
        if len(data) == payload_wire.CLOCK.size and (t := payload_wire.clock_time(data)) is not None:
            self._inbox.put(t, CLOCKS)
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
        self.counters["samples"] += 1
        self._inbox.put(rec, SAMPLES)

    def fileno(self) -> int:
        return self._inbox.fileno()

    def take(self) -> tuple[list, list]:
        """(samples, clock times) received since the last call, oldest first, taken together: a
        clock record is never seen before a sample that arrived ahead of it."""
        return self._inbox.take()

    def close(self) -> None:
        for end in (self.sub.undeclare, self.session.close):
            try:
                end()
            except Exception:  # noqa: BLE001  closing a broken session must not hide the run's result
                pass
        self._inbox.close()
