"""The SITL fleet: one process, the plant, and N emulated PX4-style MAVLink vehicles.

* the compiled physics + onboard attitude loop is :func:`sim.fleet.fly`, shared with the in-process runner
* :mod:`sim.sitl.vehicle`       one vehicle's firmware state machine (no sockets)
* :mod:`sim.sitl.telemetry`     builds the telemetry messages and schedules their rates
* :mod:`sim.sitl.clock`         real time / speedup / free-running / lockstep pacing
* :mod:`sim.sitl.fleet_process` the process: clock, plant stepping, UDP and Zenoh I/O
* :mod:`sim.sitl.payload_pub`   Zenoh publisher of the payload state

See docs/SITL.md.
"""
