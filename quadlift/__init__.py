"""quadlift: cooperative cable-suspended payload transport, MAVLink SITL and ground station."""

__version__ = "0.1.0"
