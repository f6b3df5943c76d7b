"""``quadlift generate``: a mission drawn at random, as a mission file (quadlift.generate)."""

import sys
from pathlib import Path

from quadlift.cli import CliError, output_file


def register(sub) -> None:
    p = sub.add_parser(
        "generate",
        help="draw a mission at random (the robustness campaign's missions), as a mission file",
        description="Write mission DRAW of the drawn set SEED as a mission file: the same "
        "mission for the same seed and draw, on any machine (docs/CAMPAIGNS.md, \"Drawn "
        "missions\"). The mission checks run on it: a draw they refuse is said in one line, "
        "exit 2, and nothing is written.",
    )
    p.add_argument("--seed", type=int, default=1, metavar="SEED", help="the drawn set (default 1)")
    p.add_argument("--draw", type=int, default=0, metavar="DRAW", help="which mission of the set (default 0)")
    p.add_argument("-o", "--out", default=None, metavar="FILE",
                   help="mission file to write (default: stdout)")
    p.set_defaults(func=cmd_generate)


def cmd_generate(args) -> int:
    from quadlift.generate import drawn_text

    if args.seed < 0 or args.draw < 0:
        raise CliError(f"--seed and --draw: got {args.seed} and {args.draw}; must be integers >= 0")
    if args.out:
        output_file("--out", args.out)
    text = drawn_text(args.seed, args.draw)  # raises MissionError for a draw the checks refuse
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}: mission {args.draw} of the drawn set {args.seed}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
