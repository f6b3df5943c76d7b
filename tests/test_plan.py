"""QGroundControl .plan files to and from mission files (`quadlift plan`, quadlift.plan, quadlift.route).

tests/data/qgc_route.plan is a plan in the format QGroundControl 4 writes (version 1, SimpleItems,
frame 3 altitudes over PX4 SITL's home): take-off to 8 m, four waypoints (a 5 s hold on the second,
1.5 m/s from the third on), land at (4, -4) m east/north of home.
"""

import json
import math

import numpy as np
import pytest

from quadlift.mission import load_mission
from quadlift.reference import reference_track
from quadlift.route import PEAK_ACCEL, PEAK_SPEED, leg_time
from tests.sitl_proc import ROOT
from tests.test_cli_bad_input import error_line, quadlift, quadlift_here

PLAN = ROOT / "tests" / "data" / "qgc_route.plan"
POINTS = [(0, 0, 8), (0, 6, 8), (6, 6, 8), (6, 6, 8), (6, -2, 10), (0, -3, 8)]  # ENU, the hold twice


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "route.toml"
    r = quadlift("plan", "import", PLAN, "-o", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {out}: 7 items -> 6 route points over "), r.stdout
    return out


def test_a_qgroundcontrol_plan_imports_as_the_route_it_draws(imported):
    m = load_mission(imported)
    assert m.initial.on_ground and m.operation.enabled and m.reference.kind == "waypoints"
    assert np.allclose(m.reference.points_m, POINTS, atol=1e-6)
    assert np.allclose(m.operation.setdown_m, (4.0, -4.0), atol=1e-6)
    assert tuple(m.initial.payload_position_m) == (0.0, 0.0, 0.5)  # resting at home
    # the time law: 1.0 m/s and 0.5 m/s^2 until the DO_CHANGE_SPEED to 1.5 m/s before the third leg
    speeds = [1.0, 1.0, None, 1.5, 1.5]
    t = m.reference.times_s
    for k, v in enumerate(speeds):
        want = 5.0 if v is None else leg_time(math.dist(POINTS[k], POINTS[k + 1]), v, 0.5)
        assert t[k + 1] - t[k] == pytest.approx(want, rel=1e-9), k
    assert m.operation.climb_s == pytest.approx(leg_time(8.0 - 0.55, 1.0, 0.5), rel=1e-9)
    assert m.operation.route_s == pytest.approx(t[-1], rel=1e-12)
    # flown, the path keeps to the limits, and reaches them: 1.0 then 1.5 m/s, 0.5 m/s^2
    tt = np.linspace(0.0, t[-1], 20001)
    _, v, a = reference_track(m.reference, tt)
    speed, accel = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    assert speed.max() == pytest.approx(1.5, rel=1e-3)
    assert speed[tt < t[2]].max() == pytest.approx(1.0, rel=1e-3)
    assert accel.max() <= 0.5 * (1 + 1e-3) and accel.max() == pytest.approx(0.5, rel=1e-2)
    assert PEAK_SPEED == 1.875 and PEAK_ACCEL == pytest.approx(5.7735, rel=1e-4)


def test_export_then_import_gives_the_same_mission(imported, tmp_path):
    plan = tmp_path / "back.plan"
    r = quadlift("plan", "export", imported, "-o", plan)
    assert r.returncode == 0 and r.stdout == f"wrote {plan}: 8 items from {imported}\n", r.stderr
    doc = json.loads(plan.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    items = doc["mission"]["items"]
    assert [i["command"] for i in items] == [178, 22, 16, 16, 178, 16, 16, 21]
    assert items[3]["params"][0] == 5.0  # the hold, on its waypoint
    assert all(i["type"] == "SimpleItem" and len(i["params"]) == 7 for i in items)
    again = tmp_path / "again.toml"
    assert quadlift("plan", "import", plan, "-o", again).returncode == 0
    a, b = load_mission(imported).to_dict(), load_mission(again).to_dict()
    for d in (a, b):
        d.pop("name"), d.pop("description")
    assert _close(a, b)


def _close(a, b) -> bool:
    """Equal but for the last bits of floats that went through latitude, longitude and speeds."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9)
        return True
    assert a == b
    return True


def test_an_imported_plan_flies_and_sets_the_payload_down_where_it_lands(imported, tmp_path):
    """In process, the paper's gusts and +50 % nominal masses: every phase done, each waypoint
    passed within the plan's 0.3 m acceptance radius, the payload down within 0.3 m of (4, -4)."""
    r = quadlift("run", imported, "--quiet", "--out", tmp_path / "fly", timeout=300)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    s = json.loads((tmp_path / "fly" / "summary.json").read_text())
    assert all(p["outcome"] == "completed" for p in s["operation"]["phases"])
    assert s["operation"]["touchdown"]["payload_m_s"] <= 0.5
    p = np.load(tmp_path / "fly" / "flight.npz")["payload_pos"]
    for w in POINTS[1:]:
        assert np.linalg.norm(p - w, axis=1).min() < 0.3, w
    assert np.linalg.norm(p[-1, :2] - (4.0, -4.0)) < 0.3 and abs(p[-1, 2] - 0.5) < 0.01


def _plan(tmp_path, items, **mission):
    doc = json.loads(PLAN.read_text())
    doc["mission"]["items"] = items
    doc["mission"].update(mission)
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    return path


def _items():
    return json.loads(PLAN.read_text())["mission"]["items"]


def test_bad_plans_are_one_line_errors_naming_the_item(tmp_path):
    out = tmp_path / "m.toml"
    servo = {**_items()[1], "command": 183, "frame": 2}
    cases = [
        (_items()[:3] + [servo] + _items()[3:],
         "item 3 (MAV_CMD_DO_SET_SERVO): not supported; supported: MAV_CMD_DO_CHANGE_SPEED, "
         "MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_TAKEOFF, "
         "MAV_CMD_NAV_WAYPOINT"),
        (_items()[1:], "item 0 (MAV_CMD_NAV_WAYPOINT) comes before NAV_TAKEOFF: the payload starts on "
                       "the ground, the route starts with a NAV_TAKEOFF"),
        (_items() + [_items()[1]], "item 7 (MAV_CMD_NAV_WAYPOINT) follows the NAV_LAND that sets the "
                                   "payload down: nothing flies after it"),
        (_items()[:-1], "the route must end with NAV_LAND or NAV_RETURN_TO_LAUNCH (the payload is set down)"),
        ([{"type": "ComplexItem", "complexItemType": "survey"}], "item 0: a 'survey' item is not "
                                                                 "supported (only SimpleItem)"),
        ([{**_items()[0], "params": [0, 0, 0]}], "item 0: params must be a list of 7"),
        ([{**_items()[0], "params": [0, 0, 0, None, 47.4, 8.5, "high"]}],
         "item 0: param7 is 'high', not a number"),
    ]
    for items, message in cases:
        path = _plan(tmp_path, items)
        assert error_line(quadlift_here("plan", "import", path, "-o", out)) == f"error: {path}: {message}"
    path = _plan(tmp_path, _items(), plannedHomePosition=[47.4, 8.5])
    assert error_line(quadlift_here("plan", "import", path, "-o", out)) == \
        f"error: {path}: mission.plannedHomePosition is [47.4, 8.5], not [lat, lon, alt]"
    path.write_text('{"fileType": "Plan", "version": 2}')
    assert error_line(quadlift_here("plan", "import", path, "-o", out)) == \
        f"error: {path}: plan version 2; only version 1 is read"
    path.write_text("{")
    line = error_line(quadlift_here("plan", "import", path, "-o", out))
    assert line.startswith(f"error: {path}: not JSON ("), line
    assert error_line(quadlift_here("plan", "import", tmp_path / "none.plan", "-o", out)) == \
        f"error: {tmp_path / 'none.plan'}: cannot read (No such file or directory)"
    assert error_line(quadlift_here("plan", "import", PLAN, "-o", out, "--accel", "3")) == \
        "error: --accel: got 3; must be > 0 and <= 2.29"
    assert error_line(quadlift_here("plan", "import", PLAN, "-o", out, "--speed", "nan")) == \
        "error: --speed: got nan; must be > 0 and <= 10.00"
    assert error_line(quadlift_here("plan", "import", PLAN, "-o", tmp_path / "no" / "m.toml")) == \
        f"error: --out: directory of {tmp_path / 'no' / 'm.toml'} does not exist"
    assert not out.exists()


def test_a_mission_that_flies_no_route_from_the_ground_is_not_exported(tmp_path):
    paper = ROOT / "missions" / "paper.toml"
    assert error_line(quadlift_here("plan", "export", paper, "-o", tmp_path / "p.plan")) == \
        (f"error: {paper}: not an operation from the ground ([initial] on_ground and [operation]): "
         "a plan starts with a take-off")
    lift = ROOT / "missions" / "lift.toml"
    assert error_line(quadlift_here("plan", "export", lift, "-o", tmp_path / "p.plan")) == \
        f"error: {lift}: reference kind 'paper'; a plan holds waypoints ([reference] kind = \"waypoints\")"
    assert not (tmp_path / "p.plan").exists()
