"""Rows to a Scene in batches (a batch of rows costs about what one row does), and the
in-process run's view (``quadlift run --view``): the rows as the flight log records them."""

import time

from quadlift.view import sinks
from quadlift.view.scene import Scene

#: wall seconds between batches sent to the viewer
SEND_EVERY_S = 0.1


class Feed:
    """Rows to a Scene in batches, one every SEND_EVERY_S wall seconds at most."""

    def __init__(self, scene):
        self.scene = scene
        self.frames = 0
        self._batch: list = []
        self._next_send = 0.0

    def add(self, row, phase, active=None, link=None) -> None:
        self._batch.append((row, phase, active, link))

    def send_due(self, now: float) -> None:
        if self._batch and now >= self._next_send:
            self.flush()
            self._next_send = now + SEND_EVERY_S

    def flush(self) -> None:
        self.scene.frames(self._batch)
        self.frames += len(self._batch)
        self._batch = []


class InProcessView:
    """``on_row`` is run_mission's hook; ``close`` sends the rest and flushes the recording."""

    def __init__(self, mission, out: sinks.Output):
        from quadlift.sim.wind import gusts_for

        self.rec = sinks.open_stream(out, f"{mission.name} (quadlift run)")
        self.scene = Scene(self.rec, mission, gusts_for(mission) if mission.wind.enabled else None)
        self.scene.static()
        self.feed = Feed(self.scene)

    def on_row(self, row: dict, phase) -> None:
        self.feed.add(row, phase)
        self.feed.send_due(time.monotonic())

    def close(self) -> None:
        self.feed.flush()
        sinks.close_stream(self.rec)
