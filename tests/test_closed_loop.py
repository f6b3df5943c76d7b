"""Closed-loop outcomes of the paper's mission in process, asserted at the bounds we measured.

The default case is the paper's +50 % nominal error with gust seed 1 (the full 100 s,
the payload drop included); -50 % is flown too, and gust seed 2 of both signs (the
seed whose after-drop error was worst before the bias and feedforward-mass changes:
0.30 / 0.34 m). Five seeds of both signs are in docs/RESULTS.md; these tests pin
what holds here, with margin.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from quadlift.commands.run import PAPER_BASELINE, mission_for
from quadlift.inprocess import run_mission
from quadlift.mission import PAPER_WINDOWS, load_mission

ROOT = Path(__file__).resolve().parent.parent

CASES = [(0.5, 1), (-0.5, 1), (0.5, 2), (-0.5, 2)]  # (nominal mass error, gust seed)


@pytest.fixture(scope="module")
def flights():
    return {c: run_mission(mission_for(None, *c), "asm") for c in CASES}


@pytest.fixture(scope="module")
def asm_flights(flights):
    """Seed 1 of both signs, by mass error."""
    return {e: flights[(e, 1)] for e in (0.5, -0.5)}


@pytest.fixture(scope="module")
def baselines():
    """The paper's SM and FL as it prints them (PAPER_BASELINE: its gains 0.1, its raw start)."""
    m = mission_for(None, sets=PAPER_BASELINE).replace(duration_s=60.0, windows=PAPER_WINDOWS[:1], events=())
    return {kind: run_mission(m, kind)[0] for kind in ("sm", "fl")}


def window(summary, name) -> float:
    return next(w for w in summary["windows"] if w["name"] == name)["rms_m"]["norm"]


@pytest.mark.parametrize("case", CASES)
def test_asm_tracks_within_20_cm_before_and_after_the_drop(flights, case):
    s, _ = flights[case]
    assert s["finite"]
    # measured: +50 % seed 1 0.036 / 0.083 m, seed 2 0.052 / 0.077 m; -50 % seed 1 0.074 /
    # 0.101 m, seed 2 0.099 / 0.100 m (paper: 0.16 / 0.15; criterion 0.20 in both windows)
    assert window(s, "before") <= 0.20
    assert window(s, "after") <= 0.20


@pytest.mark.parametrize("e", [0.5, -0.5])
def test_cables_stay_taut_before_the_drop(asm_flights, e):
    _, log = asm_flights[e]
    a = log.arrays()
    t, ten = a["t"], a["tension"]
    assert ten[(t >= 10.0) & (t <= 60.0)].min() > 5.0  # measured >= 24 N
    # After the drop (2.5 kg hanging on four cables, 10 N payload gusts) cables do go slack
    # at times: measured 2.3 s (+50 %) and 1.2 s (-50 %) of the 30 s window (3.7 s and 1.2 s
    # without the tilt's disturbance correction; the fixed formation: 3.7 s and 0.7 s; 10.7 s and
    # 2.3 s before the formation's commanded-acceleration feedforward and the slack-cable hold;
    # perfect rejection of these gusts with the fixed formation would need 0.44 s).
    # With the payload loop's gains that hold from the first second (docs/DEVIATIONS.md, "Robust on
    # missions it has never seen") 4.5 s (+50 %) and 0.8 s (-50 %): seeds 1-10 median / worst
    # 3.8 / 6.5 s and 0 / 1.1 s, were 1.6 / 3.0 s and 0 / 0.9 s.
    slack_after = np.mean(ten[t >= 70.0].min(axis=1) <= 0.0) * 30.0
    assert slack_after < (5.0 if e > 0 else 1.5)


@pytest.mark.parametrize("e", [0.5, -0.5])
def test_asm_holds_the_formation_and_a_level_payload(asm_flights, e):
    _, log = asm_flights[e]
    a = log.arrays()
    sel = a["t"] >= 20.0
    # against the desired angles commanded each tick (the tilting formation turns them)
    roll_err = a["cable_roll"][sel] - a["cable_roll_d"][sel]
    pitch_err = a["cable_pitch"][sel] - a["cable_pitch_d"][sel]
    # measured 1.49 deg (+50 %), 1.63 deg (-50 %); the fixed formation 1.52 / 1.62 (against
    # the mission's static angles, which ignore the heading filter: 1.88 / 1.70)
    assert np.degrees(np.sqrt(np.mean(roll_err**2 + pitch_err**2))) < 2.0
    # the payload stays level: measured largest roll/pitch after 20 s 4.3 / 3.1 deg before the
    # drop and 17.9 / 12.8 deg after it (+50 % / -50 %, at 87.4 s / 75.8 s): the 2.5 kg payload,
    # with half the inertia, tilts under the same cable-tension swings the 12 kg one barely feels.
    # After the drop the bound was 16 deg on one flight of the earlier design (14.7 deg); the
    # payload loop's gains that hold from the first second swing the tensions more after it:
    # seeds 1-10, +50 %, median / worst 14.3 / 17.9 deg (was 13.3 / 15.5), -50 % 12.3 / 15.8 (was
    # 12.9 / 15.0) (docs/DEVIATIONS.md, "What it cost").
    tilt = np.degrees(np.abs(a["payload_euler"][:, :2])).max(axis=1)
    assert tilt[sel & (a["t"] < 60.0)].max() < 5.0 and tilt[sel].max() < 20.0


