"""The MAVLink mission protocol, vehicle side, as PX4 implements it: pure (messages in, messages out).

Upload (a ground station writes the mission): MISSION_COUNT, then the vehicle drives the
transfer, asking for every item with MISSION_REQUEST_INT and asking again after
``retry_s`` (up to ``tries`` times: the link may lose either side), and ends it with a
MISSION_ACK: ACCEPTED once the last item is in and ``check(items)`` finds the mission
flyable, else the result ``check`` names (the new mission is then discarded and the old one
kept). An item whose command ``supported`` refuses ends the transfer at once with
MAV_MISSION_UNSUPPORTED. The last item sent again after the transfer ended (its ACK was lost:
the ground station repeats what it sent last) gets the same ACK again. Download:
MISSION_REQUEST_LIST gets MISSION_COUNT; each
MISSION_REQUEST_INT (or the older MISSION_REQUEST) gets its item, the ground station driving
and retrying. MISSION_CLEAR_ALL empties the mission; MISSION_SET_CURRENT picks the item to go
to. Only the mission type MISSION holds items: a geofence or rally list is empty, and an
upload of one is refused as unsupported. Items are kept as MISSION_ITEM_INT carries them
(latitude and longitude in 1e-7 deg); MISSION_ITEM's degrees are converted.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as M

MISSION = M.MAV_MISSION_TYPE_MISSION
FLOAT_FRAMES = {M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT}


@dataclass(frozen=True)
class MissionItem:
    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: int  # latitude, 1e-7 deg
    y: int  # longitude, 1e-7 deg
    z: float  # altitude, m (in the frame's reference)
    autocontinue: int = 1

    @staticmethod
    def from_fields(command: int, frame: int, params) -> MissionItem:
        """From a plan's (command, frame, seven params; None for NaN), degrees to 1e-7 deg."""
        p = [float("nan") if v is None else float(v) for v in params]
        return MissionItem(command, frame, tuple(p[:4]), round(p[4] * 1e7), round(p[5] * 1e7), p[6])

    @staticmethod
    def from_msg(msg) -> MissionItem:
        p = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        frame = FLOAT_FRAMES.get(msg.frame, msg.frame)  # the _INT frames mean the same here
        if msg.get_type() == "MISSION_ITEM":
            return MissionItem(msg.command, frame, p, round(msg.x * 1e7), round(msg.y * 1e7), float(msg.z),
                               msg.autocontinue)
        return MissionItem(msg.command, frame, p, int(msg.x), int(msg.y), float(msg.z), msg.autocontinue)

    def plan_params(self) -> list[float]:
        """The seven params of a .plan item (latitude, longitude in degrees)."""
        return [*self.params, self.x * 1e-7, self.y * 1e-7, self.z]

    def to_msg(self, target: tuple[int, int], seq: int, current: bool, as_int: bool = True):
        if as_int:
            return M.MAVLink_mission_item_int_message(*target, seq, self.frame, self.command, int(current),
                                                      self.autocontinue, *self.params, self.x, self.y,
                                                      self.z, MISSION)
        return M.MAVLink_mission_item_message(*target, seq, self.frame, self.command, int(current),
                                              self.autocontinue, *self.params, self.x * 1e-7,
                                              self.y * 1e-7, self.z, MISSION)


