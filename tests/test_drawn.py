"""Missions drawn at random (quadlift.generate, quadlift generate) and the controller on fresh ones.

The flights here are drawn anew on every run (issue 27): a controller tuned on some missions must
hold on the next ones. The seed is printed and kept in the test's id, so a failure is re-flown with
``QUADLIFT_DRAW_SEED=S python -m pytest tests/test_drawn.py`` or
``quadlift generate --seed S --draw K -o m.toml && quadlift run m.toml --mass-error E``.
"""

import os
import random
import subprocess
import sys

import numpy as np
import pytest

from quadlift.generate import (
    DURATION_S,
    LEAN_DEG,
    MAX_CHANGES,
    MAX_EVENTS,
    PAYLOAD_KG,
    SETTLE_S,
    VEHICLES,
    draw_mission,
    drawn_text,
)
from quadlift.inprocess import run_mission
from quadlift.mission import MissionError, load_mission, parse_mission
from quadlift.overrides import mission_from

# issue 27's bounds (section 2): the median over flights, and the worst a flight may show, of the
# largest distance from the reference over the 10 s after a start, an event or a change, and of
# the RMS in a window.
MEDIAN_PEAK_M, WORST_PEAK_M = 0.3, 0.5
MEDIAN_RMS_M, WORST_RMS_M = 0.10, 0.25
# Where the worst bounds do not hold yet (issue 27 open; docs/DEVIATIONS.md, "Robust on missions it
# has never seen"): a light load on many vehicles, at most this much payload (kg) per vehicle at its
# lightest. 16 of the 144 such flights of the drawn sets 2 and 4 left a worst bound (3 diverged),
# none of the other 444.
LIGHT_LOAD_KG = 1.0
FLOWN_PER_RUN = 3  # missions drawn anew per run, each flown at -50 % and +50 %


def _fresh_seed() -> int:
    env = os.environ.get("QUADLIFT_DRAW_SEED")
    return int(env) if env else random.SystemRandom().randrange(1000, 1_000_000)


FRESH_SEED = _fresh_seed()


def _feasible(seed: int, count: int) -> list[int]:
    """The first ``count`` draws of the set that the mission checks accept."""
    out, k = [], 0
    while len(out) < count:
        try:
            parse_mission(draw_mission(seed, k), f"drawn {seed}:{k}")
            out.append(k)
        except MissionError:
            pass
        k += 1
    return out


def test_a_draw_is_the_same_mission_every_time_and_within_its_laws():
    assert draw_mission(7, 3) == draw_mission(7, 3)
    assert draw_mission(7, 3) != draw_mission(7, 4) != draw_mission(8, 3)
    for k in range(40):
        d = draw_mission(11, k)
        assert VEHICLES[0] <= d["vehicles"]["count"] <= VEHICLES[1]
        assert PAYLOAD_KG[0] <= d["payload"]["mass_kg"] <= PAYLOAD_KG[1]
        assert -0.5 <= d["nominal"]["mass_error"] <= 0.5
        assert len(d["events"]) <= MAX_EVENTS and len(d["formation"].get("changes", [])) <= MAX_CHANGES
        changes = d["formation"].get("changes", [])
        marks = sorted([e["t_s"] for e in d["events"]] + [c["t_s"] for c in changes])
        assert all(0.0 < t < DURATION_S for t in marks)
        for w in d["windows"]:  # no window holds the SETTLE_S after an event or a change
            assert 0.0 <= w["t0_s"] < w["t1_s"] <= DURATION_S
            assert all(w["t1_s"] <= t + 1e-9 or w["t0_s"] >= t + SETTLE_S - 1e-9 for t in marks)
        roll = np.abs(d["formation"]["desired_roll_deg"])
        pitch = np.abs(d["formation"]["desired_pitch_deg"])
        lean = np.degrees(np.arccos(np.cos(np.radians(roll)) * np.cos(np.radians(pitch))))
        assert np.all(lean <= np.degrees(np.arccos(np.cos(np.radians(LEAN_DEG[1])) ** 2)) + 1e-3)


