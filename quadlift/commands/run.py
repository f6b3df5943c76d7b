"""``quadlift run`` (one in-process flight) and ``quadlift table1`` (the paper's comparison)."""

import json
import math
import sys
from pathlib import Path

from quadlift.cli import CliError, output_dir, output_file


def add_overrides(p) -> None:
    """--mass-error and --seed, as every flying command takes them."""
    p.add_argument("--mass-error", type=float, default=None, metavar="E",
                   help="nominal-parameter error: nominal = true * (1 + E), e.g. +0.5 or -0.5 "
                        "(default: the mission's [nominal] mass_error)")
    p.add_argument("--seed", type=int, default=None, help="gust seed (default: the mission's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets",
                   help="set a mission key as if written in the file, e.g. wind.payload_force_n=12 "
                        "or events[0].t_s=50 (repeatable; docs/MISSION_FORMAT.md)")


def add_controller(p) -> None:
    """--controller, as every flying command takes it."""
    from quadlift.control.registry import HELP

    p.add_argument("--controller", default=None, metavar="NAME",
                   help=f"{HELP}; default: the mission's controller.kind")


def format_flight(s: dict) -> str | None:
    """The summary and its Table 1 row, or None if no control tick was flown."""
    return f"{format_summary(s)}\n{format_table1([s])}" if s["ticks"] else None


def mission_for(path, mass_error=None, seed=None, sets=(), controller=None):
    """The mission with command-line overrides applied: ``--set KEY=VALUE`` strings, then
    --seed, --mass-error and --controller (quadlift.overrides; validated like the file), its
    controller imported and checked (a user's class that cannot be flown is refused here)."""
    from quadlift.control.registry import ControllerError, controller_class
    from quadlift.mission import MissionError
    from quadlift.overrides import mission_with, parse_assignment

    over = dict(parse_assignment(s) for s in sets)
    if seed is not None:
        over["seed"] = seed
    if mass_error is not None:
        over["mass_error"] = mass_error
    if controller is not None:
        over["controller"] = controller
    m = mission_with(path, over)
    try:
        controller_class(m.controller.kind)
    except ControllerError as e:
        raise MissionError(f"{m.source}: controller.kind: {e}", source=m.source, key="controller.kind",
                           problem=str(e)) from None
    return m


