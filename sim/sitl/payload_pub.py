"""Zenoh publisher of the payload state (peer mode, no router; see mavlink_bridge.payload_wire).

The SITL side *listens* on ``endpoint`` (default ``tcp/127.0.0.1:7447``) with multicast
scouting off; a subscriber opens a peer session that *connects* to it. To span hosts,
give a non-loopback endpoint or run a zenohd router and connect both sides to it.
"""

from quadlift.mavlink_bridge import payload_wire


class PayloadPublisher:
    def __init__(self, fleet: str, endpoint: str = "tcp/127.0.0.1:7447", lockstep: bool = False):
        import zenoh  # heavy: only when publishing

        self.key = payload_wire.payload_key(fleet)
        self.session = zenoh.open(zenoh.Config.from_json5(payload_wire.peer_config(listen=[endpoint])))
        # express: no batching, each sample leaves at once (lockstep waits for it every tick).
        # Zenoh drops samples when its queue is full (congestion control DROP, the default):
        # right in real time (the newest sample is what counts), wrong in lockstep, where a
        # sample dropped on a loaded machine made an impaired flight differ from its repeat
        cc = zenoh.CongestionControl.BLOCK if lockstep else zenoh.CongestionControl.DROP
        self.pub = self.session.declare_publisher(self.key, express=True, congestion_control=cc,
                                                  reliability=zenoh.Reliability.RELIABLE)
        self.seq = 0
        self.errors = 0

    def record(self, t_us, position, velocity, quaternion, rate, tensions) -> bytes:
        """The next sample's record (numbered), to put now or after a link impairment."""
        data = payload_wire.encode(self.seq, t_us, position, velocity, quaternion, rate, tensions)
        self.seq += 1
        return data

    def publish(self, t_us, position, velocity, quaternion, rate, tensions) -> None:
        self.put(self.record(t_us, position, velocity, quaternion, rate, tensions))

    def put(self, data: bytes) -> None:
        try:
            self.pub.put(data)
        except Exception:  # noqa: BLE001  a transport hiccup must not stop the flight
            self.errors += 1

    def publish_clock(self, t_us: int) -> None:
        """The lockstep clock record (payload_wire), after the records released by ``t_us``."""
        try:
            self.pub.put(payload_wire.encode_clock(t_us))
        except Exception:  # noqa: BLE001
            self.errors += 1

    def close(self) -> None:
        try:
            self.pub.undeclare()
            self.session.close()
        except Exception:  # noqa: BLE001
            pass
