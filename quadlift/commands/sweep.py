"""``quadlift sweep CAMPAIGN`` (many flights, one row each) and ``quadlift report DIR``."""

from pathlib import Path

from quadlift.cli import CliError, output_dir, output_file


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="fly a campaign (a grid and/or random draws over mission keys) on all cores "
                      "or a Dask cluster",
        description="Fly every flight of a campaign file (docs/CAMPAIGNS.md) and write one row per "
        "flight to OUT/results.parquet, then OUT/report.md and OUT/rms.png. Every flight is "
        "validated before any flies. A diverged or failed flight is a row with its status. Exit "
        "status: 0 every flight has an outcome, 1 some could not be flown (status error), 2 bad "
        "input, 130 interrupted (the results file stays valid; --resume continues it).")
    p.add_argument("campaign", help="campaign TOML file")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: every CPU in process mode, one per two "
                        "CPUs for fly mode, whose flights are two processes each)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a Dask scheduler to send the flights to, e.g. tcp://10.0.0.5:8786 "
                        "(default: a local cluster on loopback)")
    p.add_argument("--out", default=None, help="output folder (default runs/sweep-<campaign name>)")
    p.add_argument("--resume", action="store_true",
                   help="keep the flights OUT/results.parquet already has, fly the rest")
    p.add_argument("--keep-logs", action="store_true",
                   help="also keep each flight's files in OUT/flights/NNNNN/ (local workers only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    r = sub.add_parser("report", help="rebuild a campaign's report.md and rms.png from its results",
                       description="Rebuild DIR/report.md and DIR/rms.png from DIR/results.parquet "
                       "and DIR/campaign.json (as `quadlift sweep` wrote them); with --into, one "
                       "document of every DIR's report (how docs/RESULTS.md is made).")
    r.add_argument("results", nargs="+", help="a sweep's output folder, or its results.parquet")
    r.add_argument("--into", default=None, metavar="FILE",
                   help="write one markdown document of all the reports (e.g. docs/RESULTS.md)")
    r.set_defaults(func=cmd_report)


def cmd_sweep(args) -> int:
    from quadlift.campaign import CampaignError, load_campaign
    from quadlift.sweep import RESULTS, ResultsError, sweep

    try:
        camp = load_campaign(args.campaign)
    except CampaignError as e:
        raise CliError(str(e)) from None
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers: got {args.workers}; must be >= 1")
    if args.scheduler and args.keep_logs:
        raise CliError("--keep-logs: only with local workers (remote ones do not share OUT)")
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "ws://", "wss://")):
        raise CliError(f"--scheduler: got {args.scheduler!r}; must be an address like tcp://host:8786")
    out = output_dir("--out", Path(args.out or f"runs/sweep-{camp.name}"))
    if (out / RESULTS).exists() and not args.resume:
        raise CliError(f"{out / RESULTS} exists: --resume to continue it, or another --out")
    try:
        code, lines = sweep(camp, out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, keep_logs=args.keep_logs, progress=not args.quiet)
    except ResultsError as e:  # --resume on a folder whose files are not a sweep's: before flying
        raise CliError(str(e)) from None
    except KeyboardInterrupt:  # after the flights (writing the report): the results file stands
        print(f"sweep: interrupted; the results so far are in {out / RESULTS}")
        return 130
    except (OSError, TimeoutError) as e:  # the scheduler unreachable, or no worker joined it
        print(f"sweep: failed: cannot fly on {args.scheduler or 'the local cluster'}: {e}")
        return 1
    print("\n".join(lines))
    return code


def cmd_report(args) -> int:
    from quadlift.report import write_collection, write_report
    from quadlift.sweep import META, RESULTS, ResultsError, read_meta, read_rows

    dirs = []
    for given in args.results:  # every folder read and checked before any report is written
        out = Path(given)
        if out.name == RESULTS:
            out = out.parent
        if not out.is_dir():
            raise CliError(f"{given}: {'not a folder' if out.exists() else 'not found'} (give the "
                           "folder `quadlift sweep` wrote, or its results.parquet)")
        for need in (RESULTS, META):
            if not (out / need).is_file():
                raise CliError(f"{out / need}: not found (give the folder `quadlift sweep` wrote)")
        try:
            read_meta(out / META)
            read_rows(out / RESULTS)
        except ResultsError as e:
            raise CliError(str(e)) from None
        dirs.append(out)
    if args.into:
        output_file("--into", args.into)
    for out in dirs:
        print(f"wrote {write_report(out)}")
    if args.into:
        command = " ".join(["quadlift report", *args.results, "--into", args.into])
        print(f"wrote {write_collection(dirs, Path(args.into), command)}")
    return 0
