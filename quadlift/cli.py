import os; os.environ.setdefault("MAVLINK20", "1")  # noqa: E702, I001  MAVLink 2 before pymavlink
# ruff: noqa: E402   (the line above must run before any import that may load pymavlink)

__doc__ = """The ``quadlift`` command line.

Subcommands are registered from :data:`COMMANDS`, a table of ``"module:function"``
entries. Each function has the signature ``register(subparsers) -> None``: it adds one
subcommand with ``subparsers.add_parser(...)`` and sets the handler with
``parser.set_defaults(func=handler)``, where ``handler(args) -> int`` returns the exit
status. Rules for command modules:

* ``register`` must be cheap and must not import optional or heavy dependencies
  (zenoh, pymavlink, matplotlib, the numba kernels): import them inside the handler,
  so that ``quadlift check`` works and starts fast on any install;
* a handler raises :class:`~quadlift.mission.MissionError` (or :class:`CliError`) for
  bad input; :func:`main` prints ``error: <message>`` to stderr and returns 2;
* a handler validates all its input before it starts anything, the paths it will write
  included (:func:`output_file`, :func:`output_dir`).
"""

import argparse
import contextlib
import importlib
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from quadlift import __version__
from quadlift.mission import Mission, MissionError, load_mission


class CliError(Exception):
    """Bad command-line input found by a handler; main() prints it and returns 2."""


def output_file(flag: str, path: str) -> None:
    """Refuse a file the command would write at the end (``--json FILE``) before it starts:
    a missing folder found after a long computation would lose the computation."""
    p = Path(path)
    if p.is_dir():
        raise CliError(f"{flag}: {path} is a folder; give a file name")
    if not p.resolve().parent.is_dir():
        raise CliError(f"{flag}: directory of {path} does not exist")


