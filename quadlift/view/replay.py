"""A finished flight's rows, from its folder (flight.npz, summary.json), for ``quadlift view DIR``.

The mission drawn is the one flown: flight.npz's ``mission_json``; a log written before it
was stored falls back on summary.json's ``mission_source`` with its seed and mass error.
The phase of each row comes from summary.json's operation timeline.
"""

import json
from pathlib import Path

import numpy as np

from quadlift.mission import MissionError, load_mission, parse_mission
from quadlift.plots import PlotError, load_run

#: the flight-log columns a row needs (quadlift.flightlog); quad_quat is optional (older logs)
ROW_COLUMNS = ("t", "payload_pos", "payload_quat", "payload_ref", "quad_pos", "tension", "desired_dir",
               "gains_payload")


class ReplayError(Exception):
    """A run folder that cannot be replayed; the message names the file and what is wrong."""


def load_flight(folder) -> tuple:
    """(mission, arrays, summary or {}) of a run folder, checked as `quadlift plot` checks it
    (quadlift.plots.load_run: the same one-line errors), with the columns a view draws."""
    try:
        run = load_run(folder)
    except PlotError as e:
        raise ReplayError(str(e)) from None
    arrays, npz = run.data, Path(folder) / "flight.npz"
    if missing := [c for c in ROW_COLUMNS if c not in arrays]:
        raise ReplayError(f"{npz}: missing arrays {', '.join(missing)} (a log older than quadlift view?)")
    return _mission(npz, arrays, run.summary), arrays, run.summary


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
