"""``quadlift bench``: speed benchmarks (median of repeated timed blocks, on one core).

Adding a benchmark: write a function ``fn(args) -> dict`` and register it with the
:func:`benchmark` decorator in this module::

    @benchmark("closed_loop")
    def closed_loop(args) -> dict:
        from quadlift.inprocess import ...   # heavy imports inside, never at module level
        ...
        return {"closed_loop_rtf": rtf, "closed_loop_wall_s": wall}

``args`` is the parsed command line (``args.repeat``: timed blocks, ``args.steps``:
physics steps per block; a benchmark may read other attributes with ``getattr`` and a
default). The returned dict is flat and JSON-able; prefix its keys with the benchmark's
name, they all land at the top level of the ``--json`` file (a clash is an error).
Scalars are printed in the table, lists (raw samples) only counted. ``--only NAME``
selects benchmarks (default: all, in registration order).

The process is pinned to one CPU for the run (``os.sched_setaffinity``, where the
platform has it) and the garbage collector is off inside the timed blocks; both are
restored afterwards, so the functions can also be called from tests.
"""

import argparse
import contextlib
import gc
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path

from quadlift.cli import CliError, output_file

#: name -> fn(args) -> dict of results, in registration order (``--only`` picks from it).
BENCHMARKS: dict[str, Callable[[argparse.Namespace], dict]] = {}

DEFAULT_REPEAT = 9  # timed blocks per benchmark (the median of >= 7 is robust to a stray block)
DEFAULT_STEPS = 1000  # physics steps per timed block


def benchmark(name: str):
    """Decorator registering ``fn(args) -> dict`` as the benchmark ``name``."""

    def deco(fn):
        if name in BENCHMARKS:
            raise ValueError(f"benchmark {name!r} registered twice")
        BENCHMARKS[name] = fn
        return fn

    return deco


def summarize(prefix: str, samples: Sequence[float]) -> dict:
    """Median, min, max and relative spread ((max - min) / median) of ``samples``, plus the raw list."""
    med = statistics.median(samples)
    return {
        prefix: med,
        f"{prefix}_min": min(samples),
        f"{prefix}_max": max(samples),
        f"{prefix}_spread": (max(samples) - min(samples)) / med if med > 0 else math.nan,
        f"{prefix}_samples": list(samples),
    }


def timed_blocks(run_block: Callable[[], None], repeat: int, before: Callable[[], None] | None = None
                 ) -> list[float]:
    """Wall time (s) of ``repeat`` calls of ``run_block``; ``before`` runs untimed before each."""
    out = []
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            if before is not None:
                before()
            t0 = time.perf_counter_ns()
            run_block()
            out.append((time.perf_counter_ns() - t0) * 1e-9)
    finally:
        if gc_was_on:
            gc.enable()
    return out


# --------------------------------------------------------------------------------------
# benchmarks


@benchmark("plant")
def plant_step(args) -> dict:
    """The paper's plant (4 vehicles, stiff cables, gusts on) at hover: time per RK4 step.

    Each block starts again from the static hover (the rotor commands are held, so the
    open-loop plant would drift away in the gusts over many blocks) while the clock runs
    on, so every block sees different gusts. A first untimed block compiles the kernel
    (or loads it from numba's cache) and warms the caches.
    """
    import numpy as np

    from quadlift.mission import load_mission
    from quadlift.sim.model import PlantModel
    from quadlift.sim.simulator import Plant
    from quadlift.sim.state import hover_state
    from quadlift.sim.wind import gusts_for

    repeat, steps = args.repeat, args.steps
    m = load_mission(None)
    dt = m.rates.physics_dt_s
    model = PlantModel.from_mission(m)
    f = m.formation
    x0, wcmd, _ = hover_state(model, np.array([0.0, 0.0, 15.0]), np.array(f.desired_roll_rad),
                              np.array(f.desired_pitch_rad))
    gusts = gusts_for(m, duration_s=(repeat + 2) * steps * dt + 1.0)
    plant = Plant(model, x0, dt, gusts=gusts, wcmd=wcmd)

    def reset():
        plant.x[:] = x0

    plant.advance(steps)  # warm-up: compile / load, caches
    blocks = timed_blocks(lambda: plant.advance(steps), repeat, before=reset)
    if not np.all(np.isfinite(plant.x)):
        raise RuntimeError("plant bench: the state is not finite after a block")
    step_us = [b / steps * 1e6 for b in blocks]
    out = summarize("plant_step_us", step_us)
    out["plant_rtf"] = dt / (out["plant_step_us"] * 1e-6)
    out["plant_dt_s"] = dt
    out["plant_blocks"] = repeat
    out["plant_block_steps"] = steps
    out["plant_vehicles"] = model.n
    return out


