"""Fly a campaign on a Dask cluster and keep one row per flight in a Parquet file.

Dask, not Ray, measured here (2 cores, one no-op task at a time, median of 500):
LocalCluster start 1.1 s and 1.9 ms a task; Ray start 4.1 s plus 0.56 s before its
workers answer, 1.0 ms a task, and a 246 MB install against 25 MB. A flight takes seconds,
so the per-task cost is noise either way; Dask starts faster, installs smaller and joins a
cluster by its scheduler's address (``--scheduler tcp://host:8786``) with the same code.

A flight never raises out of its task: whatever happens (a mission that diverged, a
simulator that failed, a timeout) becomes its row's status and error text. The results file
is rewritten whole (to a temporary file, then renamed) as rows arrive, so it is valid at
every moment, Ctrl-C and SIGTERM included.
"""

import contextlib
import fcntl
import json
import logging
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadlift.campaign import Campaign, Flight
from quadlift.overrides import toml_literal

RESULTS = "results.parquet"
META = "campaign.json"
DONE = ("completed", "diverged", "lost", "non-finite", "stopped", "refused")  # an outcome (not "error")
PORT_SLOTS = 200  # fly mode: port offsets PORT_BASE + 100 k, one per concurrently flying slot
PORT_BASE = 20000  # above the offsets the tests and a user's single flights take
WORKER_WAIT_S = 60.0  # --scheduler: how long to wait for its first worker


# ---------------------------------------------------------------------------------------------
# one flight, on a worker


def flight_task(spec: dict) -> dict:
    """Fly one flight; its row (never raises)."""
    t0 = time.perf_counter()
    row = {"flight": spec["index"], "key": spec["key"], **{k: _cell(v) for k, v in spec["values"].items()},
           "worker": f"{socket.gethostname()}:{os.getpid()}", "command": spec["command"]}
    try:
        summary = (_run if spec["mode"] == "run" else _fly)(spec)
        row.update({k: v for k, v in flatten(summary).items() if k not in row})
        row.setdefault("error", None)
    except Exception as e:  # noqa: BLE001 - the row says what went wrong; the campaign goes on
        row.update(status="error", reason=None, error=f"{type(e).__name__}: {e}"[-2000:])
    row["flight_wall_s"] = time.perf_counter() - t0
    return row


def _mission(spec):
    import tomllib

    from quadlift.overrides import mission_from

    data = tomllib.loads(spec["mission_text"]) if spec["mission_text"] is not None else {}
    return mission_from(data, spec["mission_name"], spec["overrides"])


def _run(spec) -> dict:
    from quadlift.inprocess import run_mission

    m = _mission(spec)
    summary, log = run_mission(m, m.controller.kind)
    if spec["keep"]:
        keep = Path(spec["keep"])
        keep.mkdir(parents=True, exist_ok=True)
        (keep / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        log.save(keep / "flight.npz")
    return summary


FLY_CLOCK = {"fly": ("--lockstep",), "fly-realtime": ()}  # a campaign's mode: `quadlift fly`'s clock


def _fly(spec) -> dict:
    m = _mission(spec)  # validated on the worker too: a bad flight fails here, not in a subprocess
    with tempfile.TemporaryDirectory(prefix="quadlift-flight-") as tmp, _port_slot() as slot:
        out = Path(spec["keep"]) if spec["keep"] else Path(tmp) / "out"
        cmd = [sys.executable, "-m", "quadlift.cli", "fly", *FLY_CLOCK[spec["mode"]], "--quiet", "--out",
               str(out), "--port-offset", str(PORT_BASE + 100 * slot)]
        if not spec["pin"]:
            cmd.append("--no-pin")
        if spec["mission_text"] is not None:
            path = Path(tmp) / "mission.toml"
            path.write_text(spec["mission_text"])
            cmd.append(str(path))
        for k, v in spec["overrides"].items():
            cmd += ["--set", f"{k}={toml_literal(v)}"]
        budget = 120.0 + 20.0 * m.duration_s  # a lockstep flight at 1/20 real time still ends
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=budget,
                               env=dict(os.environ, MAVLINK20="1"))
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"quadlift fly did not end within {budget:.0f} s") from None
        path = out / "summary.json"
        if not path.exists():
            tail = (r.stderr or r.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f"quadlift fly exited {r.returncode} without a summary: " + " | ".join(tail))
        return json.loads(path.read_text())


