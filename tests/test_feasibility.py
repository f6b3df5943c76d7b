"""What the gusts demand of the cables (quadlift.feasibility): closed forms and the command."""

import dataclasses
import json

import numpy as np
import pytest
from quadlift.sim.wind import gusts_for

from quadlift.cli import main
from quadlift.feasibility import cable_demand, demand_series, outside_cone, summarize_demand
from quadlift.geometry import cable_directions
from quadlift.mission import load_mission

DEG = np.pi / 180.0
# the paper's square: phi_C = (+25, -25, -25, +25), theta_C = (+25, +25, -25, -25) deg
D = cable_directions(np.array([25, -25, -25, 25]) * DEG, np.array([25, 25, -25, -25]) * DEG)
ATTACH = np.array([[0.5, -0.5, 0.5], [0.5, 0.5, 0.5], [-0.5, 0.5, 0.5], [-0.5, -0.5, 0.5]])
LAYOUT = ATTACH + 2.5 * D.T
W = 2.5 * 9.81  # the dropped payload's weight, N


def demand(forces, max_tilt=25 * DEG, dt=0.005):
    return cable_demand(np.atleast_2d(forces), D, LAYOUT, max_tilt, 5.0, 400.0, dt)


def test_fixed_square_spread_is_the_closed_form_of_a_sideways_force():
    # D D^T is diagonal for the symmetric square, so the min-norm tensions are
    # T_i = n_iy F_y / sum n_y^2 + n_iz W / sum n_z^2
    fy = 3.0
    t = D[1] * fy / np.sum(D[1] ** 2) + D[2] * W / np.sum(D[2] ** 2)
    expected = (t.max() - t.min()) / t.mean()
    d = demand([0.0, fy, W])
    assert d["spread_fixed"][0] == pytest.approx(expected, rel=1e-6)
    assert expected > 0.4  # 3 N sideways on the 24.5 N payload: 48 %, far from 10 %
    assert not d["slack_fixed"][0] and not d["bounds_fixed"][0]


def test_tilting_formation_shares_any_force_within_its_tilt_equally():
    for f in ([0.0, 3.0, W], [-8.0, 5.0, W], [4.0, -5.0, 0.8 * W]):
        d = demand(f)
        assert d["spread_tilted"][0] < 1e-9
        assert d["spread_fixed"][0] > 0.1


def test_force_beyond_the_cone_forces_a_slack_cable_unless_the_formation_tilts():
    # the square's cone reaches atan(n_x / n_z) = 25 deg toward +x; 45 deg is outside it,
    # and 20 deg from the axis of a formation tilted by 25 deg (inside)
    f = W * np.array([np.tan(45 * DEG), 0.0, 1.0])
    assert outside_cone(D, f)
    d = demand(f)
    assert d["slack_fixed"][0] and not d["slack_tilted"][0]
    # beyond the tilt bound the tilted formation is left with the rest of the angle
    d = demand(W * np.array([np.tan(70 * DEG), 0.0, 1.0]))
    assert d["slack_tilted"][0] and d["bounds_tilted"][0]


def test_turning_with_the_force_takes_the_centripetal_acceleration():
    # F turning about y at omega: the layout rotates rigidly, |a| = omega^2 * distance from the axis
    omega, dt = 0.3, 0.005  # up to 17 deg, inside the 25 deg bound
    ang = omega * np.arange(200) * dt
    forces = np.stack([W * np.sin(ang), np.zeros_like(ang), W * np.cos(ang)], axis=1)
    d = demand(forces, dt=dt)
    radius = np.hypot(LAYOUT[:, 0], LAYOUT[:, 2]).max()
    assert d["rel_acc"][1:-1] == pytest.approx(omega**2 * radius, rel=1e-4)
    assert d["tilt_deg"][-1] == pytest.approx(np.degrees(ang[-1]))


def test_calm_paper_mission_needs_no_slack_and_the_tilt_shares_it_equally(repo_root):
    m = load_mission(repo_root / "missions" / "paper.toml")
    m = m.replace(wind=dataclasses.replace(m.wind, enabled=False))
    out = summarize_demand(m, demand_series(m, gusts_for(m), rate_hz=50.0))
    assert [w["name"] for w in out["windows"]] == ["before", "after"]
    for w in out["windows"]:
        assert w["spread_median"]["tilted"] < 1e-9
        assert w["forced_slack_s"] == {"fixed": 0.0, "tilted": 0.0}
        assert np.isfinite(w["rel_acc_p95_m_s2"])  # the drop's step is left out
        assert w["rel_acc_over_limit_s"] == 0.0
    # the trajectory's own 0.4-0.5 m/s^2 alone spreads the fixed square's tensions
    assert out["windows"][0]["spread_median"]["fixed"] > 0.1


def test_demand_command_prints_and_writes_json(repo_root, tmp_path, capsys):
    out, png = tmp_path / "demand.json", tmp_path / "demand.png"
    mission = str(repo_root / "missions" / "hover.toml")
    assert main(["demand", mission, "--seed", "3", "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "| 3 | hover 5-30 s |" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = json.loads(out.read_text())
    assert rows[0]["seed"] == 3 and rows[0]["windows"][0]["name"] == "hover"


def test_demand_command_rejects_a_missing_mission(tmp_path, capsys):
    assert main(["demand", str(tmp_path / "nope.toml")]) == 2
    assert capsys.readouterr().err.strip() == f"error: {tmp_path / 'nope.toml'}: file not found"
