"""``quadlift gcs MISSION``: the ground station over MAVLink and Zenoh (docs/GCS.md)."""

import json
import math
import signal
import sys
from pathlib import Path

from quadlift.cli import CliError, output_dir
from quadlift.commands.run import add_controller, add_overrides, format_flight, mission_for
from quadlift.commands.sign_flags import add_sign_key, sign_passphrase
from quadlift.commands.view_flags import add_view_flags, check_view, mission_args, start_viewer, stop_viewer

#: exit statuses besides 0 (completed) and 2 (bad input)
EXIT_NONFINITE, EXIT_LOST, EXIT_DIVERGED, EXIT_INTERRUPTED = 1, 3, 5, 130


def exit_status(status: str, finite: bool) -> int:
    """The exit status of a flight that ended with ``status``."""
    if status == "stopped":
        return EXIT_INTERRUPTED
    if status == "diverged":
        return EXIT_DIVERGED
    if status != "completed":
        return EXIT_LOST
    return 0 if finite else EXIT_NONFINITE


def status_line(s: dict) -> str:
    """The first line printed after a flight: how it ended, and why when it failed."""
    status = s.get("status", "?")
    if status == "completed" and not s.get("finite", True):
        status = "non-finite"
    reason = s.get("reason")
    return f"status: {status}" + (f": {reason}" if reason else "")


def add_link_options(p) -> None:
    """Ports and endpoints shared by ``gcs`` and ``fly`` (PX4 SITL defaults)."""
    p.add_argument("--bind", default="127.0.0.1",
                   help="local address of the vehicle links (default loopback)")
    p.add_argument("--api-base", type=int, default=14540,
                   help="vehicle i's API/offboard link arrives on API_BASE+i (default 14540; "
                        "from the eleventh vehicle API_BASE+i+1, leaving 14550 to the GCS)")
    p.add_argument("--vehicle-host", default="127.0.0.1", help="where the vehicles are")
    p.add_argument("--vehicle-base", type=int, default=14580,
                   help="vehicle i's API link port on VEHICLE_HOST (default 14580+i); the "
                        "station answers wherever the vehicle's frames come from")
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447",
                   help="Zenoh endpoint of the simulator's payload publisher (peer mode, no router)")
    p.add_argument("--fleet", default=None, help="fleet name in the Zenoh key (default: mission name)")


def add_await_mission(p) -> None:
    """``--await-mission``, on ``gcs`` and on ``fly`` (which hands it to its station)."""
    p.add_argument("--await-mission", type=float, default=0.0, metavar="SECONDS",
                   help="wait on the ground up to SECONDS for a mission uploaded to the payload vehicle "
                        "(system 100 on the GCS port; QGroundControl, MAVProxy, MAVSDK) and started, and "
                        "fly that instead of the file's route (needs a mission that starts on the "
                        "ground; docs/QGC.md; default 0: off)")


def add_payload_vehicle_options(p) -> None:
    """The payload as a MAVLink system (gcs.payload_vehicle): its ports, id, and the wait."""
    p.add_argument("--gcs-host", default="127.0.0.1",
                   help="where the payload vehicle sends until a ground station talks to it (default "
                        "loopback; with --bind 0.0.0.0, QGroundControl on another host)")
    p.add_argument("--gcs-port", type=int, default=14550,
                   help="where the payload vehicle sends its MAVLink: QGroundControl's port (default 14550)")
    p.add_argument("--payload-port", type=int, default=18620,
                   help="the payload vehicle's own UDP port (default 18620, past the vehicles' 18570+i)")
    p.add_argument("--payload-sysid", type=int, default=100,
                   help="the payload vehicle's MAVLink system id (default 100)")
    add_await_mission(p)


def check_payload_vehicle(args, m) -> None:
    """The payload vehicle's flags, before anything starts."""
    if not m.vehicle_count < args.payload_sysid <= 254 or args.payload_sysid == 245:
        raise CliError(f"--payload-sysid: got {args.payload_sysid}; must be in {m.vehicle_count + 1}..254 "
                       f"(1..{m.vehicle_count} are the vehicles', 245 the station's)")
    for name, port in (("--gcs-port", args.gcs_port), ("--payload-port", args.payload_port)):
        if not 1 <= port <= 65535:
            raise CliError(f"{name}: got {port}; must be in 1..65535")
    check_await(args.await_mission, m)


def check_await(seconds: float, m) -> None:
    if not (math.isfinite(seconds) and seconds >= 0):
        raise CliError(f"--await-mission: got {seconds}; must be >= 0 s")
    if seconds and not (m.initial.on_ground and m.operation.enabled):
        raise CliError(f"--await-mission: {m.source} does not start on the ground ([initial] on_ground "
                       "and an [operation]): an uploaded mission starts with a take-off")