class MissionServer:
    """One vehicle's mission store and its transfers. ``handle(msg, now)`` and ``service(now)``
    return the messages to send; ``changed`` is set when a new mission was accepted or cleared.
    ``check(items) -> (MAV_MISSION_RESULT, reason)``; ``supported(command) -> bool``."""

    def __init__(self, check, supported, retry_s: float = 0.5, tries: int = 10):
        self.items: list[MissionItem] = []
        self.current = 0
        self.changed = False
        self._check, self._supported = check, supported
        self.retry_s, self.tries = retry_s, tries
        self._up = None  # upload under way: [peer (sys, comp), count, items, next request time, tries left]
        self._done = None  # (peer, last seq, result) of the last upload ended: its ACK, if asked again
        self.counters = {"uploads": 0, "downloads": 0, "refused": 0, "timeouts": 0, "re_requests": 0,
                         "re_acks": 0}
        self.said: list[str] = []  # STATUSTEXTs for the owner to send

    def handle(self, msg, now: float) -> list:
        t = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if t == "MISSION_COUNT":
            self._done = None
            if mtype != MISSION:
                return [self._ack(peer, M.MAV_MISSION_UNSUPPORTED, mtype)]
            if msg.count == 0:
                self._accept([])
                return [self._ack(peer, M.MAV_MISSION_ACCEPTED)]
            self._up = [peer, msg.count, [], now + self.retry_s, self.tries]
            return [self._request(peer, 0)]
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM") and mtype == MISSION:
            if self._up is not None:
                return self._item(msg, peer, now)
            if self._done is not None and self._done[:2] == (peer, msg.seq):
                self.counters["re_acks"] += 1
                return [self._ack(peer, self._done[2])]
        if t == "MISSION_REQUEST_LIST":
            n = len(self.items) if mtype == MISSION else 0
            return [M.MAVLink_mission_count_message(*peer, n, mtype)]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mtype != MISSION or not 0 <= msg.seq < len(self.items):
                return [self._ack(peer, M.MAV_MISSION_INVALID_SEQUENCE, mtype)]
            if msg.seq == len(self.items) - 1:
                self.counters["downloads"] += 1
            return [self.items[msg.seq].to_msg(peer, msg.seq, msg.seq == self.current,
                                               as_int=t == "MISSION_REQUEST_INT")]
        if t == "MISSION_CLEAR_ALL":
            if mtype == MISSION:
                self._accept([])
            return [self._ack(peer, M.MAV_MISSION_ACCEPTED, mtype)]
        if t == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < len(self.items):
                self.current = msg.seq
            return [self.current_msg()]
        return []

    def _item(self, msg, peer, now: float) -> list:
        up_peer, count, got, _, _ = self._up
        if peer != up_peer:
            return []
        if msg.seq != len(got):  # a repeat, or ahead of a lost one: ask for what is missing
            return [self._request(peer, len(got))]
        item = MissionItem.from_msg(msg)
        if not self._supported(item.command):
            self._up = None
            self._done = (peer, msg.seq, M.MAV_MISSION_UNSUPPORTED)
            self.counters["refused"] += 1
            cmds = M.enums["MAV_CMD"]
            name = cmds[item.command].name if item.command in cmds else f"command {item.command}"
            self.said.append(f"Mission item {msg.seq}: {name} not supported")
            return [self._ack(peer, M.MAV_MISSION_UNSUPPORTED)]
        got.append(item)
        if len(got) < count:
            self._up[3], self._up[4] = now + self.retry_s, self.tries
            return [self._request(peer, len(got))]
        self._up = None
        result, reason = self._check(got)
        self._done = (peer, msg.seq, result)
        if result != M.MAV_MISSION_ACCEPTED:
            self.counters["refused"] += 1
            self.said.append(f"Mission refused: {reason}")
            return [self._ack(peer, result)]
        self._accept(got)
        self.said.append(f"Mission accepted: {len(got)} items")
        return [self._ack(peer, M.MAV_MISSION_ACCEPTED)]

    def service(self, now: float) -> list:
        """Ask again for the item an upload waits for; give the upload up after ``tries``."""
        if self._up is None or now < self._up[3]:
            return []
        peer, _, got, _, left = self._up
        if left <= 1:
            self._up = None
            self.counters["timeouts"] += 1
            self.said.append(f"Mission upload timed out waiting for item {len(got)}")
            return [self._ack(peer, M.MAV_MISSION_OPERATION_CANCELLED)]
        self._up[3], self._up[4] = now + self.retry_s, left - 1
        self.counters["re_requests"] += 1
        return [self._request(peer, len(got))]

    def current_msg(self):
        return M.MAVLink_mission_current_message(self.current, len(self.items))

    def _accept(self, items) -> None:
        self.items, self.current, self.changed = list(items), 0, True
        if items:
            self.counters["uploads"] += 1

    @staticmethod
    def _request(peer, seq: int):
        return M.MAVLink_mission_request_int_message(*peer, seq, MISSION)

    @staticmethod
    def _ack(peer, result: int, mtype: int = MISSION):
        return M.MAVLink_mission_ack_message(*peer, result, mtype)
