"""The station's log rows on Zenoh for viewers (mavlink_bridge.station_wire), on the payload
subscriber's session: a viewer that reaches the simulator's endpoint reaches these too."""

from quadlift.mavlink_bridge import station_wire


class RowPublisher:
    def __init__(self, session, fleet: str):
        import zenoh  # heavy: only with a session

        self.key = station_wire.row_key(fleet)
        # DROP: a slow or absent viewer never holds the station back
        self.pub = session.declare_publisher(self.key, congestion_control=zenoh.CongestionControl.DROP,
                                             reliability=zenoh.Reliability.BEST_EFFORT)

    def put(self, row: dict, phase, active) -> None:
        self.pub.put(station_wire.encode_row(row, phase, active))

    def close(self) -> None:
        try:
            self.pub.undeclare()
        except Exception:  # noqa: BLE001  closing a broken session must not hide the run's result
            pass