@benchmark("closed_loop")
def closed_loop(args) -> dict:
    """The 100 s ASM paper mission in process (plant, onboard loops, ground loops, QP, log).

    A 2 s flight first compiles / loads every kernel; then the whole mission is flown
    ``closed_loop_runs`` times (default 3) and the median wall time is reported.
    """
    import time

    from quadlift.inprocess import run_mission
    from quadlift.mission import load_mission

    m = load_mission(None)
    run_mission(m.replace(duration_s=2.0, windows=(), events=()))
    walls = []
    for _ in range(max(1, getattr(args, "closed_loop_runs", 3))):
        t0 = time.perf_counter()
        run_mission(m)
        walls.append(time.perf_counter() - t0)
    out = summarize("closed_loop_wall_s", walls)
    out["closed_loop_rtf"] = m.duration_s / out["closed_loop_wall_s"]
    return out


@benchmark("sitl")
def sitl(args) -> dict:
    """The SITL fleet free-running with all telemetry at default rates (see quadlift.sim.sitl.bench)."""
    from quadlift.sim.sitl.bench import sitl_rtf

    return sitl_rtf(args)


@benchmark("fly_lockstep")
def fly_lockstep(args) -> dict:
    """The 100 s ASM paper mission through the protocol boundary: `quadlift fly --lockstep`.

    Two processes (simulator and ground station, MAVLink over UDP and Zenoh on loopback),
    allowed on every CPU (the bench itself is pinned to one). ``fly_lockstep_rtf`` is the
    flight phase's real-time factor (100 s of sim time over the station's wall time from
    OFFBOARD to the last tick); ``fly_lockstep_total_s`` adds start-up (imports, kernels,
    connecting). Median of ``fly_runs`` (default 3) runs.
    """
    return _fly_lockstep(args, "fly_lockstep", [], 2000)


@benchmark("fly_lockstep_signed")
def fly_lockstep_signed(args) -> dict:
    """``fly_lockstep`` with MAVLink 2 signing on every link (`quadlift fly --sign`): every
    frame through pymavlink's encoder and parser, a SHA-256 each way."""
    return _fly_lockstep(args, "fly_lockstep_signed", ["--sign"], 2100)


@benchmark("fly_lockstep_view")
def fly_lockstep_view(args) -> dict:
    """The view's cost on the flight: ``fly_runs`` pairs of the ``fly_lockstep`` flight without
    and with a view recording it (`quadlift fly --record`: the station's rows on Zenoh, the
    niced view process turning them into Rerun columns and a file), each pair flown back to
    back so both see the same machine. ``fly_lockstep_view_ratio`` is the median over the
    pairs of rtf with the view / rtf without (1.0: no cost)."""
    pairs = []
    with _flights(args) as fly:
        for k in range(max(1, getattr(args, "fly_runs", 3))):
            pairs.append((fly([], 2200 + 20 * k), fly(["--record", "{out}.rrd"], 2210 + 20 * k)))
    ratios = [v[0] / b[0] for b, v in pairs]
    return {**summarize("fly_lockstep_view_base_rtf", [b[0] for b, _ in pairs]),
            **summarize("fly_lockstep_view_rtf", [v[0] for _, v in pairs]),
            **summarize("fly_lockstep_view_ratio", ratios)}


def _fly_lockstep(args, prefix: str, extra: list, port_base: int) -> dict:
    with _flights(args) as fly:
        runs = [fly(extra, port_base + 10 * k) for k in range(max(1, getattr(args, "fly_runs", 3)))]
    return {**summarize(f"{prefix}_rtf", [r[0] for r in runs]),
            **summarize(f"{prefix}_total_s", [r[1] for r in runs]),
            f"{prefix}_cpus": len(getattr(args, "all_cpus", None) or os.sched_getaffinity(0))}