@contextlib.contextmanager
def _port_slot():
    """A port slot no other flight on this host holds (an flock'd file, freed if we die)."""
    d = Path(tempfile.gettempdir()) / "quadlift-port-slots"
    d.mkdir(exist_ok=True)
    for k in range(PORT_SLOTS):
        f = open(d / f"{k}.lock", "w")  # noqa: SIM115 - held for the flight
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:
            yield k
        finally:
            f.close()
        return
    raise RuntimeError(f"all {PORT_SLOTS} port slots of this host are in use")


def flatten(summary: dict) -> dict:
    """A summary as columns: windows as ``rms.<window>.<axis>``, nested tables joined by dots,
    lists as JSON text."""
    out = {}
    for w in summary.get("windows", []):
        for axis, v in w["rms_m"].items():
            if axis != "samples":
                out[f"rms.{w['name']}.{axis}"] = v

    def walk(d, pre):
        for k, v in d.items():
            if pre == "" and k == "windows":
                continue
            if isinstance(v, dict):
                walk(v, f"{pre}{k}.")
            else:
                out[f"{pre}{k}"] = _cell(v)

    walk(summary, "")
    return out


def _cell(v):
    return json.dumps(v) if isinstance(v, list | dict) else v


# ---------------------------------------------------------------------------------------------
# the campaign, on the client


