"""No traceback reaches a user: every command `quadlift --help` lists, fed bad flags and bad files,
exits 2 with one line naming the problem, before it flies, computes or writes anything.

The commands and their numeric flags are read from the parser, so a new command or flag is fed
bad values without a change here (and a new command must be classified in INPUTS: which files it
reads). A case that a bug lets through would fly, so every flying case also carries guard() flags
that keep such a flight to half a simulated second on ports no other test uses.

The cases call the console script's ``main`` in this process (``quadlift_here``), its output
captured: the same code, exit status and text, without a Python start-up and its imports per
case (264 subprocesses took 177 s, an eighth of the suite). The console script itself, as a
process, is run by the first test and by tests/test_plan.py.
"""

import argparse
import contextlib
import io
import json
import os
import re
import subprocess
import sys
import traceback

import numpy as np
import pytest

from quadlift.bench import BENCHMARKS
from quadlift.cli import build_parser
from quadlift.sweep import write_rows
from tests.sitl_proc import ROOT
from tests.test_plot import write_run

# as tests/test_gcs.py runs the CLI (not imported from there: it loads pymavlink and the simulator)
ENV = dict(os.environ, MAVLINK20="1", PYTHONPATH=str(ROOT))


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: sub.choices[a.dest] for a in sub._choices_actions}  # what --help lists


COMMANDS = _subcommands()

#: What each command reads (a new command must be added): a mission file, a campaign file, a run
#: folder (flight.npz, summary.json), a sweep's results folder, or no input file.
INPUTS = {"check": "mission", "sitl": "mission", "run": "mission", "table1": "mission", "gcs": "mission",
          "fly": "mission", "demand": "mission", "sweep": "campaign", "plot": "run", "health": "run",
          "report": "results", "bench": None, "telemetry": None, "view": "run",
          "generate": None,
          "plan": "plan"}  # plan: a QGroundControl .plan or a mission file (tests/test_plan.py)

SHORT = ["--set", "duration_s=0.5", "--set", "events=[]", "--set", "windows=[]"]


#: a guard flag left out when the case gives the other one (argparse refuses both, or it undoes it)
EXCLUSIVE = {"--free": "--speedup", "--no-tlog": "--log-dir"}


def guard(cmd: str, tmp, tested=()) -> list:
    """Flags that keep a command brief if a bad value slipped through: a half-second mission, the
    fewest benchmark steps, one-second timeouts, ports in 47xxx (fly: offset 37000), output in tmp.
    The case's own flags come after them (the last value given wins)."""
    flags = {
        "run": [*SHORT, "--quiet", "--out", tmp / "run"],
        "table1": [*SHORT, "--jobs", "1"],
        "fly": [*SHORT, "--quiet", "--out", tmp / "fly", "--port-offset", "37000"],
        "gcs": [*SHORT, "--quiet", "--out", tmp / "gcs", "--connect-timeout", "1", "--api-base", "47540",
                "--vehicle-base", "47580", "--zenoh", "tcp/127.0.0.1:47447"],
        "sitl": [*SHORT, "--duration", "0.2", "--free", "--zenoh", "off", "--no-tlog", "--gcs-port", "47550",
                 "--gcs-local-base", "47570", "--api-remote-base", "47540", "--api-local-base", "47580"],
        "telemetry": ["--count", "1", "--timeout", "1", "--zenoh", "tcp/127.0.0.1:47447"],
        "bench": ["--only", "plant", "--repeat", "1", "--steps", "1"],
    }.get(cmd, [])
    return [a for a in flags if EXCLUSIVE.get(a) not in tested]


def quadlift(*args, timeout=60):
    """``python -m quadlift ARGS`` (the console script's code) from the repository's top."""
    return subprocess.run([sys.executable, "-m", "quadlift", *map(str, args)], cwd=ROOT, env=ENV,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout)