@contextlib.contextmanager
def _flights(args):
    """``fly(extra_args, port_offset) -> (rtf, fly_wall_s)``: one `quadlift fly --lockstep` of
    the paper's mission on every CPU (``{out}`` in an argument is the run's folder)."""
    import json
    import subprocess
    import sys
    import tempfile

    cpus = getattr(args, "all_cpus", None) or os.sched_getaffinity(0)
    with tempfile.TemporaryDirectory() as tmp:
        count = [0]

        def fly(extra: list, port: int) -> tuple:
            out = os.path.join(tmp, f"run{count[0]}")
            count[0] += 1
            opts = [a.format(out=out) for a in extra]
            p = subprocess.Popen([sys.executable, "-m", "quadlift.cli", "fly", "--lockstep", "--quiet",
                                  *opts, "--out", out, "--port-offset", str(port)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            # undo the bench's own pinning before fly reads its CPUs (it imports for ~0.5 s
            # first); not a preexec_fn: this process may have threads (Zenoh) by now
            os.sched_setaffinity(p.pid, cpus)
            _, err = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"quadlift fly failed ({p.returncode}): {err[-2000:]}")
            s = json.loads(open(os.path.join(out, "summary.json")).read())
            return s["realtime_factor"], s["fly_wall_s"]

        yield fly


@benchmark("sweep")
def sweep_bench(args) -> dict:
    """Campaign throughput: ``sweep_flights`` (default 2 per CPU) 100 s paper missions in process
    through `quadlift sweep` on every CPU (``sweep_flights_per_hour``, cluster start included),
    against the same flights in a bare loop of ``run_mission`` on one CPU.
    ``sweep_overhead_s`` is the engine's cost per flight: the sweep's CPU-seconds per flight
    (wall x workers / flights) less the bare loop's seconds per flight."""
    import tempfile
    import time

    from quadlift.campaign import load_campaign
    from quadlift.inprocess import run_mission
    from quadlift.overrides import mission_with
    from quadlift.sweep import sweep

    cpus = getattr(args, "all_cpus", None) or os.sched_getaffinity(0)
    n = max(1, getattr(args, "sweep_flights", 2 * len(cpus)))
    run_mission(mission_with(None, {"duration_s": 2.0, "events": [], "windows": []}))  # kernels
    t0 = time.perf_counter()
    for seed in range(1, n + 1):
        run_mission(mission_with(None, {"seed": seed}))
    bare = (time.perf_counter() - t0) / n
    pinned = os.sched_getaffinity(0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(f'name = "bench"\n[grid]\nseed = {{ from = 1, to = {n} }}\n')
        camp = load_campaign(path)
        os.sched_setaffinity(0, cpus)  # the cluster's workers inherit it
        try:
            t0 = time.perf_counter()
            code, _ = sweep(camp, Path(tmp) / "out", workers=len(cpus), progress=False)
            wall = time.perf_counter() - t0
        finally:
            os.sched_setaffinity(0, pinned)
    if code != 0:
        raise RuntimeError(f"quadlift sweep exited {code}")
    return {"sweep_flights": n, "sweep_workers": len(cpus), "sweep_wall_s": wall,
            "sweep_flights_per_hour": n / wall * 3600.0, "sweep_bare_flight_s": bare,
            "sweep_overhead_s": wall * len(cpus) / n - bare}


# --------------------------------------------------------------------------------------
# running, environment, output


def pin_to_one_cpu():
    """Pin this process to one allowed CPU; returns (cpu, previous affinity) or (None, None)."""
    if not hasattr(os, "sched_setaffinity"):
        return None, None
    before = os.sched_getaffinity(0)
    cpu = max(before)
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError:
        return None, None
    return cpu, before


def environment() -> dict:
    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    cpu_model = platform.processor() or None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "machine": {"arch": platform.machine(), "cpu": cpu_model, "cpus": os.cpu_count(),
                    "os": platform.platform(), "node": platform.node()},
        "python": platform.python_version(),
        "numba": version("numba"),
        "numpy": version("numpy"),
    }


def run_benchmarks(names: Sequence[str], args) -> dict:
    """Run the named benchmarks pinned to one CPU; returns the flat result dict (JSON layout)."""
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise CliError(f"--only: unknown benchmark {unknown[0]!r}; known: {', '.join(BENCHMARKS)}")
    results = environment()
    cpu, before = pin_to_one_cpu()
    args.all_cpus = before  # for benchmarks of several processes (fly_lockstep)
    results["pinned_cpu"] = cpu
    results["benchmarks"] = list(names)
    results["repeat"], results["steps"] = args.repeat, args.steps
    per = {}
    try:
        for name in names:
            r = BENCHMARKS[name](args)
            clash = sorted(set(r) & set(results))
            if clash:
                raise RuntimeError(f"benchmark {name!r} returned key {clash[0]!r} that is already set")
            per[name] = list(r)
            results.update(r)
    finally:
        if before is not None:
            os.sched_setaffinity(0, before)
    results["keys_by_benchmark"] = per
    return results


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return f"[{len(v)} values]"
    return str(v)


def format_results(results: dict) -> str:
    """A small readable table: one row per scalar result (a median with its min/max/spread
    siblings on one row), grouped by benchmark; raw sample lists are left to the JSON."""
    mach = results["machine"]
    pin = (f"pinned to CPU {results['pinned_cpu']}" if results["pinned_cpu"] is not None
           else "not pinned (no os.sched_setaffinity)")
    lines = [f"quadlift bench: python {results['python']}, numba {results['numba']}, "
             f"numpy {results['numpy']}",
             f"  {mach['cpu'] or mach['arch']} ({mach['cpus']} CPUs), {pin}; "
             f"{results['repeat']} blocks x {results['steps']} steps"]
    rows = []
    for name, keys in results["keys_by_benchmark"].items():
        for k in keys:
            v = results[k]
            if isinstance(v, list) or any(k == f"{p}_{s}" for p in keys
                                          for s in ("min", "max", "spread", "samples")):
                continue
            text = _fmt(v)
            if f"{k}_min" in results and f"{k}_max" in results:
                text += (f"  (median; min {_fmt(results[k + '_min'])}, max {_fmt(results[k + '_max'])}"
                         f", spread {100 * results.get(k + '_spread', math.nan):.1f}%)")
            rows.append((name, k, text))
    w1 = max([len("benchmark")] + [len(r[0]) for r in rows])
    w2 = max([len("result")] + [len(r[1]) for r in rows])
    lines.append(f"{'benchmark':<{w1}}  {'result':<{w2}}  value")
    lines += [f"{a:<{w1}}  {b:<{w2}}  {c}" for a, b, c in rows]
    return "\n".join(lines)


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="speed benchmarks (median of repeated blocks, pinned to one core)",
        description="Time the compiled kernels: median wall time of repeated blocks after a "
        "warm-up, on one CPU. Benchmarks: " + ", ".join(BENCHMARKS) + ".",
    )
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.add_argument("--repeat", type=int, default=DEFAULT_REPEAT, metavar="N",
                   help=f"timed blocks per benchmark (default {DEFAULT_REPEAT})")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, metavar="N",
                   help=f"physics steps per block (default {DEFAULT_STEPS})")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="run only this benchmark (repeatable or comma-separated; default: all)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    if args.repeat < 1:
        raise CliError(f"--repeat: got {args.repeat}; must be an integer >= 1")
    if args.steps < 1:
        raise CliError(f"--steps: got {args.steps}; must be an integer >= 1")
    names = list(BENCHMARKS) if not args.only else [
        n.strip() for item in args.only for n in item.split(",") if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise CliError(f"--only: unknown benchmark {unknown[0]!r}; known: {', '.join(BENCHMARKS)}")
    if args.json is not None:
        output_file("--json", args.json)
    results = run_benchmarks(names, args)
    print(format_results(results))
    if args.json is not None:
        Path(args.json).write_text(json.dumps(results, indent=2, allow_nan=True) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0
