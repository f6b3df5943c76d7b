"""Zenoh publisher of the payload state (peer mode, no router; see mavlink_bridge.payload_wire).

The SITL side *listens* on ``endpoint`` (default ``tcp/127.0.0.1:7447``) with multicast
scouting off; a subscriber opens a peer session that *connects* to it. To span hosts,
give a non-loopback endpoint or run a zenohd router and connect both sides to it.
"""

from mavlink_bridge import payload_wire


class PayloadPublisher:
    def __init__(self, fleet: str, endpoint: str = "tcp/127.0.0.1:7447"):
        import zenoh  # heavy: only when publishing

        self.key = payload_wire.payload_key(fleet)
        self.session = zenoh.open(zenoh.Config.from_json5(payload_wire.peer_config(listen=[endpoint])))
        # express: no batching, each sample leaves at once (lockstep waits for it every tick)
        self.pub = self.session.declare_publisher(self.key, express=True)
        self.clock_pub = None
        self.fleet = fleet
        self.seq = 0
        self.released = 0  # records put on the wire (after any link impairment)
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
            self.released += 1
        except Exception:  # noqa: BLE001  a transport hiccup must not stop the flight
            self.errors += 1

    def publish_clock(self, t_us: int, api_released) -> None:
        """The lockstep clock record (payload_wire.clock_key): the tick and what was released."""
        if self.clock_pub is None:
            self.clock_pub = self.session.declare_publisher(payload_wire.clock_key(self.fleet), express=True)
        try:
            self.clock_pub.put(payload_wire.encode_clock(t_us, self.released, api_released))
        except Exception:  # noqa: BLE001
            self.errors += 1

    def close(self) -> None:
        try:
            if self.clock_pub is not None:
                self.clock_pub.undeclare()
            self.pub.undeclare()
            self.session.close()
        except Exception:  # noqa: BLE001
            pass