def quadlift_here(*args) -> subprocess.CompletedProcess:
    """``quadlift ARGS`` by the console script's ``main``, in this process, from the repository's
    top: its exit status and what it printed (an exception escaping it is printed as the
    interpreter would, a traceback, and exits 1)."""
    from quadlift.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except Exception:  # noqa: BLE001  what a user would see as a traceback
            traceback.print_exc()
            code = 1
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def error_line(r) -> str:
    """The one line a rejected command printed: exit 2, nothing on stdout, no traceback, stderr
    one ``error: ...`` line (or argparse's usage, then its ``quadlift CMD: error: ...`` line)."""
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stdout == "", r.stdout
    *before, last = r.stderr.strip().splitlines() or [""]
    if re.match(r"quadlift( \w+)?: error: ", last):
        assert before and before[0].startswith("usage: ") and all(x.startswith(" ") for x in before[1:]), \
            r.stderr
    else:
        assert not before and last.startswith("error: "), r.stderr
    return last


def starts(prefix: str) -> re.Pattern:
    """An expected message known up to a library's wording at its end."""
    return re.compile(re.escape(prefix))


def assert_message(r, expected) -> None:
    line = error_line(r)
    if isinstance(expected, str):
        assert line == expected
    else:
        assert expected.match(line), line


def placeholders(parser) -> list[str]:
    """A value for each required positional and option (a command with verbs: its first verb's),
    so that the flag under test is what argparse refuses."""
    out = []
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            verb = next(iter(a.choices))
            out += [verb, *placeholders(a.choices[verb])]
        elif a.required:
            out += [*a.option_strings[:1], "placeholder"]
    return out


def numeric_flags(kind) -> list[tuple[str, str]]:
    """(command, flag) of every option parsed with ``type=kind``."""
    return [(cmd, a.option_strings[0]) for cmd, p in COMMANDS.items() for a in p._actions
            if a.option_strings and a.type is kind]


def names(flag: str) -> tuple[str, ...]:
    """How a message may name a flag: itself, or the mission key it sets (--link-seed: link.seed)."""
    return flag, flag[2:].replace("-", "."), flag[2:].replace("-", "_")


# ---------------------------------------------------------------------------------------------
# the bad files, once for the module


@pytest.fixture(scope="module")
def p(tmp_path_factory) -> dict:
    """Every bad (and the few good) input files and folders the cases name."""
    d = tmp_path_factory.mktemp("bad")
    out = {"missing": d / "nope.toml", "folder": d / "folder", "nodir": d / "nodir" / "x.json"}
    out["folder"].mkdir()
    texts = {"binary": b"\xff\xfe\x00\x89PNG garbage\x00", "syntax": b"duration_s = = 3\n",
             "wrongtype": b'duration_s = "ten"\n', "camp_grid": b'[grid]\nseed = "ten"\n',
             "camp_set": b'[set]\nduration_s = "ten"\n', "camp_cells": b"[report]\ncells = 5\n",
             "camp_mission": f'mission = "{d / "binary.toml"}"\n'.encode(),
             "tiny": b'name = "tiny"\n[set]\nduration_s = 0.5\nevents = []\nwindows = []\n'}
    for name, data in texts.items():
        out[name] = d / f"{name}.toml"
        out[name].write_bytes(data)

    out["good_run"] = write_run(d / "good_run")
    for name in ("npz_garbage", "npz_foreign"):
        (d / name).mkdir()
        out[name] = d / name
    (d / "npz_garbage" / "flight.npz").write_bytes(texts["binary"])
    np.savez(d / "npz_foreign" / "flight.npz", t=np.arange(5.0))
    out["npz_shape"] = write_run(d / "npz_shape")
    arrays = dict(np.load(d / "npz_shape" / "flight.npz"))
    np.savez(d / "npz_shape" / "flight.npz", **{**arrays, "tension": arrays["tension"][:, 0]})
    for name, text in (("summary_syntax", "{"), ("summary_windows", '{"windows": 3}'),
                       ("summary_mass", '{"mass_error": "big"}')):
        out[name] = write_run(d / name)
        (out[name] / "summary.json").write_text(text)

    meta = {"name": "c", "campaign": "c.toml", "mission": "paper", "mode": "run", "flights": 1,
            "cells": [], "machine": {"host": "h", "cpus": 1, "python": "3.11"}, "started": "now",
            "commit": None}
    row = {"flight": 0, "key": "k", "status": "completed", "rms.w.norm": 0.1}
    for name, results, campaign in (("results_good", "rows", json.dumps(meta)),
                                    ("results_parquet_garbage", "garbage", json.dumps(meta)),
                                    ("results_meta_garbage", "rows", "{"),
                                    ("results_meta_missing", "rows", '{"name": "x"}'),
                                    ("results_meta_only", None, json.dumps(meta)),
                                    ("resume_garbage", "garbage", None)):
        out[name] = d / name
        out[name].mkdir()
        if campaign is not None:
            (out[name] / "campaign.json").write_text(campaign)
        if results == "rows":
            write_rows([row], out[name] / "results.parquet")
        elif results == "garbage":
            (out[name] / "results.parquet").write_bytes(texts["binary"])
    return out


