"""``quadlift health DIR...``: the "Health" table of docs/DEVIATIONS.md (slack, tension spread, cable angles).

One markdown row per run folder (its summary.json and flight.npz), computed by
``quadlift.metrics.health``; ``--json FILE`` also writes the numbers.
"""

import json
from pathlib import Path

from quadlift.cli import CliError, output_file


def register(sub) -> None:
    p = sub.add_parser(
        "health", help="slack, tension spread and cable-angle numbers of run folders (markdown)",
        description="Print one markdown table row per run folder: RMS before/after (from "
        "summary.json), slack seconds 20-60 / 70-100 s (any cable at zero tension), median "
        "tension spread (max - min) / mean over 20-60 / 70-100 s, and the cable angles' RMS and "
        "largest deviation from the commanded desired ones after 20 s (quadlift.metrics.health).")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="run folders written by quadlift run --out")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the numbers as JSON")
    p.set_defaults(func=cmd_health)


def _rms(summary: dict, name: str):
    for w in summary.get("windows", []):
        if w["name"] == name:
            return w["rms_m"]["norm"]
    return None


def _number(v) -> bool:
    return v is None or isinstance(v, int | float) and not isinstance(v, bool)


def _check_summary(s: dict, sj: Path) -> None:
    """The fields the row reads, checked: a foreign or hand-edited summary is one line naming
    the field, not a traceback in the middle of the table."""
    for key in ("mass_error", "saturation_s"):
        if not _number(s.get(key)):
            raise CliError(f"{sj}: {key}: got {json.dumps(s[key])}; must be a number")
    events = s.get("events") or []
    if events and not (isinstance(events[0], dict) and _number(events[0].get("t_s"))):
        raise CliError(f"{sj}: events[0]: got {json.dumps(events[0])}; must be an object with t_s, "
                       "a number")
    for i, w in enumerate(s.get("windows", [])):
        if not (isinstance(w, dict) and isinstance(w.get("rms_m"), dict) and _number(w["rms_m"].get("norm"))
                and "name" in w):
            raise CliError(f"{sj}: windows[{i}]: must be an object with name and rms_m.norm, a number")


def _run(path: Path) -> dict:
    """One run folder's health numbers and summary; a missing or unreadable file is a CliError."""
    from quadlift.metrics import health
    from quadlift.plots import PlotError, log_path, read_log, read_summary

    sj = path / "summary.json"
    try:
        arrays = read_log(log_path(path))
        summary = read_summary(sj) if sj.is_file() else {}
    except PlotError as e:
        raise CliError(str(e)) from None
    _check_summary(summary, sj)
    events = summary.get("events") or []
    h = health(arrays, drop_s=events[0]["t_s"] if events else None)
    return {"dir": str(path), "summary": summary, "health": h}


def cmd_health(args) -> int:
    if args.json:
        output_file("--json", args.json)
    runs = [_run(Path(d)) for d in args.dirs]
    print("| run | E | seed | before (m) | after (m) | slack s 20-60 / 70-100 | median tension spread "
          "20-60 / 70-100 s | cable-angle RMS after 20 s (deg) | max (deg) | mixer saturation (s) | "
          "payload q^ x, y 0.5 s before the drop -> max after |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")

    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    for r in runs:
        s, h = r["summary"], r["health"]
        e = s.get("mass_error")
        qb, qa = h["payload_q_xy_before_drop"], h["payload_q_xy_max_after_drop"]
        q = "-" if qb is None else f"{qb[0]:.2f}, {qb[1]:.2f} -> {qa[0]:.2f}, {qa[1]:.2f}"
        slack = " / ".join(f(w["s"], ".1f") for w in h["slack_s"])
        spread = " / ".join("-" if w["median"] is None else f"{100 * w['median']:.0f}%"
                            for w in h["tension_spread"])
        print(f"| {Path(r['dir']).name} | {'-' if e is None else f'{100 * e:+.0f}%'} | "
              f"{s.get('seed', '-')} | {f(_rms(s, 'before'), '.3f')} | {f(_rms(s, 'after'), '.3f')} | "
              f"{slack} | {spread} | {f(h['cable_angle_rms_deg'], '.2f')} | "
              f"{f(h['cable_angle_max_deg'], '.1f')} | {f(s.get('saturation_s'), '.1f')} | {q} |")
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=1))
    return 0
