"""``quadlift telemetry``: print the payload state the simulator publishes over Zenoh."""

import math
import signal
import sys
import time

from quadlift.cli import CliError


def register(sub) -> None:
    p = sub.add_parser(
        "telemetry", help="print the live payload stream (Zenoh) of a running `quadlift sitl`",
        description="Subscribe to quadlift/<fleet>/payload/state (quadlift.mavlink_bridge.payload_wire, "
        "version 1) and print one line per sample shown: sim time, position, velocity, "
        "attitude (roll, pitch, yaw) and cable tensions. Ctrl-C stops.")
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447",
                   help="endpoint of the simulator's payload publisher (default tcp/127.0.0.1:7447)")
    p.add_argument("--fleet", default="paper", help="fleet name in the key (default: paper)")
    p.add_argument("--hz", type=float, default=5.0, help="lines per wall second at most (default 5)")
    p.add_argument("--count", type=int, default=0, help="stop after this many lines (0 = never)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="give up (exit 3) if no sample arrives for this many seconds (default 10)")
    p.set_defaults(func=cmd_telemetry)


def cmd_telemetry(args) -> int:
    if not (math.isfinite(args.hz) and args.hz > 0):
        raise CliError(f"--hz: got {args.hz}; must be a positive number")
    if args.count < 0:
        raise CliError(f"--count: got {args.count}; must be >= 0")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise CliError(f"--timeout: got {args.timeout}; must be a positive number")
    import select

    from quadlift.gcs.payload_sub import PayloadSubscriber
    from quadlift.geometry import quat_to_euler

    try:
        sub = PayloadSubscriber(args.fleet, args.zenoh)
    except Exception as e:  # noqa: BLE001  zenoh raises its own error types
        raise CliError(f"cannot open a Zenoh session to {args.zenoh}: {e}") from None
    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    print(f"# {sub.key} via {args.zenoh}: t (s) | position (m) | velocity (m/s) | roll pitch yaw (deg)"
          f" | tensions (N)", flush=True)
    shown, next_line, last_rx = 0, 0.0, time.monotonic()
    try:
        while not stop["now"] and (args.count == 0 or shown < args.count):
            select.select([sub.fileno()], [], [], 0.2)
            samples, _ = sub.take()
            now = time.monotonic()
            if samples:
                last_rx = now
            elif now - last_rx > args.timeout:
                print(f"quadlift telemetry: no sample on {sub.key} for {args.timeout:g} s", file=sys.stderr)
                return 3
            if not samples or now < next_line:
                continue
            s = samples[-1]
            e = [math.degrees(a) for a in quat_to_euler(s.quaternion)]
            print(f"{s.t:9.3f} | {_v(s.position)} | {_v(s.velocity)} | {_v(e, 1)} | {_v(s.tensions, 1)}",
                  flush=True)
            shown += 1
            next_line = now + 1.0 / args.hz
    finally:
        sub.close()
    bad = {k: v for k, v in sub.counters.items() if k != "samples"}
    if bad:
        print(f"# dropped: {bad}", file=sys.stderr)
    return 0


def _v(values, digits: int = 3) -> str:
    return " ".join(f"{float(c):8.{digits}f}" for c in values)