# ---------------------------------------------------------------------------------------------
# every command: what --help lists, an unknown flag, numbers that are not numbers or out of range


def test_the_commands_are_those_help_lists_and_each_is_classified():
    r = quadlift("--help")
    assert r.returncode == 0
    listed = re.findall(r"^ {4}(\w[\w-]*)(?:\s|$)", r.stdout, re.MULTILINE)
    assert listed == list(COMMANDS)
    assert set(INPUTS) == set(COMMANDS), "classify the new command in INPUTS (and give it file cases)"


@pytest.mark.parametrize("cmd", COMMANDS)
def test_an_unknown_flag(cmd):
    r = quadlift_here(cmd, *placeholders(COMMANDS[cmd]), "--no-such-flag")
    assert error_line(r) == "quadlift: error: unrecognized arguments: --no-such-flag"


@pytest.mark.parametrize("cmd, flag, kind", [(c, f, k.__name__) for k in (int, float)
                                              for c, f in numeric_flags(k)])
def test_a_word_for_a_number(cmd, flag, kind):
    r = quadlift_here(cmd, *placeholders(COMMANDS[cmd]), flag, "abc")
    assert error_line(r) == f"quadlift {cmd}: error: argument {flag}: invalid {kind} value: 'abc'"


def operands(cmd: str, p: dict) -> list:
    """Valid positionals, so that a flag's value is what the command refuses."""
    return {"sweep": [p["tiny"]], "plot": [p["good_run"]], "health": [p["good_run"]],
            "report": [p["results_good"]], "demand": [ROOT / "missions" / "hover.toml"]}.get(cmd, [])


@pytest.mark.parametrize("cmd, flag", [
    (cmd, flag)
    for cmd, flag in numeric_flags(float)])
def test_nan(cmd, flag, p, tmp_path):
    line = error_line(quadlift_here(cmd, *operands(cmd, p), *guard(cmd, tmp_path, [flag]), flag, "nan"))
    assert "got nan" in line and any(n in line for n in names(flag)), line


@pytest.mark.parametrize("cmd, flag", numeric_flags(int))
def test_a_negative_integer(cmd, flag, p, tmp_path):
    """Every integer flag (seeds, ports, counts, workers) must be >= 0."""
    line = error_line(quadlift_here(cmd, *operands(cmd, p), *guard(cmd, tmp_path), flag, "-1"))
    assert "-1" in line and any(n in line for n in names(flag)), line


# ---------------------------------------------------------------------------------------------
# bad files: mission files, campaign files, run folders, results folders

