"""``quadlift fly MISSION``: the simulator and the ground station as two processes, one command.

Starts ``quadlift sitl`` (the plant and the MAVLink vehicles), waits until it is ready,
starts ``quadlift gcs`` against it, shows the station's progress, stops the simulator
when the station is done, and merges what only the simulator knows (rotor saturation,
slack at physics resolution, bad-frame counts) into DIR/summary.json under ``sim``.
DIR gets summary.json, flight.npz, gcs.tlog, vehicle<i>.tlog, sitl.log, sitl_summary.json
and both processes' console output (sitl.out, gcs.out).
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from quadlift.cli import CliError, output_dir
from quadlift.commands.gcs import EXIT_DIVERGED, add_await_mission, check_await, status_line
from quadlift.commands.link_flags import FLAGS, add_link_flags, apply_link_flags
from quadlift.commands.run import add_controller, add_overrides, format_flight, mission_for
from quadlift.commands.sign_flags import add_sign_key, sign_passphrase
from quadlift.commands.view_flags import (
    add_view_flags,
    check_view,
    mission_args,
    start_viewer,
    stop_viewer,
)
from quadlift.mavlink_bridge.signing import KEY_ENV, fresh_passphrase
from quadlift.overrides import toml_literal

SITL_READY = "quadlift sitl: ready"


def register(sub) -> None:
    p = sub.add_parser(
        "fly", help="fly a mission through the protocol boundary: `sitl` and `gcs` as two processes",
        description="Start `quadlift sitl` and `quadlift gcs` as separate processes, fly the "
        "mission, print the summary and the Table 1 row. Ctrl-C stops both cleanly (logs are "
        "flushed). The first line after the flight is its status. Exit status: the ground "
        "station's (0 completed, 1 non-finite, 3 lost, 5 diverged: the [safety] envelope was "
        "left or the simulator saw a crash, 130 interrupted), 2 for bad input, 4 if the "
        "simulator failed.")
    p.add_argument("mission", nargs="?", help="mission TOML file (default: the paper's scenario)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true",
                       help="the plant advances a tick only when the station's commands for it "
                            "arrived: deterministic, as fast as both processes go")
    clock.add_argument("--speedup", type=float, default=1.0,
                       help="sim seconds per wall second (default 1 = real time)")
    add_controller(p)
    add_overrides(p)
    add_link_flags(p)
    p.add_argument("--no-predict", action="store_true",
                   help="the station flies on the states as received (no carrying forward over the delay)")
    p.add_argument("--out", default=None, help="output folder (default runs/<mission>-fly)")
    p.add_argument("--port-offset", type=int, default=0,
                   help="add this to every port (14550, 18570, 14540, 14580, Zenoh 7447), "
                        "to run several fleets side by side")
    p.add_argument("--no-pin", action="store_true",
                   help="do not give each process a CPU of its own (default: pinned when there are >= 2)")
    add_await_mission(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_view_flags(p)
    sign = p.add_mutually_exclusive_group()
    sign.add_argument("--sign", action="store_true",
                      help="MAVLink 2 signing on every link with a fresh random key, given to both "
                           f"processes in the environment ({KEY_ENV})")
    add_sign_key(sign)
    p.set_defaults(func=cmd_fly)


def ports(offset: int) -> dict:
    return {"gcs": 14550 + offset, "gcs_local": 18570 + offset, "api": 14540 + offset,
            "vehicle": 14580 + offset, "payload": 18620 + offset, "zenoh": f"tcp/127.0.0.1:{7447 + offset}"}


def _py(*args) -> list:
    return [sys.executable, "-m", *args]


def cmd_fly(args) -> int:
    m = mission_for(args.mission, args.mass_error, args.seed, args.sets, args.controller)
    m = apply_link_flags(m, args, CliError)
    if not args.lockstep and not (math.isfinite(args.speedup) and args.speedup > 0):
        raise CliError(f"--speedup: got {args.speedup}; must be a positive number")
    if not 0 <= args.port_offset <= 40000:
        raise CliError(f"--port-offset: got {args.port_offset}; must be in 0..40000")
    passphrase = fresh_passphrase() if args.sign else sign_passphrase(args, CliError)
    check_await(args.await_mission, m)
    check_view(args)
    kind = m.controller.kind
    out = output_dir("--out", Path(args.out or f"runs/{m.name}-fly"))
    for stale in ("summary.json", "sitl_summary.json"):
        (out / stale).unlink(missing_ok=True)
    pt = ports(args.port_offset)
    from quadlift.sitl_cmd import port_clash

    clash = port_clash(m.vehicle_count, pt["gcs"], pt["gcs_local"], pt["api"], pt["vehicle"],
                       [("the payload vehicle's port", pt["payload"])])
    if clash:
        raise CliError(clash)
    common = mission_args(args, m)
    sitl_cmd = _py("quadlift.sitl_cmd", *common, "--log-dir", str(out), "--status", "0",
                   "--gcs-port", str(pt["gcs"]), "--gcs-local-base", str(pt["gcs_local"]),
                   "--api-remote-base", str(pt["api"]), "--api-local-base", str(pt["vehicle"]),
                   "--zenoh", pt["zenoh"])
    # real time: the simulator's clock starts when the station has the fleet, so every clock
    # mode takes over at sim time 0 and flies the same mission timeline
    sitl_cmd += ["--lockstep"] if args.lockstep else ["--speedup", repr(args.speedup), "--start-on-offboard"]
    sitl_cmd += _link_args(args)
    sitl_cmd += ["--set", f"controller.kind={toml_literal(kind)}"]  # its onboard attitude loop
    gcs_cmd = _py("quadlift.cli", "gcs", *common, "--controller", kind, "--out", str(out),
                  "--api-base", str(pt["api"]), "--vehicle-base", str(pt["vehicle"]),
                  "--zenoh", pt["zenoh"], "--gcs-port", str(pt["gcs"]), "--payload-port", str(pt["payload"]),
                  "--await-mission", repr(args.await_mission))
    gcs_cmd += ["--lockstep"] if args.lockstep else ["--speedup", repr(args.speedup)]
    gcs_cmd += ["--no-predict"] if args.no_predict else []
    gcs_cmd += ["--quiet"] if args.quiet else []
    clock = "lockstep" if args.lockstep else f"speedup {args.speedup:g}"
    signed = "" if passphrase is None else ", signed MAVLink"
    print(f"quadlift fly: {m.name}, controller {kind}, {clock}, seed {m.wind.seed}, mass error "
          f"{m.nominal.mass_error:+.0%}{signed} -> {out}/", file=sys.stderr)

    cpus = [] if args.no_pin else _cpus()
    stopping = {"signal": None}
    procs: list[subprocess.Popen] = []

    def on_signal(signum, _frame):
        stopping["signal"] = signum
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    env = dict(os.environ, MAVLINK20="1")
    if passphrase is not None:  # to both processes, never on their command lines
        env[KEY_ENV] = passphrase
    t0 = time.perf_counter()
    try:
        with open(out / "sitl.out", "w") as sitl_out, open(out / "gcs.out", "w") as gcs_out:
            sitl = subprocess.Popen(sitl_cmd, stdout=subprocess.PIPE, stderr=sitl_out, text=True,
                                    env=env)
            procs.append(sitl)
            _pin(sitl, cpus, 0)
            if not _wait_ready(sitl, sitl_out, stopping):
                if sitl.poll() is None:  # alive but never ready (timeout or a signal)
                    sitl.terminate()
                code = _wait(sitl, 15.0)
                if stopping["signal"]:
                    return 130
                print(f"quadlift fly: the simulator exited ({code}) before it was ready; see "
                      f"{out / 'sitl.out'}:\n{(out / 'sitl.out').read_text()[-2000:]}", file=sys.stderr)
                return 4
            _pin_helper_threads(sitl, cpus, 1)
            drain = threading.Thread(target=_drain, args=(sitl.stdout, sitl_out), daemon=True)
            drain.start()
            viewer = start_viewer(args, mission_args(args, m, "--mission"), m.name, pt["zenoh"], 0,
                                  out / "view.out")
            procs += [viewer] if viewer is not None else []
            gcs = subprocess.Popen(gcs_cmd, stdout=gcs_out, stderr=None, env=env)
            procs.append(gcs)
            _pin(gcs, cpus, 1)
            code = _wait(gcs)
            stop_viewer(viewer, out / "view.out")
            if sitl.poll() is None:
                sitl.send_signal(signal.SIGTERM)
            sitl_code = _wait(sitl, 15.0)
            drain.join(5.0)  # its last lines, before the file closes
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.perf_counter() - t0
    summary = _merge(out, wall)
    if summary is None:
        print(f"quadlift fly: the ground station wrote no summary (exit {code}); see {out / 'gcs.out'}",
              file=sys.stderr)
        return code or 4
    print(status_line(summary))
    if (report := format_flight(summary)) is not None:
        print(report)
    print(f"quadlift fly: {wall:.1f} s wall for both processes; files in {out}/")
    if sitl_code not in (0, None) and code == 0:
        print(f"quadlift fly: the simulator exited with {sitl_code}; see {out / 'sitl.out'}", file=sys.stderr)
        return 4
    if code == 0 and summary["status"] == "diverged":
        return EXIT_DIVERGED
    return code


def _link_args(args) -> list:
    """The --link-* flags, handed on to the simulator as given."""
    out = []
    for key, flag, *_ in FLAGS:
        if (v := getattr(args, f"link_{key}")) is not None:
            out += [flag, repr(v)]
    if args.link_seed is not None:
        out += ["--link-seed", str(args.link_seed)]
    for o in args.link_outage:
        out += ["--link-outage", o]
    return out


def _cpus() -> list[int]:
    """The CPUs this process may use, if there are two or more to give the children."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return []
    return cpus if len(cpus) >= 2 else []


