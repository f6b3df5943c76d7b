"""``quadlift bench``: result keys and sanity of the values (no timing thresholds)."""

import argparse
import json
import math
import os

import pytest

from quadlift import bench, cli


def args(**kw):
    base = dict(repeat=2, steps=20, json=None, only=None)
    base.update(kw)
    return argparse.Namespace(**base)


def test_plant_bench_keys_and_values():
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    r = bench.run_benchmarks(["plant"], args())
    for key in ("plant_step_us", "plant_rtf", "plant_step_us_min", "plant_step_us_max"):
        assert math.isfinite(r[key]) and r[key] > 0, key
    samples = r["plant_step_us_samples"]
    assert len(samples) == 2 and all(math.isfinite(s) and s > 0 for s in samples)
    assert r["plant_step_us_min"] <= r["plant_step_us"] <= r["plant_step_us_max"]
    assert r["plant_rtf"] == pytest.approx(r["plant_dt_s"] / (r["plant_step_us"] * 1e-6))
    assert r["plant_vehicles"] == 4 and r["plant_dt_s"] == 0.001
    assert r["python"] and r["numba"] and r["machine"]["arch"]
    if before is not None:
        assert r["pinned_cpu"] in before
        assert os.sched_getaffinity(0) == before  # restored after the run
    json.dumps(r)  # JSON-able as is


def test_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--only", "plant", "--repeat", "2", "--steps", "20", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert {"plant_step_us", "plant_rtf", "machine", "python", "numba", "plant_step_us_samples"} <= set(data)
    assert data["plant_step_us"] > 0 and data["plant_rtf"] > 0
    text = capsys.readouterr().out
    assert "plant_step_us" in text and "plant_rtf" in text and "samples" not in text


def test_registry_is_the_extension_point(monkeypatch, tmp_path):
    """A new benchmark is one function registered by name: it runs, prints and lands in the JSON."""
    monkeypatch.setattr(bench, "BENCHMARKS", dict(bench.BENCHMARKS))

    @bench.benchmark("dummy")
    def dummy(a):
        return {"dummy_rtf": 2.0 * a.repeat, "dummy_samples": [1.0, 2.0]}

    out = tmp_path / "b.json"
    assert cli.main(["bench", "--only", "dummy", "--repeat", "3", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["dummy_rtf"] == 6.0 and "plant_rtf" not in data
    assert data["keys_by_benchmark"] == {"dummy": ["dummy_rtf", "dummy_samples"]}
    with pytest.raises(ValueError, match="^benchmark 'dummy' registered twice$"):
        bench.benchmark("dummy")(dummy)


@pytest.mark.parametrize("argv, message", [
    (["--only", "nope"],
     "--only: unknown benchmark 'nope'; known: plant, closed_loop, sitl, fly_lockstep, "
     "fly_lockstep_signed, fly_lockstep_view, sweep"),
    (["--repeat", "0"], "--repeat: got 0; must be an integer >= 1"),
    (["--steps", "-1"], "--steps: got -1; must be an integer >= 1"),
])
def test_bad_input_is_rejected_before_running(argv, message, capsys):
    assert cli.main(["bench", *argv]) == 2
    assert capsys.readouterr().err.strip() == f"error: {message}"