MISSION_CASES = {
    "missing": lambda f: f"error: {f}: file not found",
    "binary": lambda f: f"error: {f}: invalid TOML: not UTF-8 (invalid start byte at byte 0)",
    "syntax": lambda f: starts(f"error: {f}: invalid TOML: Invalid value (at line 1, column "),
    "wrongtype": lambda f: f'error: {f}: duration_s: got "ten" (str); must be a number',
    "folder": lambda f: f"error: {f}: is a directory; must be a mission file (.toml)",
}


@pytest.mark.parametrize("case", MISSION_CASES)
@pytest.mark.parametrize("cmd", [c for c, kind in INPUTS.items() if kind == "mission"])
def test_a_bad_mission_file(cmd, case, p):
    assert_message(quadlift_here(cmd, p[case]), MISSION_CASES[case](p[case]))


CAMPAIGN_CASES = {
    **MISSION_CASES,
    "folder": lambda f: f"error: {f}: is a directory; must be a campaign file (.toml)",
    "wrongtype": lambda f: f"error: {f}: duration_s: unknown key; allowed keys: description, generate, "
                           "grid, mission, mode, name, random, report, set",
    "camp_grid": lambda f: f"error: {f}: grid.seed: got 'ten'; must be a list of values or "
                           "{from = 1, to = 10}",
    "camp_set": lambda f: f'error: {f}: flight 0: duration_s: got "ten" (str); must be a number',
    "camp_cells": lambda f: f'error: {f}: report.cells: got 5; must be a list of mission keys, e.g. ["seed"]',
    "camp_mission": lambda f: f"error: {f}: mission: {f.parent / 'binary.toml'}: invalid TOML: not UTF-8 "
                              "(invalid start byte at byte 0)",
}


@pytest.mark.parametrize("case", CAMPAIGN_CASES)
def test_a_bad_campaign_file(case, p, tmp_path):
    assert_message(quadlift_here("sweep", p[case], "--out", tmp_path / "out"), CAMPAIGN_CASES[case](p[case]))
    assert not (tmp_path / "out").exists()


RUN_CASES = {
    "missing": lambda d: f"error: run folder not found: {d}",
    "binary": lambda d: f"error: not a run folder (not a directory): {d}",
    "folder": lambda d: f"error: no flight log in the run folder: {d / 'flight.npz'} not found "
                        "(write one with `quadlift run --out DIR`)",
    "npz_garbage": lambda d: f"error: {d / 'flight.npz'}: not a .npz flight log (not a zip archive; "
                             "write one with `quadlift run --out DIR`)",
    "npz_foreign": lambda d: starts(f"error: {d / 'flight.npz'}: missing arrays payload_pos, payload_err, "),
    "npz_shape": lambda d: f"error: {d / 'flight.npz'}: tension: got a float64 array of shape (300,); must "
                           "be numbers of shape (300, 4) (not a quadlift flight log?)",
    "summary_syntax": lambda d: f"error: cannot read {d / 'summary.json'}: Expecting property name "
                                "enclosed in double quotes: line 1 column 2 (char 1)",
    "summary_windows": lambda d: f"error: {d / 'summary.json'}: windows: got 3; must be a list",
}


@pytest.mark.parametrize("case", RUN_CASES)
@pytest.mark.parametrize("cmd", [c for c, kind in INPUTS.items() if kind == "run"])
def test_a_bad_run_folder(cmd, case, p, tmp_path):
    out = ["--out", tmp_path / "figures"] if cmd == "plot" else []
    assert_message(quadlift_here(cmd, p[case], *out), RUN_CASES[case](p[case]))
    assert not (tmp_path / "figures").exists()


def test_health_refuses_a_summary_whose_numbers_are_words(p):
    sj = p["summary_mass"] / "summary.json"
    line = error_line(quadlift_here("health", p["summary_mass"]))
    assert line == f'error: {sj}: mass_error: got "big"; must be a number'


