"""``--view`` and ``--record`` on the flying commands: a ``quadlift view`` process beside the
flight (``fly``, ``gcs``, ``sitl``) at idle priority, so a slow viewer never slows the flight; ``run``
feeds its view in process instead (quadlift.commands.run)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from quadlift.cli import CliError
from quadlift.commands.view import INSTALL_HINT, add_output_flags, check_ports


def add_view_flags(p) -> None:
    p.add_argument("--view", action="store_true",
                   help="watch the flight live in Rerun's viewer (docs/VIEW.md; needs quadlift[view])")
    add_output_flags(p)


def wants_view(args) -> bool:
    return bool(args.view or args.record or args.web)


def check_view(args) -> None:
    """Refuse up front, before anything flies, what the view could not do."""
    check_ports(args)
    if not wants_view(args):
        return
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise CliError(f"--view/--record need the Rerun viewer: {INSTALL_HINT}") from None
    if args.record:
        rec = Path(args.record)
        if not rec.parent.is_dir():
            raise CliError(f"--record {args.record}: no folder {rec.parent}")


def mission_args(args, m, flag: str | None = None) -> list:
    """The arguments that make another quadlift command resolve the same mission as ``m``
    (the mission file positional, or after ``flag``)."""
    where = [] if not args.mission else [args.mission] if flag is None else [flag, args.mission]
    return where + [
        "--seed", str(m.wind.seed), "--mass-error", repr(m.nominal.mass_error)] + [
        a for s in args.sets for a in ("--set", s)]


def start_viewer(args, mission_args: list, fleet: str, zenoh: str, mavlink_port: int, log_path: Path):
    """The ``quadlift view`` process for this flight, or None if none was asked for. Its
    console goes to ``log_path``: the flight's own first line stays its status."""
    if not wants_view(args):
        return None
    cmd = [sys.executable, "-m", "quadlift.cli", "view", *mission_args, "--fleet", fleet, "--zenoh", zenoh,
           "--mavlink", str(mavlink_port), "--viewer-port", str(args.viewer_port),
           "--web-port", str(args.web_port)]
    cmd += ["--record", str(args.record)] if args.record else []
    cmd += ["--web"] if args.web else []
    cmd += [] if (args.view or args.web) else ["--no-window"]
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, preexec_fn=_idle_priority)
    _await_subscribed(proc, log_path)
    where = " (web viewer: see " + str(log_path) + ")" if args.web else ""
    print(f"view: process {proc.pid}{where}" + (f", recording {args.record}" if args.record else ""),
          file=sys.stderr)
    return proc


def _idle_priority() -> None:
    """The view (and the viewer window it opens) runs only on CPU time the flight leaves:
    SCHED_IDLE, so a woken flight process preempts it at once (Linux; elsewhere nice 19)."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        os.nice(19)


def _await_subscribed(proc, log_path: Path, timeout_s: float = 60.0) -> None:
    """Until the view has subscribed (its first line), so that it records the flight from its
    first row; a view that cannot start stops the flight before it flies."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        # (a viewer window the view started writes its own log lines here too)
        if any(line.startswith("viewing") for line in log_path.read_text().splitlines()):
            return
        if proc.poll() is not None:
            raise CliError(f"the view could not start (exit {proc.returncode}): "
                           f"{log_path.read_text().strip()[-1000:]}")
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    raise CliError(f"the view did not start within {timeout_s:g} s; see {log_path}")


def stop_viewer(proc, log_path: Path) -> None:
    """End the view process (it flushes its recording on SIGTERM); say if it failed."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(20.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    if code not in (0, -signal.SIGTERM):
        tail = log_path.read_text()[-1000:] if log_path.is_file() else ""
        print(f"view: the viewer process exited with {code}; see {log_path}:\n{tail}", file=sys.stderr)
