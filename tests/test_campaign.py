"""Campaigns: mission overrides, campaign files, `quadlift sweep` on a local and a real Dask
cluster, the results file under Ctrl-C and --resume, and `quadlift report`."""

import json
import shutil
import signal
import socket
import subprocess
import sys
import time
import types

import pyarrow.parquet as pq
import pytest

from quadlift.campaign import CampaignError, load_campaign
from quadlift.mission import MissionError, load_mission
from quadlift.overrides import mission_with, parse_assignment
from quadlift.sweep import read_rows
from tests.sitl_proc import ROOT
from tests.test_gcs import ENV

SHORT = """
[set]
duration_s = {duration}
windows = [{{name = "short", t0_s = 1.0, t1_s = {duration}}}]
"safety.check_from_s" = 1.0  # (hover.toml's 10 s is beyond these short flights)
"""


def _cli(*args, timeout=300, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "quadlift.cli", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def _campaign(tmp_path, body, duration=3.0, name="c.toml"):
    path = tmp_path / name
    path.write_text(f'mission = "{ROOT / "missions" / "hover.toml"}"\n' + body
                    + SHORT.format(duration=duration))
    return path


# ---- overrides


def test_a_set_key_means_what_the_file_would():
    m = mission_with(ROOT / "missions" / "paper.toml",
                     dict(parse_assignment(a) for a in ("wind.payload_force_n=12", "events[0].t_s=50",
                                                        "controller=sm", "reference.kind=circle")))
    assert (m.wind.payload_force_n, m.events[0].t_s, m.controller.kind, m.reference.kind) == (
        12.0, 50.0, "sm", "circle")
    seeded = mission_with(None, {"seed": 7})
    assert (seeded.seed, seeded.wind.seed, seeded.link.seed) == (7, 7, 7)
    assert load_mission(None).to_dict() == mission_with(None).to_dict()


@pytest.mark.parametrize("sets, message", [
    ({"wind.payload_forc_n": 1}, "wind.payload_forc_n: unknown key; allowed keys: enabled, "),
    ({"events[3].t_s": 1.0}, "events[3].t_s: no element [3] (the mission has 1)"),
    ({"wind.payload_force_n": "x"}, 'wind.payload_force_n: got "x" (str); must be a number'),
    ({"seed": -1}, "seed: got -1; must be an integer >= 0"),
    ({"duration_s.x": 1}, "duration_s.x: duration_s is not a table with that element"),
])
def test_a_bad_override_is_one_line_naming_the_key(sets, message):
    with pytest.raises(MissionError, match=r"\(with .* set\): ") as e:
        mission_with(ROOT / "missions" / "paper.toml", sets)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_set_on_the_command_line_is_validated_before_anything_flies():
    r = _cli("run", "--set", "wind.payload_force_n=[1, 2]", "--quiet")
    assert r.returncode == 2
    assert r.stderr.strip() == ("error: <defaults> (with wind.payload_force_n set): wind.payload_force_n: "
                                "got [1, 2] (list); must be a number")
    r = _cli("fly", "--set", "nonsense", "--quiet")
    assert r.returncode == 2 and r.stderr.strip() == (
        "error: --set: got 'nonsense'; must be KEY=VALUE, e.g. wind.payload_force_n=12")


# ---- campaign files


def test_a_grid_expands_in_the_files_order_with_keys_that_vary_together(tmp_path):
    c = load_campaign(_campaign(tmp_path, """
[grid]
controller = ["asm", "sm"]
"link.delay_ms,link.jitter_ms" = [[0.0, 0.0], [10.0, 2.0]]
seed = { from = 1, to = 3 }
"""))
    assert len(c.flights) == 12 and c.cell_keys == ("controller", "link.delay_ms", "link.jitter_ms")
    first, sixth = c.flights[0].values, c.flights[5].values
    assert first == {"controller": "asm", "link.delay_ms": 0.0, "link.jitter_ms": 0.0, "seed": 1}
    assert sixth == {"controller": "asm", "link.delay_ms": 10.0, "link.jitter_ms": 2.0, "seed": 3}
    assert len({f.key for f in c.flights}) == 12


def test_random_draws_are_seeded_and_within_their_laws(tmp_path):
    body = """
[grid]
mass_error = [0.5, -0.5]
[random]
draws = 20
seed = 3
"wind.payload_force_n" = { uniform = [5.0, 15.0] }
"wind.seed" = { integers = [1, 4] }
controller = { choice = ["asm", "fl"] }
"""
    a, b = (load_campaign(_campaign(tmp_path, body)) for _ in range(2))
    assert [f.values for f in a.flights] == [f.values for f in b.flights] and len(a.flights) == 40
    force = [f.values["wind.payload_force_n"] for f in a.flights]
    assert 5.0 <= min(force) < max(force) <= 15.0 and len(set(force)) == 40
    assert {f.values["wind.seed"] for f in a.flights} == {1, 2, 3, 4}
    assert {f.values["controller"] for f in a.flights} == {"asm", "fl"}


@pytest.mark.parametrize("body, message", [
    ("colour = 1\n", "colour: unknown key; allowed keys: description, generate, grid, mission, mode, name, "
                     "random, report, set"),
    ('mode = "fast"\n', "mode: got 'fast'; must be one of run, fly, fly-realtime"),
    ("[grid]\nseed = []\n", "grid.seed: empty list; give at least one value"),
    ('[grid]\n"a,b" = [[1, 2], [3]]\n', "grid.a,b: 2 keys vary together: every value must be a list of 2"),
    ("[random]\ndraws = 2\nx = { normal = [0, 1] }\n", "random.x: got {'normal': [0, 1]}; must be "),
    ("[grid]\nmass_error = [0.5, -1.5]\n", "flight 1 (mass_error=-1.5): nominal.mass_error: got -1.5; "),
    ('[grid]\n"wind.gust_duration_s" = [[1.0, 4.0], [4.0, 1.0]]\n',
     "flight 1 (wind.gust_duration_s=[4.0, 1.0])"),
])
def test_a_bad_campaign_is_one_line_before_anything_flies(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(CampaignError) as e:
        load_campaign(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value), str(e.value)
    r = _cli("sweep", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and r.stderr.strip() == f"error: {e.value}" and not (tmp_path / "out").exists()


# ---- sweeps


def _rows(out):
    return sorted(pq.read_table(out / "results.parquet").to_pylist(), key=lambda r: r["flight"])


def test_a_sweep_keeps_every_flight_as_a_row_and_its_report_rebuilds(tmp_path):
    path = _campaign(tmp_path, '[grid]\ncontroller = ["asm", "sm"]\nmass_error = [0.0, -0.5]\n')
    out = tmp_path / "out"
    r = _cli("sweep", str(path), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == "sweep: done: 4 of 4 flights: 3 completed, 1 diverged"
    rows = _rows(out)
    # ASM takes over from the load the vehicles carry; SM starts from the -50 % nominal masses
    assert [(x["controller"], x["mass_error"], x["status"]) for x in rows] == [
        ("asm", 0.0, "completed"), ("asm", -0.5, "completed"), ("sm", 0.0, "completed"),
        ("sm", -0.5, "diverged")]
    sm = rows[3]  # the -50 % nominal mass sags the hovering payload: the envelope's 2 m at t = 1 s
    assert sm["reason"].startswith("payload 2.0") and sm["reason"].endswith("(bound 2 m)")
    assert rows[0]["rms.short.norm"] < 0.5 and rows[0]["finite"] and rows[0]["worker"]
    # the row's command re-flies the flight exactly
    again = subprocess.run(sm["command"].replace("quadlift", f"{sys.executable} -m quadlift.cli", 1)
                           + f" --quiet --out {tmp_path / 'again'}", shell=True, cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 5 and again.stdout.splitlines()[0] == f"status: diverged: {sm['reason']}"
    summary = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert summary["windows"][0]["rms_m"]["norm"] == sm["rms.short.norm"]
    report = (out / "report.md").read_text()
    assert "| sm | -0.5 | 1 | 1 diverged |" in report and "| asm | 0 | 1 | 1 completed |" in report
    assert (out / "rms.png").stat().st_size > 5000
    (out / "report.md").unlink()
    r = _cli("report", str(out / "results.parquet"))
    assert r.returncode == 0 and (out / "report.md").read_text() == report
    r = _cli("sweep", str(path), "--out", str(out))
    assert r.returncode == 2 and "results.parquet exists: --resume to continue it" in r.stderr


def test_ctrl_c_leaves_a_valid_file_and_resume_flies_only_the_rest(tmp_path):
    # 30 s flights: a second or more each, so the signal lands while flights are still to come
    path = _campaign(tmp_path, "[grid]\nseed = { from = 1, to = 12 }\nmass_error = [0.0]\n", duration=30.0)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "quadlift.cli", "sweep", str(path), "--out", str(out),
                          "--workers", "1", "--quiet"], cwd=ROOT, env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "results.parquet").exists():
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, stderr
    first = _rows(out)
    assert stdout.splitlines()[0].startswith(f"sweep: interrupted: {len(first)} of 12 flights")
    assert 1 <= len(first) < 12 and all(r["status"] == "completed" for r in first)
    r = _cli("sweep", str(path), "--out", str(out), "--resume", "--quiet")
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert [x["seed"] for x in rows] == list(range(1, 13))
    kept = {x["flight"]: x["worker"] for x in first}
    assert all(rows[i]["worker"] == w for i, w in kept.items())  # not flown again


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_fly_mode_sweep_on_a_real_dask_scheduler(tmp_path):
    """The same code path against `dask scheduler` and `dask worker` processes on loopback:
    one lockstep flight through MAVLink and Zenoh with a link impairment."""
    dask = shutil.which("dask")
    assert dask, "the dask command comes with quadlift's dependencies"
    port = _free_port()
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], env=ENV, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1",
                                       "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                      cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        path = _campaign(tmp_path, 'mode = "fly"\n[grid]\n"link.delay_ms" = [5.0]\nmass_error = [0.0]\n',
                     duration=4.0)
        r = _cli("sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler",
                 f"tcp://127.0.0.1:{port}", "--quiet", timeout=240)
        assert r.returncode == 0, r.stdout + r.stderr
        (row,) = _rows(tmp_path / "out")
        assert row["status"] == "completed", row
        assert row["transport"] == "mavlink+zenoh" and row["clock"] == "lockstep"
        assert row["link_delay.uplink_ms"] == 5.0 and row["sim.impairments.api_down.delivered"] > 0
        assert json.loads((tmp_path / "out" / "campaign.json").read_text())["engine"]["scheduler"] == (
            f"tcp://127.0.0.1:{port}")
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def test_a_pivot_lays_the_cells_out_as_a_grid(tmp_path):
    path = _campaign(tmp_path, '[grid]\ncontroller = ["asm", "sm"]\nmass_error = [0.0, -0.5]\n'
                     '[report]\npivot = ["controller", "mass_error"]\n')
    assert load_campaign(path).pivot == ("controller", "mass_error")
    r = _cli("sweep", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| controller \\ mass_error | -0.5 | 0 |" in report
    why = next(r["reason"] for r in read_rows(tmp_path / "out" / "results.parquet") if r["controller"] == "sm"
               and r["mass_error"] == -0.5)
    pivot_row = next(line for line in report.splitlines() if line.startswith("| sm | "))
    assert pivot_row.startswith(f"| sm | 1 of 1 diverged: {why.split(' (bound')[0]} | "), pivot_row
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace('pivot = ["controller", "mass_error"]', 'pivot = ["seed"]'))
    with pytest.raises(CampaignError, match=r"report\.pivot: got \['seed'\]; must be two of the report's"):
        load_campaign(bad)


def test_a_scheduler_without_workers_fails_in_bounded_time(tmp_path, monkeypatch, capsys):
    """The flights would be taken and never answered: the sweep waits for a first worker for
    WORKER_WAIT_S, then fails with exit 1 and a first line that says so."""
    import quadlift.sweep as sw
    from quadlift.commands.sweep import cmd_sweep

    port = _free_port()
    sched = subprocess.Popen([shutil.which("dask"), "scheduler", "--host", "127.0.0.1", "--port",
                              str(port), "--no-dashboard"], env=ENV, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        time.sleep(2.0)
        monkeypatch.setattr(sw, "WORKER_WAIT_S", 2.0)
        path = _campaign(tmp_path, "[grid]\nmass_error = [0.0]\n")
        args = types.SimpleNamespace(campaign=str(path), workers=None, scheduler=f"tcp://127.0.0.1:{port}",
                                     out=str(tmp_path / "out"), resume=False, keep_logs=False, quiet=True)
        assert cmd_sweep(args) == 1  # (before: waited forever)
        assert capsys.readouterr().out.splitlines()[-1] == (
            f"sweep: failed: cannot fly on tcp://127.0.0.1:{port}: Only 0/1 workers arrived after 2.0")
    finally:
        sched.terminate()
        sched.wait(timeout=30)
