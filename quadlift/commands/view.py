"""``quadlift view``: the formation in 3-D, live or replayed, in Rerun's viewer (docs/VIEW.md)."""

import math
import signal
import sys
import time
from pathlib import Path

from quadlift.cli import CliError
from quadlift.commands.run import add_overrides, mission_for

INSTALL_HINT = "python -m pip install 'quadlift[view]'"
#: rows sent per batch in a replay (columns of up to this many frames per entity)
REPLAY_BATCH = 1000


def add_output_flags(p) -> None:
    """Where a view goes; ``view`` takes them, and ``run``/``fly``/``gcs``/``sitl`` pass them on."""
    p.add_argument("--record", default=None, metavar="FILE.rrd",
                   help="also write the view to this Rerun recording (open it with `quadlift view FILE.rrd`)")
    p.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer on loopback (prints its address) instead of a window")
    p.add_argument("--viewer-port", type=int, default=9876,
                   help="the viewer's gRPC port (default 9876, Rerun's: a viewer open there is reused)")
    p.add_argument("--web-port", type=int, default=9090, help="the web viewer's HTTP port (default 9090)")


def register(sub) -> None:
    p = sub.add_parser(
        "view", help="a 3-D view of the formation: live from a running flight, or a finished one",
        description="Without SOURCE: join a running flight over Zenoh (the ground station's rows; "
        "without a station, the simulator's payload stream and the vehicles' MAVLink on --mavlink) "
        "and draw it live. SOURCE a run folder (flight.npz, summary.json): replay it, with the "
        "viewer's own seek and speed. SOURCE an .rrd file: open it. Needs rerun-sdk "
        f"({INSTALL_HINT}); nothing beyond loopback, no account.")
    p.add_argument("source", nargs="?", help="a run folder or an .rrd recording (default: live)")
    p.add_argument("--mission", default=None,
                   help="live: the mission flown (payload, cables, reference, gusts; default the paper's)")
    add_overrides(p)
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447",
                   help="live: the simulator's Zenoh endpoint (default tcp/127.0.0.1:7447)")
    p.add_argument("--fleet", default=None,
                   help="live: fleet name in the Zenoh keys (default: the mission's name)")
    p.add_argument("--mavlink", type=int, default=14550, metavar="PORT",
                   help="live, without a ground station: the UDP port the vehicles' GCS links send to "
                        "(default 14550; 0: none)")
    p.add_argument("--no-window", action="store_true",
                   help="open no viewer (with --record: only write the file)")
    p.add_argument("--until-silent", type=float, default=0.0, metavar="S",
                   help="live: end when nothing was heard for S seconds (default 0: until Ctrl-C)")
    add_output_flags(p)
    p.set_defaults(func=cmd_view)


def _rerun():
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise CliError(f"quadlift view needs the Rerun viewer: {INSTALL_HINT}") from None


def check_ports(args) -> None:
    for flag, port in (("--viewer-port", args.viewer_port), ("--web-port", args.web_port)):
        if not 1 <= port <= 65535:
            raise CliError(f"{flag}: got {port}; must be a port, 1..65535")


def output_for(args, window: bool):
    from quadlift.view.sinks import Output

    check_ports(args)
    if not (window or args.web or args.record):
        raise CliError("nothing to show or record: give a window, --web or --record FILE")
    return Output(window=window and not args.web, web=args.web, record=args.record,
                  port=args.viewer_port, web_port=args.web_port)


def cmd_view(args) -> int:
    if not (math.isfinite(args.until_silent) and args.until_silent >= 0):
        raise CliError(f"--until-silent: got {args.until_silent}; must be >= 0 seconds (0: until Ctrl-C)")
    _rerun()
    from quadlift.view import sinks

    window = not args.no_window
    if args.source and Path(args.source).suffix == ".rrd":
        return _open_rrd(Path(args.source), args)
    out = output_for(args, window)
    try:
        if args.source:
            return _replay(Path(args.source), out)
        return _live(args, out)
    except sinks.ViewerError as e:
        raise CliError(str(e)) from None


def _open_rrd(path: Path, args) -> int:
    import subprocess

    if not path.is_file():
        raise CliError(f"{path}: no such recording")
    cmd = ["rerun", str(path), "--port", str(args.viewer_port)]
    if args.web:
        cmd += ["--web-viewer", "--web-viewer-port", str(args.web_port)]
    return subprocess.call(cmd)


def _replay(folder: Path, out) -> int:
    from quadlift.sim.wind import gusts_for
    from quadlift.view import replay, sinks
    from quadlift.view.scene import Scene

    try:
        mission, arrays, summary = replay.load_flight(folder)
    except replay.ReplayError as e:
        raise CliError(str(e)) from None
    rec = sinks.open_stream(out, f"{mission.name}: {folder}")
    scene = Scene(rec, mission, gusts_for(mission) if mission.wind.enabled else None)
    scene.static()
    batch = [(row, phase, None, None) for row, phase in replay.rows(arrays, summary)]
    for k in range(0, len(batch), REPLAY_BATCH):
        scene.frames(batch[k:k + REPLAY_BATCH])
    frames = len(batch)
    sinks.close_stream(rec)
    status = summary.get("status", "?")
    print(f"replayed {frames} frames of {folder} ({mission.name}, status {status})"
          + (f"; wrote {out.record}" if out.record else "")
          + (f"; web viewer at {sinks.web_url(out)}" if out.web else ""))
    if out.web:
        _wait_for_ctrl_c()
    return 0


def _live(args, out) -> int:
    from quadlift.sim.wind import gusts_for
    from quadlift.view import sinks
    from quadlift.view.live import LiveView
    from quadlift.view.scene import Scene

    if args.mavlink and not 1 <= args.mavlink <= 65535:
        raise CliError(f"--mavlink: got {args.mavlink}; must be a port, 1..65535, or 0 for none")
    mission = mission_for(args.mission, args.mass_error, args.seed, args.sets)
    fleet = args.fleet or mission.name
    rec = sinks.open_stream(out, f"{mission.name} (live)")
    scene = Scene(rec, mission, gusts_for(mission, 3600.0) if mission.wind.enabled else None)
    scene.static()
    try:
        view = LiveView(scene, fleet, args.zenoh, args.mavlink or None)
    except OSError as e:
        sinks.close_stream(rec)
        raise CliError(str(e.strerror or e)) from None
    except Exception as e:  # noqa: BLE001  zenoh raises its own error types
        sinks.close_stream(rec)
        raise CliError(f"cannot open a Zenoh session to {args.zenoh}: {e}") from None

    def stop(*_):
        view.stop = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"viewing fleet {fleet!r} via {args.zenoh}"
          + (f", vehicles on UDP {args.mavlink}" if args.mavlink else "")
          + (f"; web viewer at {sinks.web_url(out)}" if out.web else "")
          + (f"; recording to {out.record}" if out.record else ""), flush=True)
    try:
        why = view.run(args.until_silent)
    finally:
        view.flush()
        view.close()
        sinks.close_stream(rec)
    print(f"view ended ({why}): {view.frames} frames, {view.missed_rows()} station rows missed; "
          f"{time.process_time():.1f} s CPU", file=sys.stderr)
    return 0


def _wait_for_ctrl_c() -> None:
    print("Ctrl-C ends the web viewer", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
