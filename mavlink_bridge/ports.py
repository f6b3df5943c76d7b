"""The UDP ports of a fleet on one host: PX4 SITL's plan, without its collision past ten.

PX4 SITL instance i (0-based) sends its API/offboard link to 14540 + i (from 14580 + i) and
its GCS link to 14550 (from 18570 + i), so the eleventh instance's API port is the GCS port.
Here vehicle i sends its API link to ``api_port(base, i)``: base + i for the first ten, as
PX4 does (tools that connect to 14540 + i find them), and base + i + 1 from the eleventh on,
so base + 10 (14550 under PX4's bases) stays the GCS's. Every other port is PX4's. With at
most ``MAX_VEHICLES`` vehicles no range reaches the next under the default bases: API ports
14540..14572 (14550 skipped), vehicles' API sides 14580..14611, GCS sides 18570..18601.
Custom bases are checked for clashes where they are given (``quadlift sitl``, ``quadlift fly``).
"""

#: the most vehicles a mission may have (``vehicles.count``): 32 fit the port plan above, and
#: MAVLink system ids 1..32 stay clear of the ground station's (255)
MAX_VEHICLES = 32
#: vehicles before the skipped port
_PX4_BLOCK = 10


def api_port(base: int, i: int) -> int:
    """The ground side's port for vehicle ``i``'s (0-based) API link."""
    return base + i + (1 if i >= _PX4_BLOCK else 0)
