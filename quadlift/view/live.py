"""A running flight's rows, from what a ground station can read, for ``quadlift view``.

With a ground station flying (``quadlift gcs``, ``quadlift fly``), its Zenoh rows
(mavlink_bridge.station_wire) carry everything it measured and commanded. Without one
(``quadlift sitl`` alone), a row is made from the simulator's payload stream and the vehicles'
MAVLink telemetry on the GCS port (LOCAL_POSITION_NED, ATTITUDE_QUATERNION), where
QGroundControl would listen. The view runs in its own process, and every queue here is
bounded and drops its oldest entries, so a slow viewer never slows the flight.
"""

import select
import time
from collections import Counter

import numpy as np

from quadlift.gcs.fleet_link import VehicleState, update_state
from quadlift.gcs.payload_sub import PayloadSubscriber
from quadlift.mavlink_bridge import station_wire
from quadlift.mavlink_bridge.inbox import Inbox
from quadlift.mavlink_bridge.link import UdpLink
from quadlift.view.feed import Feed

#: sim seconds between rows made without a station (the flight log's 50 Hz)
FLEET_ROW_S = 0.02
#: wall seconds without a station row after which rows are made from the fleet's streams
STATION_SILENT_S = 1.0
#: rows queued at most; beyond, the oldest go (a viewer behind the flight skips, never blocks)
QUEUE = 256


class StationRows:
    """The station's rows on an open Zenoh session, queued by its callback thread."""

    def __init__(self, session, fleet: str):
        self.key = station_wire.row_key(fleet)
        self.counters: Counter = Counter()
        self._inbox = Inbox(maxlen=QUEUE)
        self.sub = session.declare_subscriber(self.key, self._on_sample)

    def _on_sample(self, sample) -> None:
        got = station_wire.decode_row(bytes(sample.payload))
        if got is None:
            self.counters["bad_record"] += 1
            return
        self.counters["rows"] += 1
        self._inbox.put(got)

    def fileno(self) -> int:
        return self._inbox.fileno()

    def take(self) -> list:
        return self._inbox.take()[0]

    def close(self) -> None:
        try:
            self.sub.undeclare()
        except Exception:  # noqa: BLE001  a broken session must not hide the view's end
            pass
        self._inbox.close()


class VehicleTelemetry:
    """Every vehicle's GCS link, heard on one UDP port (receive only: it sends nothing)."""

    def __init__(self, n: int, bind: str, port: int):
        self.link = UdpLink(bind, port, "127.0.0.1", 0, 255, 190, name=f"view:{port}", follow_peer=False)
        self.vehicles = [VehicleState(i + 1) for i in range(n)]
        self.counters: Counter = Counter()

    def fileno(self) -> int:
        return self.link.fileno()

    def poll(self) -> None:
        for msg in self.link.receive(256):
            sysid = msg.get_srcSystem()
            if not 1 <= sysid <= len(self.vehicles) or msg.get_srcComponent() != 1:
                self.counters["other_system"] += 1
                continue
            update_state(self.vehicles[sysid - 1], msg, self.counters)

    def close(self) -> None:
        self.link.close()


def fleet_row(sample, vehicles: list, n: int) -> dict:
    """A row of what the streams tell without a station: no reference, ghosts or gains."""
    nan3 = np.full(3, np.nan)
    return {
        "t": sample.t, "payload_pos": sample.position, "payload_quat": sample.quaternion,
        "payload_ref": nan3, "tension": sample.tensions,
        "quad_pos": np.array([v.pos for v in vehicles]) if vehicles else np.full((n, 3), np.nan),
        "quad_quat": np.array([v.q for v in vehicles]) if vehicles else np.full((n, 4), np.nan),
        "desired_dir": np.full((n, 3), np.nan), "gains_payload": np.full((2, 3), np.nan),
    }


class LiveView:
    """Feeds a Scene from a running flight until ``stop`` is set; ``frames`` counts them."""

    def __init__(self, scene, fleet: str, endpoint: str, mavlink_port: int | None, bind: str = "127.0.0.1"):
        self.scene = scene
        self.n = scene.n
        self.payload = PayloadSubscriber(fleet, endpoint)
        self.rows = StationRows(self.payload.session, fleet)
        try:
            self.telemetry = VehicleTelemetry(self.n, bind, mavlink_port) if mavlink_port else None
        except OSError as e:
            self.close()
            raise OSError(e.errno, f"cannot listen for vehicle telemetry on {bind}:{mavlink_port} "
                                   f"({e.strerror}): is QGroundControl there? give --mavlink PORT, or 0 "
                                   f"for none") from None
        self.stop = False
        self.feed = Feed(scene)
        self._station_t: list[float] = []
        self._station_wall = None
        self._last_t = -np.inf

    def run(self, timeout_s: float = 0.0) -> str:
        """Show rows until stopped; ``timeout_s`` > 0: end when nothing came for that long.
        Returns why it ended."""
        fds = [self.rows.fileno(), self.payload.fileno()]
        fds += [self.telemetry.fileno()] if self.telemetry else []
        heard = time.monotonic()
        said = None
        while not self.stop:
            try:
                select.select(fds, [], [], 0.2)
            except InterruptedError:
                continue
            now = time.monotonic()
            if self.telemetry is not None:
                self.telemetry.poll()
            rows = self.rows.take()
            samples, _ = self.payload.take()
            if rows:
                if self._station_wall is None:
                    self._leave_payload_stream()
                heard = self._station_wall = now
                for row, phase in rows:
                    self._station_t.append(float(row["t"]))
                    self._add(row, phase, row["active"], "ground station rows (Zenoh)")
            elif samples:
                heard = now
                if self._station_wall is None or now - self._station_wall > STATION_SILENT_S:
                    s = samples[-1]
                    if s.t - self._last_t >= FLEET_ROW_S - 1e-9:
                        self._add(fleet_row(s, self.telemetry.vehicles if self.telemetry else [], self.n),
                                  None, None, "simulator stream + vehicle MAVLink (no ground station)")
            self.feed.send_due(now)
            silent = now - heard
            if silent > 2.0 and said != int(silent):
                said = int(silent)
                self.scene.say(f"nothing heard for {said} s")
            if timeout_s > 0 and silent > timeout_s:
                return f"nothing heard for {timeout_s:g} s"
        return "stopped"

    @property
    def frames(self) -> int:
        return self.feed.frames

    def flush(self) -> None:
        self.feed.flush()

    def missed_rows(self) -> int:
        """Station rows that never arrived between the first and the last that did (Zenoh drops
        what a viewer that fell behind cannot take: the flight is never held back for it): gaps
        in their times, in their own period (the smallest step between two)."""
        t = np.unique(np.round(self._station_t, 6))
        if t.size < 3:
            return 0
        step = np.diff(t)
        return int(np.round(step / step.min()).sum() - step.size)

    def _leave_payload_stream(self) -> None:
        """The station's rows hold the payload: stop taking the simulator's stream, which a
        lockstep simulator sends reliably (a subscriber that fell behind would hold it back)."""
        try:
            self.payload.sub.undeclare()
        except Exception:  # noqa: BLE001  already gone: nothing to leave
            pass

    def _add(self, row, phase, active, link) -> None:
        self._last_t = float(row["t"])
        self.feed.add(row, phase, active, link)

    def close(self) -> None:
        for part in (getattr(self, "telemetry", None), self.rows, self.payload):
            if part is not None:
                part.close()
