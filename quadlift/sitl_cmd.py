"""``quadlift sitl MISSION``: the plant plus N emulated PX4-style MAVLink vehicles (docs/SITL.md)."""

import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")


def register(sub) -> None:
    p = sub.add_parser(
        "sitl",
        help="run the SITL fleet: plant + N PX4-style MAVLink vehicles over UDP",
        description="Run the plant and emulate each quadrotor as a PX4-style MAVLink vehicle "
        "(system id i+1). Vehicle i sends its GCS link to GCS_PORT from GCS_LOCAL_BASE+i and "
        "its API/offboard link to API_REMOTE_BASE+i from API_LOCAL_BASE+i (PX4 SITL "
        "convention). The payload state goes out over Zenoh. Stop with Ctrl-C or SIGTERM.",
    )
    p.add_argument("mission", nargs="?", default=None,
                   help="mission file (.toml); omitted: the paper's defaults")
    p.add_argument("--bind", default="127.0.0.1",
                   help="local address the vehicles' sockets bind to (default loopback; "
                   "0.0.0.0 listens on every interface)")
    p.add_argument("--remote-host", default="127.0.0.1",
                   help="host the vehicles send to until a peer talks to them")
    p.add_argument("--gcs-port", type=int, default=14550)
    p.add_argument("--gcs-local-base", type=int, default=18570)
    p.add_argument("--api-remote-base", type=int, default=14540)
    p.add_argument("--api-local-base", type=int, default=14580)
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=float, default=1.0,
                       help="sim seconds per wall second (default 1 = real time)")
    clock.add_argument("--free", action="store_true", help="free-running: as fast as possible")
    p.add_argument("--lockstep", action="store_true",
                   help="advance one ground tick only after every vehicle received a "
                   "SET_ATTITUDE_TARGET stamped with the last published sim time")
    p.add_argument("--start-on-offboard", action="store_true",
                   help="real time: sim time stands still at 0 until every vehicle is armed in "
                   "OFFBOARD (the take-over happens at the same sim time as in lockstep)")
    from quadlift.commands.link_flags import add_link_flags
    from quadlift.commands.run import add_overrides

    add_overrides(p)
    add_link_flags(p)
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many sim seconds (default: run until stopped)")
    p.add_argument("--log-dir", default="sitl_logs",
                   help="directory for vehicle<N>.tlog and sitl.log (default ./sitl_logs)")
    p.add_argument("--no-tlog", action="store_true", help="write no .tlog or log files")
    p.add_argument("--origin", default=None,
                   help="geodetic origin of the ENU frame: LAT,LON,ALT (deg, deg, m AMSL); "
                   "default: the mission's [origin] (PX4 SITL's 47.397742,8.545594,488)")
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447",
                   help="Zenoh endpoint the payload publisher listens on; 'off' disables it")
    p.add_argument("--fleet", default=None, help="fleet name in the Zenoh key (default: mission name)")
    p.add_argument("--payload-hz", type=float, default=None,
                   help="payload publish rate (default: every ground tick)")
    p.add_argument("--status", type=float, default=1.0,
                   help="status line period on stderr, wall seconds (0 = off)")
    from quadlift.commands.sign_flags import add_sign_key

    add_sign_key(p)
    from quadlift.commands.view_flags import add_view_flags

    add_view_flags(p)
    p.set_defaults(func=_cmd_sitl)


def _ports_ok(args, n, CliError):
    ports = {}
    for label, base, count in (("--gcs-local-base", args.gcs_local_base, n),
                               ("--api-local-base", args.api_local_base, n)):
        for i in range(count):
            port = base + i
            if not 1 <= port <= 65535:
                raise CliError(f"{label}: port {port} for vehicle {i + 1} is outside 1..65535")
            if port in ports:
                raise CliError(f"{label}: port {port} for vehicle {i + 1} is also used by {ports[port]}")
            ports[port] = f"{label} vehicle {i + 1}"
    for label, port in (("--gcs-port", args.gcs_port), ("--api-remote-base", args.api_remote_base)):
        if not 1 <= port <= 65535 - n:
            raise CliError(f"{label}: {port} must be in 1..{65535 - n}")
    clash = port_clash(n, args.gcs_port, args.gcs_local_base, args.api_remote_base, args.api_local_base)
    if clash:
        raise CliError(clash)