RESULTS_CASES = {
    "missing": lambda d: f"error: {d}: not found (give the folder `quadlift sweep` wrote, or its "
                         "results.parquet)",
    "binary": lambda d: f"error: {d}: not a folder (give the folder `quadlift sweep` wrote, or its "
                        "results.parquet)",
    "folder": lambda d: f"error: {d / 'results.parquet'}: not found (give the folder `quadlift sweep` wrote)",
    "results_meta_only": lambda d: f"error: {d / 'results.parquet'}: not found (give the folder "
                                   "`quadlift sweep` wrote)",
    "results_parquet_garbage": lambda d: starts(f"error: {d / 'results.parquet'}: not a results file of "
                                                "`quadlift sweep` ("),
    "results_meta_garbage": lambda d: f"error: {d / 'campaign.json'}: not JSON (Expecting property name "
                                      "enclosed in double quotes: line 1 column 2 (char 1))",
    "results_meta_missing": lambda d: f"error: {d / 'campaign.json'}: missing campaign, mission, mode, "
                                      "flights, cells, machine, started, commit (not written by "
                                      "`quadlift sweep`?)",
}


@pytest.mark.parametrize("case", RESULTS_CASES)
def test_a_bad_results_folder(case, p):
    assert_message(quadlift_here("report", p[case]), RESULTS_CASES[case](p[case]))
    assert not (p[case] / "report.md").exists()


def test_a_results_file_beside_a_bad_campaign_json(p):
    d = p["results_meta_garbage"]
    assert error_line(quadlift_here("report", p["results_good"], d / "results.parquet")) == RESULTS_CASES[
        "results_meta_garbage"](d)
    assert not (p["results_good"] / "report.md").exists()  # every folder checked before any is written


# ---------------------------------------------------------------------------------------------
# bad flags: the exact message, for representative cases of every command

def case(name: str, rest, expected):
    """A case named like its command line (``run --out FILE``): ``rest`` gives the arguments after
    the command, ``expected`` the message, both from the paths fixture."""
    return pytest.param(name.split()[0], rest, expected, id=name)


def no_folder(p):
    return f"error: --json: directory of {p['nodir']} does not exist"


def not_a_folder(flag):
    return lambda p: f"error: {flag}: {p['binary']} exists and is not a folder"


