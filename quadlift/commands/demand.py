"""``quadlift demand MISSION``: what the mission's payload gusts demand of the cables.

Computed with exact knowledge of the gusts and masses (``quadlift.feasibility``): the
tension spread the paper's fixed square and the tilting formation would have, the time
some cable must be slack whatever the controller, and the vehicle accelerations that
turning the formation with the gusts would take. It bounds what any controller of this
mission can show; it does not fly anything.
"""

import json
import sys
from pathlib import Path

from quadlift.cli import output_file


def register(sub) -> None:
    p = sub.add_parser(
        "demand", help="what the payload gusts demand of the cables, with exact knowledge (no flight)",
        description="For every RMS window of the mission: the median tension spread (max - min) / "
        "mean that the tension distribution gives for the exact cable force the payload needs "
        "(true mass and gusts, payload on its reference), for the paper's fixed square and for "
        "the tilting formation turned toward that force; the seconds during which that force "
        "lies outside the cone of the cable directions (a cable must be slack, whatever the "
        "controller) and outside the tension bounds; the tilt it needs; and the vehicles' "
        "acceleration relative to the payload that following it takes (p95, and the seconds "
        "above g tan(max_tilt_deg)). See quadlift.feasibility.")
    p.add_argument("mission", nargs="?", help="mission TOML file (default: the paper's scenario)")
    p.add_argument("--seed", type=int, nargs="+", default=None, metavar="N",
                   help="gust seed(s) (default: the mission's)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the numbers as JSON")
    p.add_argument("--plot", default=None, metavar="PNG",
                   help="also draw the tensions, tilt and accelerations over time (the first seed)")
    p.set_defaults(func=cmd_demand)


def format_demand(rows: list[dict]) -> str:
    """Markdown table, one row per (seed, window)."""
    lines = ["| seed | window | spread fixed / tilted | a cable must be slack: fixed / tilted (s) | "
             "outside tension bounds: fixed / tilted (s) | tilt needed p50 / p95 (deg) | "
             "vehicle rel. acceleration p95 (m/s^2) | above the vehicles' limit (s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        for w in r["windows"]:
            sp, sl, ob, tl = w["spread_median"], w["forced_slack_s"], w["outside_bounds_s"], w["tilt_deg"]
            lines.append(
                f"| {r['seed']} | {w['name']} {w['t0']:g}-{w['t1']:g} s | {100 * sp['fixed']:.0f}% / "
                f"{100 * sp['tilted']:.0f}% | {sl['fixed']:.2f} / {sl['tilted']:.2f} | {ob['fixed']:.2f} / "
                f"{ob['tilted']:.2f} | {tl['p50']:.1f} / {tl['p95']:.1f} | {w['rel_acc_p95_m_s2']:.1f} | "
                f"{w['rel_acc_over_limit_s']:.2f} |")
    return "\n".join(lines)


def cmd_demand(args) -> int:
    from quadlift.commands.run import mission_for
    from quadlift.feasibility import demand_series, summarize_demand
    from quadlift.sim.wind import gusts_for

    base = mission_for(args.mission)
    # every seed and output file checked before the first seed is computed
    missions = [mission_for(args.mission, seed=s) for s in args.seed] if args.seed else [base]
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        if path:
            output_file(flag, path)
    rows = []
    for k, m in enumerate(missions):
        seed = m.wind.seed
        print(f"seed {seed} ...", file=sys.stderr, flush=True)
        series = demand_series(m, gusts_for(m))
        rows.append(summarize_demand(m, series))
        if args.plot and k == 0:
            from quadlift.plots import write_demand_figure

            path = write_demand_figure(
                series, f"What the payload gusts demand, exact knowledge ({m.name}, seed {seed})",
                [(w.name, w.t0_s, w.t1_s) for w in m.windows], [ev.t_s for ev in m.events], args.plot)
            print(f"wrote {path}", file=sys.stderr)
    r = rows[0]
    print(f"quadlift demand: {base.name} ({base.source}); tension bounds {r['tension_bounds_n'][0]:g}-"
          f"{r['tension_bounds_n'][1]:g} N, formation tilt <= {r['tilt_max_deg']:g} deg, vehicle "
          f"acceleration limit {r['vehicle_acc_limit_m_s2']:.1f} m/s^2; exact gusts and masses")
    print(format_demand(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0
