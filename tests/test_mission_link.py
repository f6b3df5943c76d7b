"""The payload vehicle's mission protocol over a lossy link (mavlink_bridge.mission_protocol):
a UDP relay between a pymavlink ground station and the payload vehicle drops 30 % of the
datagrams each way; the vehicle's re-requests and repeated ACK, and the ground station's
retries as QGroundControl and MAVSDK make them, carry every upload and download through."""

import random
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as M
from quadlift.gcs.payload_vehicle import PayloadVehicle
from quadlift.mavlink_bridge.gcs_link import GcsLink

from quadlift.mission import load_mission
from tests.sitl_proc import ROOT
from tests.test_payload_vehicle import item_msg, items

LOSS = 0.3
RETRY_S = 0.7  # the ground station's wait before it repeats (QGroundControl's is ~1.5 s)


class LossyRelay:
    """``front`` (where the ground station talks) <-> ``back`` (where the vehicle sends): every
    datagram dropped with probability ``loss`` (seeded), counted."""

    def __init__(self, front: int, back: int, client: int, loss: float, seed: int):
        self.front, self.back = (self._bind(p) for p in (front, back))
        self.client, self.vehicle = ("127.0.0.1", client), None
        self.rng, self.loss = random.Random(seed), loss
        self.dropped = self.passed = 0

    @staticmethod
    def _bind(port: int):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        s.setblocking(False)
        return s

    def pump(self) -> None:
        for src, dst in ((self.back, self.front), (self.front, self.back)):
            while True:
                try:
                    data, addr = src.recvfrom(65536)
                except BlockingIOError:
                    break
                if src is self.back:
                    self.vehicle, to = addr, self.client
                else:
                    to = self.vehicle
                if to is None or self.rng.random() < self.loss:
                    self.dropped += 1
                else:
                    self.passed += 1
                    dst.sendto(data, to)

    def close(self) -> None:
        self.front.close()
        self.back.close()


def upload(link, mission) -> tuple[int, int]:
    """As QGroundControl uploads: MISSION_COUNT again while no request comes, every request
    answered, and (as MAVSDK does) the last item again while its ACK does not come."""
    link.send(100, M.MAVLink_mission_count_message(100, 1, len(mission), 0))
    last, repeats, end = None, 0, time.monotonic() + 60.0
    while time.monotonic() < end:
        m = link.recv_match(("MISSION_REQUEST_INT", "MISSION_ACK"), 100, None, RETRY_S)
        if m is None:
            repeats += 1
            if last is None:
                link.send(100, M.MAVLink_mission_count_message(100, 1, len(mission), 0))
            else:
                link.send(100, item_msg(last, mission[last]))
            continue
        if m.get_type() == "MISSION_ACK":
            return m.type, repeats
        last = m.seq
        link.send(100, item_msg(m.seq, mission[m.seq]))
    raise AssertionError("upload not done in 60 s")


def download(link) -> list:
    """As QGroundControl downloads: the list, then each item, each asked again until it comes
    (60 s at most)."""
    count, end = None, time.monotonic() + 60.0
    while count is None:
        assert time.monotonic() < end, "no MISSION_COUNT in 60 s"
        link.send(100, M.MAVLink_mission_request_list_message(100, 1, 0))
        m = link.recv_match("MISSION_COUNT", 100, None, RETRY_S)
        count = m.count if m is not None else None
    got = []
    while len(got) < count:
        assert time.monotonic() < end, f"download not done in 60 s: {len(got)} of {count} items"
        seq = len(got)
        link.send(100, M.MAVLink_mission_request_int_message(100, 1, seq, 0))
        m = link.recv_match("MISSION_ITEM_INT", 100, lambda m, k=seq: m.seq == k, RETRY_S)
        if m is not None:
            got.append(m)
    link.send(100, M.MAVLink_mission_ack_message(100, 1, M.MAV_MISSION_ACCEPTED, 0))
    return got


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_uploads_and_downloads_survive_a_link_that_loses_30_percent_each_way(seed):
    base = 36700 + 10 * seed
    relay = LossyRelay(base, base + 1, base + 2, LOSS, seed)
    link = GcsLink(base + 2)
    pv = PayloadVehicle(load_mission(ROOT / "missions" / "lift.toml"), "127.0.0.1", base + 3, "127.0.0.1",
                        base + 1)
    link.peers[100] = ("127.0.0.1", base)  # (QGroundControl would learn it from a heartbeat)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            pv.serve(time.monotonic())
            relay.pump()
            time.sleep(0.002)

    worker = threading.Thread(target=serve, daemon=True)
    worker.start()
    mission = items()
    try:
        result, repeats = upload(link, mission)
        assert result == M.MAV_MISSION_ACCEPTED
        back = download(link)
    finally:
        stop.set()
        worker.join()
        pv.close()
        link.close()
        relay.close()
    sent = [(c, f, x, y, z) for c, f, _, x, y, z in mission]
    assert [(m.command, m.frame, m.x, m.y, m.z) for m in back] == sent
    assert len(pv.missions.items) == len(mission)
    c = pv.missions.counters
    assert c["uploads"] == 1 and c["timeouts"] == 0
    print(f"seed {seed}: {relay.dropped} of {relay.dropped + relay.passed} datagrams dropped; "
          f"vehicle re-requests {c['re_requests']}, repeated ACKs {c['re_acks']}; "
          f"ground station repeats {repeats}")
    assert relay.dropped > 0 and c["re_requests"] + repeats > 0, (relay.dropped, c, repeats)


def test_a_lost_final_ack_is_sent_again_for_the_last_item_repeated_and_only_for_it():
    """The pure protocol (no sockets): after the last item, its ACK lost, the ground station
    repeats that item: the same ACK again, the mission unchanged; any other item, nothing."""
    from quadlift.mavlink_bridge.mission_protocol import MissionServer

    server = MissionServer(lambda got: (M.MAV_MISSION_ACCEPTED, ""), lambda cmd: True)
    mission = items()

    def sent(msg):
        msg.pack(M.MAVLink(None, srcSystem=245, srcComponent=190))  # (sets the source ids)
        return server.handle(msg, 0.0)

    out = sent(M.MAVLink_mission_count_message(100, 1, len(mission), 0))
    for k, it in enumerate(mission):
        assert out[-1].get_type() == "MISSION_REQUEST_INT" and out[-1].seq == k
        out = sent(item_msg(k, it))
    assert out[-1].get_type() == "MISSION_ACK" and out[-1].type == M.MAV_MISSION_ACCEPTED
    again = sent(item_msg(len(mission) - 1, mission[-1]))
    assert [(m.get_type(), m.type) for m in again] == [("MISSION_ACK", M.MAV_MISSION_ACCEPTED)]
    assert sent(item_msg(2, mission[2])) == []
    assert len(server.items) == len(mission) and server.counters == {
        "uploads": 1, "downloads": 0, "refused": 0, "timeouts": 0, "re_requests": 0, "re_acks": 1}