def register(sub) -> None:
    p = sub.add_parser(
        "gcs", help="the ground station: fly a mission through MAVLink (vehicles) and Zenoh (payload)",
        description="Connect to every vehicle's API/offboard link, check identity and parameters, "
        "arm, enter OFFBOARD and fly the mission with the paper's ground-side loops on the "
        "received states. Writes summary.json, flight.npz and gcs.tlog. Exit status: 0 "
        "completed, 1 the payload state went non-finite, 2 bad input, 3 vehicles or payload "
        "lost / refused, 5 diverged (the mission's [safety] envelope was left; the fleet is "
        "commanded to Hold), 130 interrupted (files are still written).")
    p.add_argument("mission", nargs="?", help="mission TOML file (default: the paper's scenario)")
    add_controller(p)
    add_overrides(p)
    p.add_argument("--lockstep", action="store_true",
                   help="answer every tick of a `quadlift sitl --lockstep` simulator")
    p.add_argument("--out", default=None, help="output folder (default runs/<mission>-gcs)")
    p.add_argument("--log-hz", type=float, default=50.0, help="time-series log rate (default 50)")
    add_link_options(p)
    p.add_argument("--at-end", choices=("hold", "disarm"), default="hold",
                   help="after the mission: leave the fleet in Hold (default), or Hold then "
                        "force-disarm (the plant has no ground to land on)")
    p.add_argument("--connect-timeout", type=float, default=30.0,
                   help="seconds to wait for the vehicles and the payload stream (default 30)")
    p.add_argument("--stale", type=float, default=0.5,
                   help="wall seconds without data before the station commands Hold (default 0.5)")
    p.add_argument("--give-up", type=float, default=10.0,
                   help="wall seconds of stale data before the flight is abandoned (default 10)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="the simulator's sim seconds per wall second in real-time modes (default 1); "
                        "used to scale the measured round trip to sim time")
    p.add_argument("--no-predict", action="store_true",
                   help="fly on the states as received (no carrying forward over the link delay)")
    p.add_argument("--command-timeout", type=float, default=0.15,
                   help="seconds before an unanswered command or parameter read is sent again "
                        "(default 0.15: above a 50 ms round trip)")
    p.add_argument("--command-tries", type=int, default=25,
                   help="sends of a command before it counts as unanswered (default 25)")
    add_payload_vehicle_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_sign_key(p)
    add_view_flags(p)
    p.set_defaults(func=cmd_gcs)


def _positive(name: str, v: float) -> None:
    if not (math.isfinite(v) and v > 0):
        raise CliError(f"{name}: got {v}; must be a positive number")


def check_ports(base: int, n: int, name: str) -> None:
    if not 1 <= base <= 65535 - n:
        raise CliError(f"{name}: {base} must be in 1..{65535 - n} ({n} vehicles)")


def cmd_gcs(args) -> int:
    for name, v in (("--log-hz", args.log_hz), ("--connect-timeout", args.connect_timeout),
                    ("--stale", args.stale), ("--give-up", args.give_up), ("--speedup", args.speedup),
                    ("--command-timeout", args.command_timeout)):
        _positive(name, v)
    if args.command_tries < 1:
        raise CliError(f"--command-tries: got {args.command_tries}; must be >= 1")
    m = mission_for(args.mission, args.mass_error, args.seed, args.sets, args.controller)
    check_ports(args.api_base, m.vehicle_count, "--api-base")
    check_ports(args.vehicle_base, m.vehicle_count, "--vehicle-base")
    kind = m.controller.kind
    check_payload_vehicle(args, m)
    check_view(args)
    out = output_dir("--out", Path(args.out or f"runs/{m.name}-gcs"))

    from quadlift.gcs.station import GcsConfig, GcsError, GroundStation

    cfg = GcsConfig(bind=args.bind, local_base=args.api_base, vehicle_host=args.vehicle_host,
                    vehicle_base=args.vehicle_base, zenoh_endpoint=args.zenoh, fleet=args.fleet,
                    lockstep=args.lockstep, out_dir=str(out), log_hz=args.log_hz, at_end=args.at_end,
                    connect_timeout_s=args.connect_timeout, stale_s=args.stale,
                    give_up_s=args.give_up, progress=not args.quiet, speedup=args.speedup,
                    predict=not args.no_predict, command_timeout_s=args.command_timeout,
                    command_tries=args.command_tries, sign_passphrase=sign_passphrase(args, CliError),
                    gcs_host=args.gcs_host, gcs_port=args.gcs_port, payload_port=args.payload_port,
                    payload_sysid=args.payload_sysid,
                    await_mission_s=args.await_mission)
    print(f"quadlift gcs: {m.name} ({m.source}), controller {kind}, mass error "
          f"{m.nominal.mass_error:+.0%}, {'lockstep' if args.lockstep else 'real time'}", file=sys.stderr)
    try:
        st = GroundStation(m, kind, cfg)
    except GcsError as e:
        raise CliError(str(e)) from None

    def on_signal(_signum, _frame):
        st.stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    status = "failed"
    viewer = start_viewer(args, mission_args(args, m, "--mission"), args.fleet or m.name, args.zenoh, 0,
                          out / "view.out")
    try:
        st.connect()
        st.await_mission()
        st.engage()
        status = st.fly()
    except GcsError as e:
        print(f"gcs: {e}", file=sys.stderr)
        status = "lost"
        st.reason = str(e)
    finally:
        try:
            if st.fleet.vehicles[0].heartbeat is not None:
                st.finish(status)
            st.status = status
            summary = st.summary()
            (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
            st.flog.save(out / "flight.npz")
        finally:
            st.close()
            stop_viewer(viewer, out / "view.out")
    print(status_line(summary))
    print(format_flight(summary) or "quadlift gcs: no control tick was flown")
    print(f"wrote {out / 'summary.json'}, {out / 'flight.npz'} and {out / 'gcs.tlog'}")
    return exit_status(status, summary["finite"])
