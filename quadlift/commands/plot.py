"""``quadlift plot DIR``: figures 3-12 of the paper from a run folder (see quadlift.plots)."""

import sys
from pathlib import Path

from quadlift.cli import CliError, output_dir


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="draw figures 3-12 (PNG) from a run folder's flight.npz and summary.json",
        description="Draw the paper's figures 3-12 as PNG files from DIR/flight.npz and "
        "DIR/summary.json (written by `quadlift run --out DIR`). With --compare, also "
        "overlay the payload error magnitude of several runs in fig03_compare.png.",
    )
    p.add_argument("dir", metavar="DIR", help="run folder holding flight.npz (and summary.json)")
    p.add_argument("--out", default=None, metavar="FIGDIR",
                   help="folder for the PNG files (default: DIR/figures)")
    p.add_argument("--compare", nargs="+", default=None, metavar="DIR2",
                   help="other run folders whose error magnitude is overlaid on DIR's "
                        "(fig03_compare.png), labelled by their summary's controller")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args) -> int:
    from quadlift.plots import PlotError, load_run, write_compare, write_figures

    try:  # read and check every folder before drawing anything
        run = load_run(args.dir)
        others = [load_run(d) for d in args.compare or []]
    except PlotError as e:
        raise CliError(str(e)) from e
    out = output_dir("--out", Path(args.out) if args.out else run.path / "figures")
    if not run.summary:
        print(f"quadlift plot: no summary.json in {run.path}: no windows shaded, no event marks",
              file=sys.stderr)
    written = write_figures(run, out)
    if others:
        written.append(write_compare([run, *others], out))
    for path in written:
        print(path)
    return 0
