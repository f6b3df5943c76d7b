"""The SITL fleet: one process, the plant, and N emulated PX4-style MAVLink vehicles.

* :mod:`sim.sitl.kernel`        compiled physics + per-vehicle onboard attitude loop
* :mod:`sim.sitl.vehicle`       one vehicle's firmware state machine (no sockets)
* :mod:`sim.sitl.telemetry`     builds the telemetry messages and schedules their rates
* :mod:`sim.sitl.clock`         real time / speedup / free-running / lockstep pacing
* :mod:`sim.sitl.fleet_process` the process: clock, plant stepping, UDP and Zenoh I/O
* :mod:`sim.sitl.payload_pub`   Zenoh publisher of the payload state

See docs/SITL.md.
"""
