"""A finished flight's rows, from its folder (flight.npz, summary.json), for ``quadlift view DIR``.

The mission drawn is the one flown: flight.npz's ``mission_json``; a log written before it
was stored falls back on summary.json's ``mission_source`` with its seed and mass error.
The phase of each row comes from summary.json's operation timeline.
"""

import json
import zipfile
from pathlib import Path

import numpy as np

from quadlift.mission import MissionError, load_mission, parse_mission

#: the flight-log columns a row needs (quadlift.flightlog); quad_quat is optional (older logs)
ROW_COLUMNS = ("t", "payload_pos", "payload_quat", "payload_ref", "quad_pos", "tension", "desired_dir",
               "gains_payload")


class ReplayError(Exception):
    """A run folder that cannot be replayed; the message names the file and what is wrong."""


def load_flight(folder) -> tuple:
    """(mission, arrays, summary or {}) of a run folder."""
    folder = Path(folder)
    npz = folder / "flight.npz"
    if not npz.is_file():
        raise ReplayError(f"{folder}: no flight.npz (a run folder of quadlift run, fly or gcs)")
    if not zipfile.is_zipfile(npz):
        raise ReplayError(f"{npz}: not a flight log (not an .npz archive)")
    try:
        with np.load(npz, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as e:
        raise ReplayError(f"{npz}: not a readable flight log ({e})") from None
    if missing := [c for c in ROW_COLUMNS if c not in arrays]:
        raise ReplayError(f"{npz}: not a flight log of quadlift: no {', '.join(missing)}")
    summary = {}
    if (sj := folder / "summary.json").is_file():
        try:
            summary = json.loads(sj.read_text())
        except ValueError as e:
            raise ReplayError(f"{sj}: not JSON ({e})") from None
    return _mission(npz, arrays, summary), arrays, summary


def _mission(npz: Path, arrays: dict, summary: dict):
    if "mission_json" in arrays:
        return parse_mission(json.loads(str(arrays["mission_json"])), str(npz))
    source = summary.get("mission_source")
    if not source:
        raise ReplayError(f"{npz}: holds no mission and there is no summary.json naming it: "
                          "give the mission with --mission")
    try:
        m = load_mission(None if source.startswith("<") else source)
    except MissionError as e:
        raise ReplayError(f"{npz}: holds no mission, and the one summary.json names: {e}") from None
    if (seed := summary.get("seed")) is not None:
        m = m.with_seed(int(seed))
    return m


def phase_at(summary: dict, t: np.ndarray) -> list:
    """The operation's phase at each time (None without an operation)."""
    phases = (summary.get("operation") or {}).get("phases") or []
    out = [None] * len(t)
    for p in phases:
        end = p.get("end_s")
        sel = (t >= p["start_s"]) & (t < (np.inf if end is None else end))
        for k in np.flatnonzero(sel):
            out[k] = p["phase"]
    return out


def rows(arrays: dict, summary: dict):
    """(row, phase) of every log row, oldest first."""
    t = arrays["t"]
    names = [c for c in (*ROW_COLUMNS, "quad_quat") if c in arrays]
    for k, phase in enumerate(phase_at(summary, t)):
        yield {c: arrays[c][k] for c in names}, phase