@pytest.mark.parametrize("e", [0.5, -0.5])
def test_payload_gains_never_fall_below_where_they_start_and_rise_after_the_drop(asm_flights, e):
    """They start where the loop holds (q0, k0: docs/DEVIATIONS.md, "Robust on missions it has never
    seen"), not where the paper's 16 m climb used to pump them; Remark 5's floor holds them there,
    and the drop raises them."""
    _, log = asm_flights[e]
    a = log.arrays()
    t, g = a["t"], a["gains_payload"]
    law = load_mission(None).controller.payload
    assert np.all(g[:, 0] >= np.asarray(law.q0)) and np.all(g[:, 1] >= np.asarray(law.k0))
    before = g[np.searchsorted(t, 59.9), 0]
    after = g[t > 60.0, 0].max(axis=0)
    # measured x1.22, x1.06 (+50 %), x1.23, x1.15 (-50 %)
    assert np.all(after[:2] > before[:2] * 1.05)


def test_constant_gain_baselines_are_far_worse_than_asm(asm_flights, baselines):
    asm = window(asm_flights[0.5][0], "before")
    for kind in ("sm", "fl"):
        assert window(baselines[kind], "before") > 10 * asm, kind  # measured > 1000x


def test_tensions_equalise_when_nothing_asks_them_to_differ():
    # The paper's trajectory accelerates the payload sideways (up to 0.47 m/s^2) and the
    # gusts push it: with the fixed formation both need unequal tensions (a 26 % median
    # spread for the reference alone). Hovering without wind they converge to equal.
    m = load_mission(None)
    m = m.replace(duration_s=40.0, events=(), windows=(),
                  wind=dataclasses.replace(m.wind, enabled=False),
                  reference=dataclasses.replace(m.reference, kind="hover"))
    _, log = run_mission(m)
    a = log.arrays()
    ten = a["tension"][a["t"] >= 25.0]
    spread = (ten.max(axis=1) - ten.min(axis=1)) / ten.mean(axis=1)
    assert spread.max() < 0.02  # measured 0.3 %


def test_same_seed_same_flight():
    m = load_mission(None).replace(duration_s=3.0, windows=(), events=())
    a, _ = run_mission(m)
    b, _ = run_mission(m)
    drop = ("wall_s", "realtime_factor")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}


def _circle_without_wind(tilt: bool):
    """True parameters, no wind, no drop: the payload circles at 1.18 m/s^2 (r 3 m, 10 s).

    ``tilt`` switches the tilting formation (``controller.formation_tilt``) on or off.
    """
    m = load_mission(None)
    w = 2.0 * np.pi / 10.0
    m = m.replace(duration_s=40.0, events=(), windows=(),
                  nominal=dataclasses.replace(m.nominal, mass_error=0.0),
                  wind=dataclasses.replace(m.wind, enabled=False),
                  reference=dataclasses.replace(m.reference, kind="circle", center_m=(0.0, 0.0, 15.0),
                                                radius_m=3.0, period_s=10.0),
                  initial=dataclasses.replace(m.initial, payload_position_m=(3.0, 0.0, 15.0),
                                              payload_velocity_m_s=(0.0, 3.0 * w, 0.0)),
                  controller=dataclasses.replace(m.controller, formation_tilt=tilt))
    _, log = run_mission(m)
    a = log.arrays()
    sel = a["t"] >= 25.0
    ten = a["tension"][sel]
    return m, a, sel, (ten.max(axis=1) - ten.min(axis=1)) / ten.mean(axis=1)


def test_a_tilted_formation_carries_a_sideways_acceleration_with_equal_tensions():
    # The fixed square formation makes the centripetal force (1.18 m/s^2) by tension
    # differences: its spread is about the closed-form one for m_P (r'' - g) (with the
    # payload's heading as flown); tilting the formation's axis onto r'' - g (6.9 deg)
    # lets the tensions be (near) equal.
    from quadlift.control.allocation import closed_form_tensions
    from quadlift.geometry import cable_directions
    from quadlift.reference import reference_track

    m, a, sel, fixed = _circle_without_wind(False)
    acc = reference_track(m.reference, a["t"][sel])[2]
    d = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad)
    closed = []
    for acc_k, yaw in zip(acc, a["payload_euler"][sel][:, 2], strict=True):
        c, s = np.cos(yaw), np.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        f = closed_form_tensions(rz @ d, m.payload.mass_kg * (acc_k + [0.0, 0.0, m.gravity_m_s2]))
        closed.append((f.max() - f.min()) / f.mean())
    closed = np.median(closed)
    assert 0.55 < closed < 0.75  # 0.645
    assert abs(np.median(fixed) - closed) < 0.2 * closed  # measured 0.572
    _, _, _, tilted = _circle_without_wind(True)
    assert np.median(tilted) < 0.04  # measured 0.023 (9 % without the filter's lead, 13 % with
    assert tilted.max() < 0.05  # the level attachment points untilted); max 0.030


@pytest.mark.parametrize("e", [0.5, -0.5])
def test_taking_over_a_hovering_fleet_does_not_bump_the_payload(e):
    # at rest on its own reference with 50 % wrong nominal masses: the ASM loops start from the
    # load the vehicles carry (GroundController.engage), so the payload stays put; started from
    # the nominal masses alone (the SM baseline keeps that start) it climbs or falls metres
    from quadlift.overrides import mission_with, parse_assignment

    sets = {"mass_error": e, "duration_s": 10.5, "windows": [], "wind.enabled": False,
            "safety.startup_error_m": 50.0, "safety.payload_error_m": 50.0}
    for kind, bound in (("asm", 0.05), ("sm", None)):
        _, log = run_mission(mission_with(ROOT / "missions" / "hover.toml", {
            **sets, **({} if kind == "asm" else dict(parse_assignment(a) for a in PAPER_BASELINE))}), kind)
        worst = np.linalg.norm(log.fast_error()[1], axis=1).max()
        if bound is None:
            assert worst > 1.0, worst  # the bump the hand-over removes
        else:
            assert worst < bound, worst