def port_clash(n: int, gcs_port: int, gcs_local_base: int, api_remote_base: int,
               api_local_base: int, others=()) -> str | None:
    """Why ``n`` vehicles cannot have these UDP ports on one host, or None. Vehicle i (0-based)
    binds gcs_local_base + i and api_local_base + i; its ground side listens on
    api_port(api_remote_base, i) (quadlift.mavlink_bridge.ports), a GCS on gcs_port: all must
    differ and lie in 1..65535, and differ from ``others`` ((label, port): the payload vehicle's)."""
    from quadlift.mavlink_bridge.ports import api_port

    owner = {}
    plan = [("--gcs-port", gcs_port, None), *((label, port, None) for label, port in others)] + [
        (label, port(i), i) for label, port in (
            ("--gcs-local-base", lambda i: gcs_local_base + i),
            ("--api-local-base", lambda i: api_local_base + i),
            ("--api-remote-base", lambda i: api_port(api_remote_base, i)))
        for i in range(n)]
    for label, port, i in plan:
        who = label if i is None else f"vehicle {i + 1}'s {label} port"
        if not 1 <= port <= 65535:
            return f"vehicles.count: {who} would be {port}, outside 1..65535"
        if port in owner:
            return (f"vehicles.count: {n} vehicles do not fit these ports: {who} = {port} is also "
                    f"{owner[port]}; move the bases apart (--api-remote-base, --api-local-base, "
                    f"--gcs-local-base, --gcs-port) or fly fewer vehicles")
        owner[port] = who
    return None


def origin_of(flag: str | None, mission, CliError) -> tuple[float, float, float]:
    """The geodetic origin: ``--origin LAT,LON,ALT`` if given, else the mission's [origin]."""
    import math

    if flag is None:
        return mission.origin.as_tuple()
    try:
        origin = tuple(float(v) for v in flag.split(","))
        if (len(origin) != 3 or not (-90 <= origin[0] <= 90 and -180 <= origin[1] <= 180)
                or not math.isfinite(origin[2])):
            raise ValueError
    except ValueError:
        raise CliError(f"--origin: got {flag!r}; must be LAT,LON,ALT with "
                       "-90 <= LAT <= 90, -180 <= LON <= 180, ALT finite") from None
    return origin