def register(sub) -> None:
    p = sub.add_parser("run", help="fly a mission in process (no sockets) and write its summary")
    p.add_argument("mission", nargs="?", help="mission TOML file (default: the paper's scenario)")
    add_controller(p)
    add_overrides(p)
    p.add_argument("--out", default=None, help="output folder (default: runs/<mission>-<controller>)")
    p.add_argument("--log-hz", type=float, default=50.0, help="time-series log rate (default 50)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from quadlift.commands.view_flags import add_view_flags  # (it imports this module)

    add_view_flags(p)
    p.set_defaults(func=cmd_run)

    t = sub.add_parser("table1", help="run ASM, and SM and FL as the paper prints them, beside its Table 1",
                       description="Fly ASM (this project's) and the paper's SM and FL baselines as it "
                       "prints them (initial gains 0.1, constant; the raw start), and print their RMS "
                       "beside the paper's Table 1.")
    t.add_argument("mission", nargs="?", help="mission TOML file (default: the paper's scenario)")
    add_overrides(t)
    t.add_argument("--json", default=None, metavar="FILE", help="also write the table as JSON")
    t.add_argument("--jobs", type=int, default=2, help="parallel runs (default 2)")
    t.set_defaults(func=cmd_table1)


def cmd_run(args) -> int:
    if not (math.isfinite(args.log_hz) and args.log_hz > 0):
        raise CliError(f"--log-hz: got {args.log_hz}; must be a positive number")
    m = mission_for(args.mission, args.mass_error, args.seed, args.sets, args.controller)
    kind = m.controller.kind
    from quadlift.inprocess import InProcessError, run_mission

    try:
        InProcessError.check(m)
    except InProcessError as e:
        raise CliError(str(e)) from None
    from quadlift.commands.view_flags import check_view

    check_view(args)
    out = output_dir("--out", Path(args.out or f"runs/{m.name}-{kind}"))

    print(f"quadlift run: {m.name} ({m.source}), controller {kind}, mass error "
          f"{m.nominal.mass_error:+.0%}, gust seed {m.wind.seed}", file=sys.stderr)
    from quadlift.commands.gcs import exit_status, status_line

    view = _open_view(args, m)
    try:
        summary, log = run_mission(m, kind, log_hz=args.log_hz, progress=not args.quiet,
                                   on_row=None if view is None else view.on_row)
    finally:
        if view is not None:
            view.close()
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    log.save(out / "flight.npz")
    print(status_line(summary))
    print(format_summary(summary))
    print(f"wrote {out / 'summary.json'} and {out / 'flight.npz'}")
    return exit_status(summary["status"], summary["finite"])


def _open_view(args, m):
    """``--view``/``--record`` (checked by check_view): the flight's rows to Rerun as they are
    flown (in this process: the in-process run has no link for a viewer to read), or None."""
    from quadlift.commands.view_flags import wants_view

    if not wants_view(args):
        return None
    from quadlift.commands.view import output_for
    from quadlift.view.feed import InProcessView

    return InProcessView(m, output_for(args, window=args.view))


def format_summary(s: dict) -> str:
    lines = [f"{s['controller'].upper()}  {s['duration_s']:.1f} s simulated in {s['wall_s']:.2f} s "
             f"({s['realtime_factor']:.1f}x real time), finite: {s['finite']}"]
    for w in s["windows"]:
        r = w["rms_m"]
        if r["norm"] is None:
            lines.append(f"  {w['name']:>8} {w['t0']:g}-{w['t1']:g} s: not flown")
            continue
        lines.append(f"  {w['name']:>8} {w['t0']:g}-{w['t1']:g} s: RMS x {r['x']:.3f}  y {r['y']:.3f}"
                     f"  z {r['z']:.3f}  |e| {r['norm']:.3f} m")
    lines.append(f"  max |e| in windows {s['max_error_m']:.3f} m, slack events "
                 f"{s['slack_events']} ({s['slack_events_after_transient']} after the start-up), "
                 f"QP fallbacks {s['qp_fallbacks']}, rotor saturation "
                 + ("n/a" if s["saturation_s"] is None else f"{s['saturation_s']:.2f} s"))
    return "\n".join(lines)


#: The paper's baselines as it prints them (Table 1's SM and FL): its adaptive law's initial gains
#: 0.1, constant, and its raw start (no join onto the path). The project's own raised initial gains
#: and join (docs/DEVIATIONS.md, "Robust on missions it has never seen") are ASM's; flown by SM
#: they give a good constant-gain controller, not the paper's.
PAPER_BASELINE = ("controller.payload.q0=0.1", "controller.payload.k0=0.1", "controller.join_speed_m_s=0")


def _one(job):
    path, mass_error, seed, sets, kind = job
    from quadlift.inprocess import run_mission

    return run_mission(mission_for(path, mass_error, seed, sets), kind)[0]


def table1_rows(path, mass_error, seed, jobs: int = 2, sets=()) -> list[dict]:
    """Summaries of ASM and of the paper's SM and FL (``PAPER_BASELINE``, then ``sets``) on one
    mission (runs in parallel processes)."""
    from quadlift.control.registry import BUILTIN

    work = [(path, mass_error, seed, tuple(sets) if k == "asm" else PAPER_BASELINE + tuple(sets), k)
            for k in BUILTIN]
    if jobs <= 1:
        return [_one(w) for w in work]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_one, work))


def format_table1(rows: list[dict]) -> str:
    from quadlift.metrics import PAPER_TABLE1

    out = ["| controller | window | X (m) | Y (m) | Z (m) | magnitude (m) | paper magnitude (m) |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for s in rows:
        for w in s["windows"]:
            r = w["rms_m"]
            paper = PAPER_TABLE1.get(s["controller"], {}).get(w["name"])
            ours = ["n/a"] * 4 if r["norm"] is None else [f"{r[a]:.3f}" for a in ("x", "y", "z", "norm")]
            ps = "" if paper is None else f"{paper[3]:.2f} ({paper[0]}, {paper[1]}, {paper[2]})"
            flag = "" if s.get("status", "completed") == "completed" and s["finite"] else " (diverged)"
            out.append(f"| {s['controller'].upper()}{flag} | {w['name']} {w['t0']:g}-{w['t1']:g} s | "
                       + " | ".join(ours) + f" | {ps} |")
    return "\n".join(out)


def cmd_table1(args) -> int:
    m = mission_for(args.mission, args.mass_error, args.seed, args.sets)  # validate before starting
    if args.jobs < 1:
        raise CliError(f"--jobs: got {args.jobs}; must be an integer >= 1")
    if args.json:
        output_file("--json", args.json)
    print(f"quadlift table1: {m.name}, mass error {m.nominal.mass_error:+.0%}, gust seed "
          f"{m.wind.seed}; running ASM, SM, FL ...", file=sys.stderr)
    rows = table1_rows(args.mission, args.mass_error, args.seed, args.jobs, args.sets)
    print(format_table1(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
