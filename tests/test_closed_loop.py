"""Closed-loop outcomes of the paper's mission in process (60 s: start-up and the window before the drop).

Figures measured on the full 100 s mission are in the README; these tests pin what
holds today with the paper's +50% nominal error and gust seed 1.
"""

import numpy as np
import pytest

from quadlift.inprocess import run_mission
from quadlift.mission import PAPER_WINDOWS, load_mission


@pytest.fixture(scope="module")
def flights():
    m = load_mission(None).replace(duration_s=60.0, windows=PAPER_WINDOWS[:1], events=())
    return {kind: run_mission(m, kind) for kind in ("asm", "sm", "fl")}


def before(summary) -> float:
    return summary["windows"][0]["rms_m"]["norm"]


def test_asm_tracks_the_paper_reference_before_the_drop(flights):
    s, _ = flights["asm"]
    assert s["finite"]
    assert before(s) < 0.25  # measured 0.215 m (paper: 0.16 m)
    assert s["slack_events_after_transient"] == 0


def test_constant_gain_baselines_are_far_worse_than_asm(flights):
    asm = before(flights["asm"][0])
    for kind in ("sm", "fl"):
        assert before(flights[kind][0]) > 10 * asm, kind


def test_asm_holds_the_formation_and_a_level_payload(flights):
    _, log = flights["asm"]
    a = log.arrays()
    sel = a["t"] >= 20.0
    roll_err = a["cable_roll"][sel] - a["desired_roll"]
    pitch_err = a["cable_pitch"][sel] - a["desired_pitch"]
    assert np.degrees(np.sqrt(np.mean(roll_err**2 + pitch_err**2))) < 2.5
    assert np.degrees(np.abs(a["payload_euler"][sel][:, :2])).max() < 10.0


def test_payload_gains_adapted_on_the_start_up_error(flights):
    _, log = flights["asm"]
    g = log.arrays()["gains_payload"]
    q0 = load_mission(None).controller.payload.q0
    assert g[-1, 0, 2] > 10 * q0[2]


def test_same_seed_same_flight():
    m = load_mission(None).replace(duration_s=3.0, windows=(), events=())
    a, _ = run_mission(m)
    b, _ = run_mission(m)
    drop = ("wall_s", "realtime_factor")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
