"""Link impairments in sim time: loss, delay, jitter, duplication, reordering and outages.

The simulator owns both ends of every link, so it applies the mission's ``[link]`` model
itself (docs/SITL.md, "Link impairments"): a datagram the vehicles send (down) or receive
(up), and a payload record before it is published, is *offered* to its channel at the
sim time of the tick it belongs to, and *released* (sent on the socket, handed to the
vehicle, put on Zenoh) at the first tick at or after its delivery time. Pure: no sockets.

Every random decision is a function of (seed, channel, tick, index of the datagram in that
tick), not of a shared stream: in lockstep the same mission gives the same fates bit for
bit, however many extra datagrams (heartbeats on the wall clock, retries) came before.
"""

import hashlib
import heapq
import struct
from collections import Counter

LINK_KINDS = {"api": 0, "gcs": 1, "payload": 2}
_PACK = struct.Struct("<qqqqq")
_SCALE = 1.0 / 2.0**64


def _uniforms(seed: int, key: int, tick: int, index: int) -> tuple[float, ...]:
    """Five independent uniforms in [0, 1) for one datagram (a counter-based generator)."""
    d = hashlib.blake2b(_PACK.pack(seed, key, tick, index, 0x51), digest_size=40).digest()
    return tuple(v * _SCALE for v in struct.unpack("<5Q", d))


class ChannelModel:
    """One direction of one link of one vehicle (or the payload stream).

    ``offer(now_us, item)`` queues what the channel lets through (zero, one or two copies);
    ``release(now_us)`` returns the items due by ``now_us``, oldest delivery first.
    Delays are rounded to the nearest ``tick_us`` (the simulator sends and receives on
    ticks); the channel is FIFO, except that a ``reorder`` fraction keeps its own jittered
    time and may overtake or fall behind. ``outages``: [(start_us, end_us)) windows in which
    every offered datagram is lost.
    """

    def __init__(self, spec, outages, seed: int, key: int, tick_us: int):
        self.loss, self.dup, self.reorder = float(spec.loss), float(spec.duplicate), float(spec.reorder)
        self.delay_us, self.jitter_us = spec.delay_ms * 1e3, spec.jitter_ms * 1e3
        self.outages = [(int(a), int(b)) for a, b in outages]
        self.seed, self.key, self.tick_us = int(seed), int(key), int(tick_us)
        self.queue: list = []  # heap of (release_us, order, delay s, item)
        self._order = 0
        self._fifo_us = 0  # latest release time given to a FIFO datagram
        self._tick, self._index = -1, 0
        self.counters: Counter = Counter()
        self.delay_sum_us = 0

    def _draw_delay(self, u: float) -> int:
        d = self.delay_us + (2.0 * u - 1.0) * self.jitter_us
        return int(round(max(d, 0.0) / self.tick_us)) * self.tick_us

    def offer(self, now_us: int, item) -> None:
        c = self.counters
        c["offered"] += 1
        if now_us != self._tick:
            self._tick, self._index = now_us, 0
        u = _uniforms(self.seed, self.key, now_us // self.tick_us, self._index)
        self._index += 1
        for a, b in self.outages:
            if a <= now_us < b:
                c["outage"] += 1
                return
        if u[0] < self.loss:
            c["lost"] += 1
            return
        self._queue(now_us, item, u[1], u[2] < self.reorder)
        if u[3] < self.dup:
            c["duplicated"] += 1
            self._queue(now_us, item, u[4], u[2] < self.reorder)

    def _queue(self, now_us: int, item, u_delay: float, reordered: bool) -> None:
        d = self._draw_delay(u_delay)
        t = now_us + d
        if reordered:
            if t < self._fifo_us:
                self.counters["reordered"] += 1
        else:
            t = max(t, self._fifo_us)
            self._fifo_us = t
        self._order += 1
        heapq.heappush(self.queue, (t, self._order, (t - now_us) * 1e-6, item))

    def release(self, now_us: int) -> list:
        """Items due by ``now_us``, in delivery order."""
        q, out = self.queue, []
        while q and q[0][0] <= now_us:
            _, _, delay_s, item = heapq.heappop(q)
            self._delivered(delay_s)
            out.append(item)
        return out

    def _delivered(self, delay_s: float) -> None:
        c = self.counters
        c["delivered"] += 1
        if delay_s > 0:
            c["delayed"] += 1
            self.delay_sum_us += int(round(delay_s * 1e6))

    def summary(self) -> dict:
        c = dict(self.counters)
        c["queued"] = len(self.queue)
        c["delay_sum_ms"] = self.delay_sum_us * 1e-3
        return c


class LinkImpairments:
    """Every channel of a fleet: ``channel(vehicle index, "api" | "gcs", "up" | "down")`` and
    ``payload`` (None where the mission leaves the channel perfect: no cost on the hot path)."""

    def __init__(self, link, n: int, tick_us: int):
        self.spec = link
        self.tick_us = tick_us
        self._channels: dict[tuple, ChannelModel] = {}
        for i in range(n):
            for kind in ("api", "gcs"):
                for direction in ("up", "down"):
                    self._make((i, kind, direction), getattr(link, f"{kind}_{direction}"), i + 1, kind,
                               n, direction)
        self._make(("payload",), link.payload, None, "payload", n, "down")

    def _make(self, name, spec, sysid, kind, n, direction) -> None:
        windows = [(o.start_s * 1e6, (o.start_s + o.duration_s) * 1e6) for o in self.spec.outages
                   if kind in o.links and (sysid is None or not o.vehicles or sysid in o.vehicles)]
        if not (spec.active or windows):
            return
        vehicle = n if sysid is None else sysid - 1
        key = (vehicle * 3 + LINK_KINDS[kind]) * 2 + (direction == "up")
        self._channels[name] = ChannelModel(spec, windows, self.spec.seed, key, self.tick_us)

    def channel(self, i: int, kind: str, direction: str) -> ChannelModel | None:
        return self._channels.get((i, kind, direction))

    @property
    def payload(self) -> ChannelModel | None:
        return self._channels.get(("payload",))

    @property
    def active(self) -> bool:
        return bool(self._channels)

    def summary(self) -> dict:
        """Counters per channel kind (summed over vehicles), for sitl_summary.json."""
        out: dict[str, Counter] = {}
        for name, ch in self._channels.items():
            label = "payload" if name == ("payload",) else f"{name[1]}_{name[2]}"
            out.setdefault(label, Counter()).update(ch.summary())
        res = {}
        for label, c in out.items():
            d = dict(c)
            d["mean_delay_ms"] = d["delay_sum_ms"] / d["delivered"] if d.get("delivered") else 0.0
            res[label] = d
        return res