def sweep(camp: Campaign, out: Path, *, workers: int | None = None, scheduler: str | None = None,
          resume: bool = False, keep_logs: bool = False, progress: bool = True) -> tuple[int, list[str]]:
    """Fly every flight not already done; returns (the exit status: 0 every flight has an
    outcome, 1 some could not be flown, 130 interrupted; the lines that say how it ended)."""
    from quadlift.report import write_report

    out.mkdir(parents=True, exist_ok=True)
    results = out / RESULTS
    rows = read_rows(results) if resume and results.exists() else []
    if any("key" not in r for r in rows):
        raise ResultsError(f"{results}: no key column: not a results file of `quadlift sweep`")
    done = {r["key"] for r in rows if r.get("status") in DONE}
    rows = [r for r in rows if r["key"] in done] + refused_rows(camp, done)
    todo = [f for f in camp.flights if f.key not in done]
    cpus = os.cpu_count() or 1
    if workers is None:
        # a lockstep pair wants a CPU each; a real-time flight wants the machine to itself
        workers = {"run": cpus, "fly": max(1, cpus // 2), "fly-realtime": 1}[camp.mode]
    meta = _meta(camp, workers, scheduler)
    if resume and (out / META).exists():  # the flights kept were flown by the first run
        first = read_meta(out / META)
        meta["resumed"] = first.get("resumed", []) + [{"started": meta["started"], "commit": meta["commit"],
                                                       "flights": len(todo)}]
        meta["started"], meta["commit"] = first["started"], first["commit"]
    (out / META).write_text(json.dumps(meta, indent=2) + "\n")
    specs = [_spec(camp, f, out if keep_logs else None, pin=camp.mode != "run" and workers == 1
                   and not scheduler and cpus >= 2) for f in todo]
    say = (lambda s: print(s, file=sys.stderr)) if progress else (lambda s: None)
    total = len(camp.flights) + len(camp.refused)
    say(f"quadlift sweep: {camp.name}: {total} flights ({len(done)} done before), mode "
        f"{camp.mode}, {'scheduler ' + scheduler if scheduler else f'{workers} local workers'} -> {out}/")
    interrupted = False
    if todo:
        interrupted = _fly_all(specs, rows, results, workers, scheduler, progress, total)
    write_rows(rows, results)
    report = write_report(out)
    counts = _counts(rows)
    line = ", ".join(f"{n} {s}" for s, n in counts.items())
    status = "interrupted" if interrupted else "done"
    code = 130 if interrupted else 1 if counts.get("error") else 0
    return code, [f"sweep: {status}: {len(rows)} of {total} flights: {line or 'none'}",
                  f"wrote {results} and {report}"]


def _spec(camp: Campaign, f: Flight, keep_root: Path | None, pin: bool) -> dict:
    over = camp.overrides(f)
    base, text = camp.base(f)
    words = ["quadlift", "run" if camp.mode == "run" else " ".join(["fly", *FLY_CLOCK[camp.mode]])]
    if drawn := camp.drawn(f):
        words = [_generate_command(*drawn), "&&", *words, _drawn_file(*drawn)]
    elif base:
        words.append(_rel(base))
    words += [f"--set '{k}={toml_literal(v)}'" for k, v in over.items()]
    return {"index": f.index, "key": f.key, "values": f.values, "overrides": over, "mode": camp.mode,
            "mission_text": text, "mission_name": base or f.values.get("mission") or "<defaults>",
            "command": " ".join(words), "pin": pin,
            "keep": str(keep_root / "flights" / f"{f.index:05d}") if keep_root else None}


def _drawn_file(seed: int, k: int) -> str:
    return f"drawn-{seed}-{k}.toml"


def _generate_command(seed: int, k: int) -> str:
    return f"quadlift generate --seed {seed} --draw {k} -o {_drawn_file(seed, k)}"


def refused_rows(camp: Campaign, done: set) -> list[dict]:
    """One row for each drawn mission the checks refused: counted with its reason, not flown."""
    rows = []
    for name, reason in camp.refused:
        key = json.dumps({"values": {"mission": name}, "draw": None}, sort_keys=True)
        if key not in done:
            seed, k = (int(x) for x in name[len("drawn "):].split(":"))
            rows.append({"flight": -1, "key": key, "mission": name, "status": "refused", "reason": reason,
                         "error": None, "command": f"{_generate_command(seed, k)}  # refused"})
    return rows


def _rel(path: str) -> str:
    with contextlib.suppress(ValueError):
        return str(Path(path).relative_to(Path.cwd()))
    return path


def _fly_all(specs, rows, results, workers, scheduler, progress, total) -> bool:
    """Submit, collect, write as rows arrive; True if interrupted (Ctrl-C, SIGTERM)."""
    from distributed import Client, LocalCluster, as_completed

    def on_term(_s, _f):
        raise KeyboardInterrupt

    # SIGINT too: a shell starts background jobs with it ignored, and Ctrl-C must still stop us
    old = {s: signal.signal(s, on_term) for s in (signal.SIGINT, signal.SIGTERM)}
    cluster = None
    t0 = time.monotonic()
    start = len(rows)
    last_write = 0.0
    try:
        if scheduler:
            client = Client(scheduler, timeout="20s")
            # a scheduler without workers would take the flights and never answer
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        else:
            # every socket on loopback (the scheduler's and the workers' HTTP servers included)
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                   worker_dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            client = Client(cluster)
        futures = client.map(flight_task, specs, pure=False)
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as e:  # noqa: BLE001 - a worker that died: the row says so
                    row = {"status": "error", "error": f"{type(e).__name__}: {e}"}
                    row.update({"flight": -1, "key": fut.key})
                rows.append(row)
                now = time.monotonic()
                if now - last_write > 2.0:
                    write_rows(rows, results)
                    last_write = now
                if progress:
                    _progress(len(rows), total, len(rows) - start, len(specs), now - t0)
            return False
        except KeyboardInterrupt:
            client.cancel(futures)
            return True
        finally:
            if progress:
                sys.stderr.write("\n")
            client.close()
    except KeyboardInterrupt:
        return True
    finally:
        if cluster is not None:
            cluster.close()
        for s, handler in old.items():
            signal.signal(s, handler)


def _progress(done, total, new, todo, elapsed) -> None:
    eta = elapsed / new * (todo - new) if new else float("nan")
    frac = done / total if total else 1.0
    sys.stderr.write(f"\r  [{'#' * int(30 * frac):<30}] {done}/{total} flights, "
                     f"{elapsed:.0f} s, ETA {eta:.0f} s ")
    sys.stderr.flush()


def _counts(rows) -> dict:
    counts = {}
    for r in rows:
        s = r.get("status") or "?"
        counts[s] = counts.get(s, 0) + 1
    return dict(sorted(counts.items()))


def _meta(camp: Campaign, workers, scheduler) -> dict:
    return {"name": camp.name, "description": camp.description, "campaign": _rel(camp.source),
            "mission": (f"{len(camp.missions)} drawn missions of the set {camp.generate[0]} "
                        "(quadlift generate; "
                        f"{len(camp.refused)} more refused by the checks)" if camp.generate else
                        ", ".join(_rel(p) if p else "the built-in paper scenario"
                                  for p, _ in camp.missions.values())), "mode": camp.mode,
            "flights": len(camp.flights) + len(camp.refused), "grid": list(camp.grid_keys),
            "random": list(camp.random_keys),
            "cells": list(camp.cell_keys), "pivot": list(camp.pivot), "sets": camp.sets,
            "commit": _commit(),
            "machine": {"host": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version(),
                        "platform": platform.platform()},
            "engine": {"scheduler": scheduler, "workers": None if scheduler else workers},
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _commit() -> str | None:
    git = shutil.which("git")
    if not git:
        return None
    try:
        r = subprocess.run([git, "describe", "--always", "--dirty"], capture_output=True, text=True,
                           cwd=Path(__file__).parent, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout.strip() or None


# ---------------------------------------------------------------------------------------------
# the results file


def write_rows(rows: list[dict], path: Path) -> None:
    """All rows, atomically (a temporary file renamed over the old one)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, list] = {}
    for r in rows:
        for k in r:
            cols.setdefault(k, [])
    for k, col in cols.items():
        col.extend(r.get(k) for r in rows)
    table = pa.table({k: _column(v) for k, v in cols.items()})
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _column(values: list):
    import pyarrow as pa

    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds in one column (a varied key): as text
        return pa.array([None if v is None else json.dumps(v) if not isinstance(v, str) else v
                         for v in values])


class ResultsError(ValueError):
    """A results folder's file that cannot be read as `quadlift sweep` writes it (one line)."""


def read_rows(path: Path) -> list[dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as e:
        raise ResultsError(f"{path}: not a results file of `quadlift sweep` ({e})") from None


#: campaign.json's keys the report and --resume read, with their types (commit: None without git)
META_KEYS = {"name": str, "campaign": str, "mission": str, "mode": str, "flights": int, "cells": list,
             "machine": dict, "started": str, "commit": str | None}
META_OPTIONAL = {"description": str, "pivot": list, "resumed": list}


def read_meta(path: Path) -> dict:
    """DIR/campaign.json, checked for what the report and --resume read."""
    try:
        meta = json.loads(path.read_text())
    except OSError as e:
        raise ResultsError(f"{path}: cannot read ({e.strerror})") from None
    except ValueError as e:  # not UTF-8, not JSON
        raise ResultsError(f"{path}: not JSON ({e})") from None
    if not isinstance(meta, dict):
        raise ResultsError(f"{path}: must be a JSON object (as `quadlift sweep` writes it)")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise ResultsError(f"{path}: missing {', '.join(missing)} (not written by `quadlift sweep`?)")
    for k, kind in {**META_KEYS, **META_OPTIONAL}.items():
        if k in meta and not isinstance(meta[k], kind):
            name = getattr(kind, "__name__", kind)  # str, or str | None
            raise ResultsError(f"{path}: {k}: got {json.dumps(meta[k])}; must be {name}")
    pivot = meta.get("pivot", [])
    if not all(isinstance(c, str) for c in meta["cells"] + pivot) or len(pivot) not in (0, 2):
        raise ResultsError(f"{path}: cells, pivot: must be lists of mission keys (pivot: two or none)")
    if not {"host", "cpus", "python"} <= set(meta["machine"]):
        raise ResultsError(f"{path}: machine: must have host, cpus and python")
    for r in meta.get("resumed", []):
        if not (isinstance(r, dict) and {"started", "commit", "flights"} <= set(r)):
            raise ResultsError(f"{path}: resumed: must be a list of objects with started, commit, flights")
    return meta