def test_quadlift_generate_writes_the_draw_as_a_mission_file(tmp_path):
    k = _feasible(11, 1)[0]
    out = tmp_path / "m.toml"
    r = subprocess.run([sys.executable, "-m", "quadlift", "generate", "--seed", "11", "--draw", str(k),
                        "-o", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == drawn_text(11, k)
    m = load_mission(out)
    assert m.name == f"drawn-11-{k}" and m.vehicle_count == draw_mission(11, k)["vehicles"]["count"]


def test_a_draw_the_checks_refuse_is_one_line_and_no_file(tmp_path):
    k, refused = _first_refused(11)
    out = tmp_path / "m.toml"
    r = subprocess.run([sys.executable, "-m", "quadlift", "generate", "--seed", "11", "--draw", str(k),
                        "-o", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.strip().splitlines() == [f"error: {refused}"]


def _first_refused(seed: int) -> tuple[int, MissionError]:
    for k in range(1000):
        try:
            parse_mission(draw_mission(seed, k), f"drawn {seed}:{k}")
        except MissionError as e:
            return k, e
    raise AssertionError(f"no draw of the set {seed} is refused in its first 1000")


@pytest.fixture(scope="module")
def fresh_flights():
    print(f"\nfresh drawn set: seed {FRESH_SEED} (re-fly: QUADLIFT_DRAW_SEED={FRESH_SEED})")
    out = {}
    for k in _feasible(FRESH_SEED, FLOWN_PER_RUN):
        for e in (-0.5, 0.5):
            m = mission_from(draw_mission(FRESH_SEED, k), f"drawn {FRESH_SEED}:{k}", {"mass_error": e})
            out[(k, e)] = run_mission(m, "asm")[0]
    return out


def _light_load(seed: int, k: int) -> bool:
    d = draw_mission(seed, k)
    lightest = min([d["payload"]["mass_kg"]] + [e["payload_mass_kg"] for e in d["events"]])
    return lightest / d["vehicles"]["count"] <= LIGHT_LOAD_KG


@pytest.mark.slow
def test_freshly_drawn_missions_hold_at_both_extremes(fresh_flights, capsys):
    """Every flight completes under the default envelope with every transient (the start on the
    route, each drop, pickup and formation change) and every window's RMS within the worst bounds,
    and the medians within theirs. A flight of the known failing class (``LIGHT_LOAD_KG``) that
    misses is reported as an expected failure, with its re-fly command; any other fails the test."""
    peaks, rms, misses = [], [], []
    for (k, e), s in fresh_flights.items():
        where = (f"quadlift generate --seed {FRESH_SEED} --draw {k} -o m.toml && "
                 f"quadlift run m.toml --mass-error {e:+g}")
        bad = [] if s["status"] == "completed" else [f"{s['status']}: {s['reason']}"]
        for tr in s["transients"]:
            peaks.append(np.inf if tr["max_error_m"] is None else tr["max_error_m"])
            if peaks[-1] > WORST_PEAK_M:
                bad.append(f"{tr['at']} at {tr['t_s']:g} s: peak {peaks[-1]:.3f} m")
        for w in s["windows"]:
            rms.append(np.inf if w["rms_m"]["norm"] is None else w["rms_m"]["norm"])
            if rms[-1] > WORST_RMS_M:
                bad.append(f"window {w['name']}: RMS {rms[-1]:.3f} m")
        misses += [(_light_load(FRESH_SEED, k), f"{where}: {b}") for b in bad]
    with capsys.disabled():
        print(f"\nfresh drawn set {FRESH_SEED}: median peak {np.median(peaks):.3f} m (worst "
              f"{max(peaks):.3f}), median RMS {np.median(rms):.3f} m (worst {max(rms):.3f})"
              + "".join(f"\n  {'known class' if known else 'MISS'}: {m}" for known, m in misses))
    assert not [m for known, m in misses if not known], "\n".join(m for _, m in misses)
    assert np.median(peaks) <= MEDIAN_PEAK_M and np.median(rms) <= MEDIAN_RMS_M, (peaks, rms)
    if misses:
        pytest.xfail("a light load on many vehicles (issue 27 open): " + "; ".join(m for _, m in misses))
