"""``sitl_rtf``: real-time factor of the SITL fleet, free-running, all telemetry at default rates.

Signature matches ``quadlift.bench`` benchmarks (``fn(args) -> dict``); register it there with
``benchmark("sitl_rtf")(sitl_rtf)``. Runs the real :class:`FleetProcess` (UDP sockets on
loopback, every stream at its default rate on both links of every vehicle, the Zenoh payload
publisher on, .tlogs off) for ``args.sitl_seconds`` sim seconds (default 20), ``args.repeat``
times (default 3), and reports the median sim-seconds per wall-second.
"""

import time


def sitl_rtf(args=None) -> dict:
    import quadlift.mavlink_bridge  # noqa: F401
    from quadlift.sim.sitl.fleet_process import FleetProcess, SitlConfig

    from quadlift.mission import load_mission

    seconds = float(getattr(args, "sitl_seconds", 20.0))
    repeat = min(int(getattr(args, "repeat", 3) or 3), 5)
    mission = load_mission(getattr(args, "sitl_mission", None))
    rtfs = []
    for k in range(repeat + 1):  # first run warms the numba cache and imports
        cfg = SitlConfig(gcs_port=31550, gcs_local_base=31650, api_remote_base=31750,
                         api_local_base=31850, speedup=0.0, duration_s=seconds if k else 1.0,
                         zenoh_endpoint=f"tcp/127.0.0.1:{31447 + k}", status_s=0.0)
        p = FleetProcess(mission, cfg)
        t0 = time.perf_counter()
        p.run()
        wall = time.perf_counter() - t0
        if k:
            rtfs.append(p.t / wall)
    from quadlift.bench import summarize

    return {**summarize("sitl_rtf", rtfs), "sitl_rtf_sim_s": seconds, "sitl_rtf_vehicles": mission.n}


if __name__ == "__main__":
    print(sitl_rtf())