def output_dir(flag: str, path: Path) -> Path:
    """Create the output folder ``path`` now, or refuse it as one line (it is a file, or its
    parent cannot be made): before anything is flown into it."""
    if path.exists() and not path.is_dir():
        raise CliError(f"{flag}: {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"{flag}: cannot create the folder {path} ({e.strerror})") from None
    return path


#: Registration table: ``"module:function"``, in the order shown by ``quadlift --help``.
COMMANDS: list[str] = [
    "quadlift.cli:register_check",
    "quadlift.sitl_cmd:register",            # quadlift sitl MISSION   the SITL fleet
    # Commands added by their owners (one module each, exposing register(subparsers)):
    "quadlift.commands.run:register",  # quadlift run, quadlift table1
    "quadlift.bench:register",  # quadlift bench          speed benchmarks
    "quadlift.commands.plot:register",  # quadlift plot DIR       figures 3-12
    "quadlift.commands.gcs:register",  # quadlift gcs MISSION    the ground station
    "quadlift.commands.fly:register",  # quadlift fly MISSION    sitl + gcs, one command
    "quadlift.commands.sweep:register",  # quadlift sweep CAMPAIGN  many flights; quadlift report DIR
    "quadlift.commands.telemetry:register",  # quadlift telemetry   the payload stream, live
    "quadlift.commands.view:register",  # quadlift view [DIR]     the formation in 3-D, live or replayed
    "quadlift.commands.health:register",  # quadlift health DIR...  slack, tension spread, cable angles
    "quadlift.commands.demand:register",  # quadlift demand MISSION what the gusts demand of the cables
    "quadlift.commands.plan:register",  # quadlift plan import|export   QGroundControl .plan files
    "quadlift.commands.generate:register",  # quadlift generate         a mission drawn at random
]


def _load_register(spec: str):
    module, _, func = spec.partition(":")
    return getattr(importlib.import_module(module), func or "register")


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="quadlift",
        description="Cooperative transport of a cable-suspended payload by quadrotors: "
        "mission files, simulation, ground station.",
    )
    parser.add_argument("--version", action="version", version=f"quadlift {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for spec in COMMANDS if commands is None else commands:
        _load_register(spec)(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadlift`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors (argparse exits 2)
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(func(args) or 0)
    except (MissionError, CliError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `quadlift ... | head`: the reader left; nothing more to say
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


# --------------------------------------------------------------------------------------
# quadlift check MISSION


def register_check(sub) -> None:
    p = sub.add_parser(
        "check",
        help="validate a mission file and print the resolved scenario",
        description="Validate a mission file and print the resolved scenario (every value, "
        "defaults filled in). Exit status 0 if valid, 2 if not.",
    )
    p.add_argument("mission", nargs="?", default=None,
                   help="mission file (.toml); omitted: the paper's defaults")
    p.add_argument("--json", action="store_true",
                   help="print the resolved scenario as JSON (file layout, degrees in *_deg)")
    p.set_defaults(func=_cmd_check)


def _cmd_check(args) -> int:
    m = load_mission(args.mission)
    if args.json:
        print(json.dumps(m.to_dict(), indent=2, allow_nan=True))
    else:
        print(format_mission(m))
    return 0


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:g}"
    if isinstance(v, list):
        if v and isinstance(v[0], list):
            return ", ".join(_fmt(x) for x in v) if v else "[]"
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    return str(v)


def format_mission(m: Mission) -> str:
    """The resolved mission as readable text grouped like the file's tables."""
    d = m.to_dict()
    lines = [f"mission {d['name']!s}  ({m.source})"]
    if d["description"]:
        lines.append(f"  {d['description']}")
    lines.append("")
    top = [(k, d[k]) for k in ("duration_s", "seed", "gravity_m_s2")]
    width = 24

    def block(title: str, items) -> None:
        lines.append(f"[{title}]")
        for k, v in items:
            lines.append(f"  {k:<{width}} {_fmt(v)}")
        lines.append("")

    block("top level", top)
    for key in ("vehicles", "payload", "cables", "formation", "initial", "reference", "origin"):
        block(key, d[key].items())
    lines.append(f"[[events]]  ({len(d['events'])})")
    for e in d["events"]:
        lines.append(f"  t = {_fmt(e['t_s'])} s: payload mass -> {_fmt(e['payload_mass_kg'])} kg,"
                     f" inertia -> {_fmt(e['payload_inertia_kgm2'])} kg m^2")
    lines.append("")
    block("wind", d["wind"].items())
    lines.append(f"[[windows]]  ({len(d['windows'])})")
    for w in d["windows"]:
        lines.append(f"  {w['name']:<{width}} {_fmt(w['t0_s'])} .. {_fmt(w['t1_s'])} s")
    lines.append("")
    block("nominal", d["nominal"].items())
    c = d["controller"]
    block("controller", [(k, v) for k, v in c.items() if not isinstance(v, dict)])
    for loop in ("payload", "formation", "attitude"):
        block(f"controller.{loop}", c[loop].items())
    block("rates", d["rates"].items())

    v = m.vehicle
    need = m.hover_thrust_need_n()
    m_p = m.payload.mass_kg
    hover_t = m_p * m.gravity_m_s2
    dirs = m.formation.desired_directions()
    vert = float(dirs[:, 2].sum())
    lines.append("[derived]")
    lines.append(f"  {'max thrust per vehicle':<{width}} {v.max_thrust_n:.1f} N "
                 f"(4 c_T w_max^2)")
    lines.append(f"  {'hover need per vehicle':<{width}} {need:.1f} N "
                 f"((m_Q + m_P/N) g, heaviest payload), thrust/weight {v.max_thrust_n / need:.2f}")
    lines.append(f"  {'hover rotor speed':<{width}} {v.rotor_speed_for_thrust(need):.0f} rad/s "
                 f"(max {v.rotor_speed_max_rad_s:g})")
    lines.append(f"  {'mean hover tension':<{width}} {hover_t / vert:.2f} N per cable "
                 f"(m_P g / sum of cos(phi) cos(theta), desired formation)")
    lines.append(f"  {'ticks':<{width}} attitude every {m.rates.attitude_steps}, ground every "
                 f"{m.rates.ground_steps} physics steps")
    return "\n".join(lines)


if __name__ == "__main__":
    # run the imported module's main: under ``python -m quadlift.cli`` this file is also
    # ``__main__``, whose CliError is not the one the command modules raise
    from quadlift.cli import main as _main

    raise SystemExit(_main())