def _pin(p, cpus: list[int], k: int) -> None:
    """Give a child a CPU of its own (its threads, started later, inherit it).

    In lockstep the two processes wake each other every tick; left to the scheduler, the
    woken one is often put on the waker's CPU and preempts it in the middle of its burst
    of datagrams. Measured on this 2-core machine: 1.24 ms per tick unpinned, 0.98 pinned.
    """
    if cpus:
        try:
            os.sched_setaffinity(p.pid, {cpus[k % len(cpus)]})
        except OSError:  # the child already exited, or the platform refuses: run unpinned
            pass


def _pin_helper_threads(p, cpus: list[int], k: int) -> None:
    """Move every thread of a ready child but its main one (Zenoh's I/O runtime) to CPU k.

    A Zenoh put wakes the session's I/O thread; on the publisher's own CPU that thread
    preempted the main thread for the whole TCP send. On the ground station's CPU, idle
    while it waits for the tick, the send runs beside the simulator's telemetry. Measured:
    put 100 -> 47 us, mean lockstep tick 1.09 -> 0.86 ms. (The station's own Zenoh threads
    on the simulator's CPU were measured too: worse, 1.26 ms.)
    """
    if not cpus:
        return
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{p.pid}/task") if int(t) != p.pid]
    except OSError:  # exited, or no /proc
        return
    for tid in tids:
        try:
            os.sched_setaffinity(tid, {cpus[k % len(cpus)]})
        except OSError:  # the thread ended meanwhile
            pass