@pytest.mark.parametrize("cmd, rest, expected", [
    case("run --log-hz 0", lambda p: ["--log-hz", "0"],
         lambda p: "error: --log-hz: got 0.0; must be a positive number"),
    case("run --log-hz nan", lambda p: ["--log-hz", "nan"],
         lambda p: "error: --log-hz: got nan; must be a positive number"),
    case("run --out FILE", lambda p: ["--out", p["binary"]], not_a_folder("--out")),
    case("run --out FILE/sub", lambda p: ["--out", p["binary"] / "sub"],
         lambda p: f"error: --out: cannot create the folder {p['binary'] / 'sub'} (Not a directory)"),
    case("run --seed", lambda p: ["--seed"],
         lambda p: "quadlift run: error: argument --seed: expected one argument"),
    case("run --set foo", lambda p: ["--set", "foo"],
         lambda p: "error: --set: got 'foo'; must be KEY=VALUE, e.g. wind.payload_force_n=12"),
    case("run --controller nope", lambda p: ["--controller", "nope"], lambda p: starts(
        "error: <defaults> (with controller, duration_s, events, windows set): controller.kind: "
        'got "nope"; must be asm (')),
    case("table1 --jobs 0", lambda p: ["--jobs", "0"],
         lambda p: "error: --jobs: got 0; must be an integer >= 1"),
    case("table1 --json NODIR/x.json", lambda p: ["--json", p["nodir"]], no_folder),
    case("demand --seed 1 -3", lambda p: ["--seed", "1", "-3"],  # one line: seed 1 is not computed first
         lambda p: "error: <defaults> (with seed set): seed: got -3; must be an integer >= 0"),
    case("demand --plot DIR", lambda p: ["--plot", p["folder"]],
         lambda p: f"error: --plot: {p['folder']} is a folder; give a file name"),
    case("demand --json NODIR/x.json", lambda p: ["--json", p["nodir"]], no_folder),
    case("bench --repeat 0", lambda p: ["--repeat", "0"],
         lambda p: "error: --repeat: got 0; must be an integer >= 1"),
    case("bench --only nope", lambda p: ["--only", "nope"],
         lambda p: f"error: --only: unknown benchmark 'nope'; known: {', '.join(BENCHMARKS)}"),
    case("bench --json NODIR/x.json", lambda p: ["--json", p["nodir"]], no_folder),
    case("health RUN --json NODIR/x.json", lambda p: [p["good_run"], "--json", p["nodir"]], no_folder),
    case("plot RUN --compare MISSING", lambda p: [p["good_run"], "--compare", p["missing"]],
         lambda p: f"error: run folder not found: {p['missing']}"),
    case("plot RUN --out FILE", lambda p: [p["good_run"], "--out", p["binary"]], not_a_folder("--out")),
    case("sweep --workers 0", lambda p: [p["tiny"], "--workers", "0"],
         lambda p: "error: --workers: got 0; must be >= 1"),
    case("sweep --scheduler foo", lambda p: [p["tiny"], "--scheduler", "foo"],
         lambda p: "error: --scheduler: got 'foo'; must be an address like tcp://host:8786"),
    case("sweep --out FILE", lambda p: [p["tiny"], "--out", p["binary"]], not_a_folder("--out")),
    case("sweep --resume --out GARBAGE", lambda p: [p["tiny"], "--resume", "--out", p["resume_garbage"]],
         lambda p: starts(f"error: {p['resume_garbage'] / 'results.parquet'}: not a results file of "
                          "`quadlift sweep` (")),
    case("telemetry --hz 0", lambda p: ["--hz", "0"],
         lambda p: "error: --hz: got 0.0; must be a positive number"),
    case("telemetry --zenoh garbage", lambda p: ["--zenoh", "garbage"],
         lambda p: starts("error: cannot open a Zenoh session to garbage: ")),
    case("gcs --give-up -1", lambda p: ["--give-up", "-1"],
         lambda p: "error: --give-up: got -1.0; must be a positive number"),
    case("gcs --at-end nope", lambda p: ["--at-end", "nope"],
         lambda p: starts("quadlift gcs: error: argument --at-end: invalid choice: 'nope'")),
    case("fly --speedup 0", lambda p: ["--speedup", "0"],
         lambda p: "error: --speedup: got 0.0; must be a positive number"),
    case("fly --link-outage soon", lambda p: ["--link-outage", "soon"],
         lambda p: "error: --link-outage: got 'soon'; must be START:DURATION or START:DURATION:V1,V2 "
                   "(sim seconds; vehicle system ids)"),
    case("sitl --duration 0", lambda p: ["--duration", "0"],
         lambda p: "error: --duration: got 0.0; must be a positive number of seconds"),
    case("sitl --origin 100,0,0", lambda p: ["--origin", "100,0,0"],
         lambda p: "error: --origin: got '100,0,0'; must be LAT,LON,ALT with -90 <= LAT <= 90, "
                   "-180 <= LON <= 180, ALT finite"),
    case("fly --out FILE", lambda p: ["--out", p["binary"]], not_a_folder("--out")),
    case("gcs --out FILE", lambda p: ["--out", p["binary"]], not_a_folder("--out")),
    case("sitl --log-dir FILE", lambda p: ["--log-dir", p["binary"]], not_a_folder("--log-dir")),
])
def test_a_bad_flag(cmd, rest, expected, p, tmp_path):
    args = rest(p)
    assert_message(quadlift_here(cmd, *guard(cmd, tmp_path, args), *args), expected(p))
