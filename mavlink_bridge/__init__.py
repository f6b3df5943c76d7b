"""Everything MAVLink: frame conversions, encode/decode, endpoints, tlogs. Used by both sides.

Importing this package selects MAVLink 2 for pymavlink (``MAVLINK20=1``) unless the
environment already chose; import it before anything that loads pymavlink.

Modules (one job each):

* :mod:`quadlift.mavlink_bridge.frames`  ENU/FLU <-> NED/FRD for positions, velocities, quaternions,
  Euler angles and body rates; geodetic positions from a local origin.
* :mod:`quadlift.mavlink_bridge.px4`     PX4 identity: custom_mode layout, modes, capabilities, UIDs.
* :mod:`quadlift.mavlink_bridge.params`  a typed parameter table with PX4-style bytewise encoding.
* :mod:`quadlift.mavlink_bridge.link`    a non-blocking UDP endpoint with a robust per-datagram parser.
* :mod:`quadlift.mavlink_bridge.hotcodec`  MAVLink 2 pack/parse of the per-tick messages without pymavlink's
  per-frame machinery (byte-identical; everything else goes through pymavlink).
* :mod:`quadlift.mavlink_bridge.tlog`    .tlog writer (8-byte big-endian unix microseconds + raw frame).
* :mod:`quadlift.mavlink_bridge.payload_wire`  the versioned binary payload-state record sent over Zenoh.
* :mod:`quadlift.mavlink_bridge.ports`   the UDP ports of a fleet on one host (PX4's, past ten too).
"""

import os

os.environ.setdefault("MAVLINK20", "1")