def _wait_ready(sitl, sitl_out, stopping, timeout: float = 120.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not stopping["signal"]:
        line = sitl.stdout.readline()
        if not line:
            return False
        sitl_out.write(line)
        if SITL_READY in line:
            sitl_out.flush()
            return True
    return False


def _drain(pipe, sink) -> None:
    """Keep copying the simulator's stdout (Zenoh logs there) so its pipe never fills."""
    for line in pipe:
        sink.write(line)


def _wait(p, timeout: float | None = None) -> int:
    """Wait for a child, riding out the EINTR of our own signal handler."""
    end = None if timeout is None else time.monotonic() + timeout
    while True:
        try:
            return p.wait(None if end is None else max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            return p.wait()


def _merge(out: Path, wall: float) -> dict | None:
    """summary.json of the station, with the simulator's own account under ``sim``."""
    path = out / "summary.json"
    if not path.exists():
        return None
    s = json.loads(path.read_text())
    sim_path = out / "sitl_summary.json"
    if sim_path.exists():
        sim = json.loads(sim_path.read_text())
        s["sim"] = sim
        s["saturation_s"] = sim["saturation_s"]
        s["finite"] = bool(s["finite"] and sim["finite"])
        crashes = [c for c in sim.get("crashes", []) if not c.get("released")]  # (a vehicle let go)
        if crashes and s.get("status") == "completed":
            c = crashes[0]
            s["status"] = "diverged"
            how = (f"hit the ground at {c['speed_m_s']:.2f} m/s" if c.get("speed_m_s") is not None
                   else f"crash (z = {c['z_m']:.2f} m)")
            s["reason"] = f"the simulator saw {c['body']} {how} at t = {c['t_s']:.2f} s"
    s["fly_wall_s"] = wall
    path.write_text(json.dumps(s, indent=2) + "\n")
    return s
