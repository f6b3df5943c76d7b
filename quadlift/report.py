"""A campaign's report from its results file: per cell, the spread of every RMS window; the
worst flights with the command that re-flies each; a picture of the distributions.

``quadlift sweep`` writes it at the end; ``quadlift report DIR`` rebuilds it from
DIR/results.parquet and DIR/campaign.json alone.
"""

import json
import math
from pathlib import Path

import numpy as np

from quadlift.sweep import META, RESULTS, read_rows

WORST = 8  # flights listed


def write_report(out: Path) -> Path:
    """DIR/report.md and DIR/rms.png from DIR's results; returns the report's path."""
    meta = json.loads((out / META).read_text())
    rows = read_rows(out / RESULTS) if (out / RESULTS).exists() else []
    windows = window_names(rows)
    cells = group(rows, meta["cells"])
    lines = [f"# Campaign {meta['name']}", ""]
    if meta.get("description"):
        lines += [meta["description"], ""]
    mach = meta["machine"]
    lines += [f"{len(rows)} of {meta['flights']} flights, mode `{meta['mode']}`, mission "
              f"`{meta['mission']}`, campaign `{meta['campaign']}`; "
              f"commit `{meta['commit']}`, {mach['host']} ({mach['cpus']} CPUs, Python {mach['python']}), "
              f"started {meta['started']}. Rebuild: `quadlift report {out}`; re-fly: "
              f"`quadlift sweep {meta['campaign']}`.", ""]
    lines += cell_table(cells, meta["cells"], windows)
    lines += ["", "RMS of the payload's position error |e| (m) over each window: median, 90th "
              "percentile and worst over the cell's flights that flew the window. Slack: seconds "
              "of slack cable (median). Status counts every flight of the cell.", ""]
    lines += worst_table(rows, windows)
    png = out / "rms.png"
    if rows and windows and plot(cells, windows, png):
        lines += ["", f"![RMS per cell]({png.name})"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def window_names(rows) -> list[str]:
    names = []
    for r in rows:
        for k in r:
            if k.startswith("rms.") and k.endswith(".norm") and k[4:-5] not in names:
                names.append(k[4:-5])
    return names


def group(rows, keys) -> dict:
    cells: dict[tuple, list] = {}
    for r in sorted(rows, key=lambda r: r.get("flight", -1)):
        cells.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return cells


def stats(values) -> tuple[float, float, float] | None:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    if not v.size:
        return None
    return float(np.median(v)), float(np.percentile(v, 90)), float(v.max())


def cell_table(cells, keys, windows) -> list[str]:
    head = [*keys, "flights", "status", *(f"{w} median / p90 / worst" for w in windows), "slack s"]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for cell, rs in cells.items():
        status = {}
        for r in rs:
            status[r.get("status")] = status.get(r.get("status"), 0) + 1
        row = [_fmt(v) for v in cell] + [str(len(rs)), ", ".join(f"{n} {s}" for s, n in status.items())]
        for w in windows:
            s = stats(r.get(f"rms.{w}.norm") for r in rs)
            row.append("n/a" if s is None else " / ".join(_m(x) for x in s))
        slack = stats(_slack(r) for r in rs)
        row.append("n/a" if slack is None else f"{slack[0]:.1f}")
        out.append("| " + " | ".join(row) + " |")
    return out


def worst_table(rows, windows) -> list[str]:
    """Failed flights first, then the largest window RMS."""
    def badness(r):
        worst = max((r.get(f"rms.{w}.norm") or 0.0 for w in windows), default=0.0)
        return (r.get("status") == "completed", -worst if math.isfinite(worst) else -math.inf)

    out = ["## Worst flights", "", "| flight | status | " + " | ".join(windows) + " | re-fly |",
           "|" + " --- |" * (len(windows) + 3)]
    for r in sorted(rows, key=badness)[:WORST]:
        why = r.get("reason") or r.get("error")
        st = r.get("status", "?") + (f": {why}" if why else "")
        vals = [_m(r.get(f"rms.{w}.norm")) for w in windows]
        out.append(f"| {r.get('flight')} | {st} | " + " | ".join(vals) + f" | `{r.get('command', '')}` |")
    return out


def plot(cells, windows, path: Path) -> bool:
    """Each window's RMS per cell as points over a box; log scale when the spread is wide."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [", ".join(_fmt(v) for v in c) or "all" for c in cells]
    fig, axes = plt.subplots(len(windows), 1, figsize=(max(6.0, 0.9 * len(cells) + 2), 2.8 * len(windows)),
                             squeeze=False)
    drew = False
    for ax, w in zip(axes[:, 0], windows, strict=True):
        data = [[r.get(f"rms.{w}.norm") for r in rs] for rs in cells.values()]
        data = [[x for x in d if x is not None and math.isfinite(x)] for d in data]
        flat = [x for d in data for x in d]
        if not flat:
            ax.set_visible(False)
            continue
        drew = True
        ax.boxplot([d or [np.nan] for d in data], showfliers=False)
        for i, d in enumerate(data, start=1):
            ax.plot(np.full(len(d), i) + np.linspace(-0.15, 0.15, len(d)) if len(d) > 1 else [i] * len(d),
                    d, ".", alpha=0.6)
        if min(flat) > 0 and max(flat) / min(flat) > 30:
            ax.set_yscale("log")
        ax.set_ylabel(f"{w} RMS |e| (m)")
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    if drew:
        fig.savefig(path, dpi=110)
    plt.close(fig)
    return drew


def _slack(r):
    return r.get("sim.slack_s", r.get("slack_s"))


def _m(x) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)