def _cmd_sitl(args) -> int:
    """Validate, then run. Usage errors print ``error: ...`` and return 2 here, so that the
    exit status is right also under ``python -m quadlift.cli`` (where ``quadlift.cli.CliError``
    and ``__main__.CliError`` are different classes)."""
    import sys

    from quadlift.cli import CliError

    try:
        return _run(args, CliError)
    except CliError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _run(args, CliError) -> int:
    import math

    from quadlift.commands.link_flags import apply_link_flags
    from quadlift.commands.run import mission_for

    mission = mission_for(args.mission, args.mass_error, args.seed, args.sets)
    mission = apply_link_flags(mission, args, CliError)
    if args.speedup is not None and not (math.isfinite(args.speedup) and args.speedup > 0):
        raise CliError(f"--speedup: got {args.speedup}; must be a positive number (or use --free)")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration: got {args.duration}; must be a positive number of seconds")
    if args.payload_hz is not None and not (math.isfinite(args.payload_hz) and args.payload_hz > 0):
        raise CliError(f"--payload-hz: got {args.payload_hz}; must be positive")
    if not (math.isfinite(args.status) and args.status >= 0):
        raise CliError(f"--status: got {args.status}; must be >= 0 wall seconds (0 = off)")
    origin = origin_of(args.origin, mission, CliError)
    _ports_ok(args, mission.n, CliError)
    from quadlift.commands.sign_flags import sign_passphrase

    passphrase = sign_passphrase(args, CliError)
    from quadlift.commands.view_flags import check_view, mission_args, start_viewer, stop_viewer

    check_view(args)
    if args.zenoh == "off" and (args.view or args.record or args.web):
        raise CliError("--view/--record: the view reads the payload over Zenoh; not with --zenoh off")

    from quadlift.sim.sitl.fleet_process import (
        FleetProcess,
        SitlConfig,
        install_signal_handlers,
        setup_logging,
    )

    log_dir = None if args.no_tlog else args.log_dir
    if log_dir:
        from quadlift.cli import output_dir

        output_dir("--log-dir", Path(log_dir))
    cfg = SitlConfig(
        bind=args.bind, remote_host=args.remote_host, gcs_port=args.gcs_port,
        gcs_local_base=args.gcs_local_base, api_remote_base=args.api_remote_base,
        api_local_base=args.api_local_base, speedup=0.0 if args.free else args.speedup,
        lockstep=args.lockstep, start_on_offboard=args.start_on_offboard, log_dir=log_dir, origin=origin,
        zenoh_endpoint=None if args.zenoh == "off" else args.zenoh, fleet=args.fleet,
        payload_hz=args.payload_hz, duration_s=args.duration, status_s=args.status,
        sign_passphrase=passphrase,
    )
    log = setup_logging(log_dir)
    try:
        proc = FleetProcess(mission, cfg, log)
    except OSError as e:
        raise CliError(f"cannot open the vehicles' UDP sockets on {args.bind}: {e.strerror}") from None
    install_signal_handlers(proc)

    def ready(p):
        clock = "lockstep" if cfg.lockstep else ("free-running" if cfg.speedup <= 0
                                                 else f"speedup {cfg.speedup:g}")
        print(f"quadlift sitl: ready: {p.n} vehicles, sysid 1..{p.n}, {clock}; GCS link "
              f"{cfg.gcs_local_base}+i -> {cfg.remote_host}:{cfg.gcs_port}, API link "
              f"{cfg.api_local_base}+i -> {cfg.api_remote_base}+i; payload on Zenoh "
              f"{p.zpub.key if p.zpub else 'off'}; link {link_note(mission.link)}; MAVLink "
              f"{'signed' if passphrase else 'unsigned'}; pid {os.getpid()}",
              flush=True)
        if cfg.zenoh_endpoint:
            viewer.append(start_viewer(args, mission_args(args, mission, "--mission"),
                                       cfg.fleet or mission.name,
                                       cfg.zenoh_endpoint, cfg.gcs_port, view_log))

    viewer, view_log = [], Path(log_dir or os.devnull) / ("view.out" if log_dir else "")
    try:
        return proc.run(ready_cb=ready)
    finally:
        for v in viewer:
            stop_viewer(v, view_log)


def link_note(link) -> str:
    """One phrase for the start line: what the simulator does to the links."""
    if not link.active:
        return "perfect"
    parts = []
    from quadlift.mission import CHANNELS

    for name in CHANNELS:
        c = link.channel(name)
        if c.active:
            parts.append(f"{name} loss {c.loss:g} delay {c.delay_ms:g}+-{c.jitter_ms:g} ms "
                         f"dup {c.duplicate:g} reorder {c.reorder:g}")
    parts += [f"outage {o.start_s:g}+{o.duration_s:g} s" for o in link.outages]
    return f"impaired (seed {link.seed}): {'; '.join(parts)}"


def main(argv=None) -> int:
    """``python -m quadlift.sitl_cmd MISSION ...``: the sitl command alone (used by tests)."""
    import argparse
    import sys

    from quadlift.cli import CliError
    from quadlift.mission import MissionError

    parser = argparse.ArgumentParser(prog="quadlift")
    sub = parser.add_subparsers(dest="command")
    register(sub)
    args = parser.parse_args(["sitl", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except (MissionError, CliError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
