"""The mission's [[faults]] (quadlift.mission.Fault, sim/faults.py): parsed with one-line errors,
flown in process (motors and cables) and through MAVLink (every kind, via the vehicles' failure
injection), with closed-loop outcomes."""

import json

import numpy as np
import pytest
from quadlift.sim.faults import FaultSchedule

from quadlift.inprocess import InProcessError, run_mission
from quadlift.mission import MissionError, parse_mission
from quadlift.overrides import mission_with
from tests.test_gcs import fly, short_paper


def test_the_schedule_gives_each_edge_once_in_time_order():
    m = parse_mission({"faults": [{"t_s": 5.0, "vehicle": 1, "kind": "motor_off", "duration_s": 2.0},
                                  {"t_s": 6.0, "vehicle": 2, "kind": "cable_cut"}]}, "t")
    s = FaultSchedule(m.faults)
    assert s.due(4_999_999) == []
    assert [(a, f.kind) for a, f in s.due(6_000_000)] == [(True, "motor_off"), (True, "cable_cut")]
    assert [(a, f.kind) for a, f in s.due(7_000_000)] == [(False, "motor_off")]
    assert s.due(99_000_000) == []


@pytest.mark.parametrize("fault, message", [
    ({"t_s": 5.0, "vehicle": 0, "kind": "motor_off"}, "faults[0].vehicle: got 0; must be a vehicle, 1..4"),
    ({"t_s": 5.0, "vehicle": 1, "kind": "motor_off", "motor": 5},
     "faults[0].motor: got 5; must be a motor, 1..4"),
    ({"t_s": 500.0, "vehicle": 1, "kind": "motor_off"},
     "faults[0].t_s: got 500.0; must be within [0, duration_s = 100]"),
    ({"t_s": 5.0, "vehicle": 1, "kind": "cable_cut", "duration_s": 1.0},
     "faults[0].duration_s: a cut cable stays cut: leave duration_s out"),
    ({"vehicle": 1, "kind": "motor_off"},
     "faults[0].t_s: missing; every [[faults]] entry needs t_s, vehicle and kind"),
])
def test_a_bad_fault_is_refused_in_one_line(fault, message):
    with pytest.raises(MissionError) as e:
        parse_mission({"faults": [fault]}, "t")
    assert str(e.value) == f"t: {message}"


def test_a_degraded_motor_flies_on_within_twice_the_nominal_rms():
    """Issue 17: one motor of four at 50 % thrust from t = 30 s, in process, +50 %, seed 1."""
    nominal, _ = run_mission(mission_with("missions/paper.toml", {}))
    s, _ = run_mission(mission_with("missions/paper.toml", {"faults": [
        {"t_s": 30.0, "vehicle": 2, "kind": "motor_degraded", "motor": 1}]}))
    assert s["status"] == "completed" and s["faults"][0]["kind"] == "motor_degraded"
    for w, w0 in zip(s["windows"], nominal["windows"], strict=True):
        assert w["rms_m"]["norm"] <= 2.0 * w0["rms_m"]["norm"], (w, w0)


def test_four_vehicles_losing_one_end_the_flight_lost_saying_why():
    """missions/paper.toml: 3 cables cannot hold the paper's payload still (its centre lies on
    the diagonal of the three attachments left), so the flight ends lost, not a success."""
    s, log = run_mission(mission_with("missions/paper.toml", {"faults": [
        {"t_s": 20.0, "vehicle": 3, "kind": "motor_off", "motor": 2}]}))
    assert s["status"] == "lost", s
    assert s["reason"].startswith("vehicle 3 stopped flying its setpoints at t = "), s["reason"]
    assert 20.0 < s["lost_vehicles"][0]["t_s"] <= 20.5  # issue 28: a motor off found within 0.5 s
    assert "the 3 cables left cannot hold the payload still" in s["reason"]
    assert [e["released"] for e in s["lost_vehicles"]] == [False]


@pytest.mark.parametrize("mass_error", [0.5, -0.5])
def test_six_vehicles_release_a_failed_one_and_the_other_five_fly_on(mass_error):
    """missions/hexa.toml, one motor of vehicle 2 off at 30 s: detected within 0.4 s, its cable
    released, and the five others keep the payload within 1 m of its reference, the 20 s after
    the release within 20 % of the same flight's RMS without the failure."""
    fault = {"faults": [{"t_s": 30.0, "vehicle": 2, "kind": "motor_off"}], "mass_error": mass_error}
    s, log = run_mission(mission_with("missions/hexa.toml", fault))
    nominal, nlog = run_mission(mission_with("missions/hexa.toml", {"mass_error": mass_error}))
    assert s["status"] == "completed", s["reason"]
    (lost,) = s["lost_vehicles"]
    assert lost["vehicle"] == 2 and lost["released"] and 30.0 < lost["t_s"] < 30.4, lost

    def after(lg):
        a = lg.arrays()
        t, e = a["t"], np.linalg.norm(a["payload_pos"] - a["payload_ref"], axis=1)
        k = (t >= lost["t_s"]) & (t < lost["t_s"] + 20.0)
        return float(np.sqrt(np.mean(e[k] ** 2))), float(e[t >= 30.0].max())

    (rms, worst), (rms0, _) = after(log), after(nlog)
    assert worst < 1.0 and rms <= 1.2 * rms0, (rms, worst, rms0)


def test_a_cut_cable_pulls_no_more():
    cut = [{"t_s": 20.0, "vehicle": 1, "kind": "cable_cut"}]
    s, log = run_mission(mission_with("missions/paper.toml", {"duration_s": 30.0, "windows": [], "events": [],
                                                              "faults": cut}))
    a = log.arrays()
    after, before = a["t"] > 20.05, (a["t"] > 15.0) & (a["t"] < 20.0)
    assert np.all(a["tension"][after, 0] == 0.0) and np.all(a["tension"][before, 0] > 0.0)


def test_link_faults_are_refused_in_process():
    m = mission_with("missions/paper.toml", {"faults": [{"t_s": 20.0, "vehicle": 1, "kind": "position_off"}]})
    with pytest.raises(InProcessError, match=r"faults\[0\]\.kind: position_off is a fault of a vehicle's "
                       r"MAVLink telemetry or link, which the in-process run does not have: fly it with "
                       r"quadlift fly$"):
        run_mission(m)


def test_scheduled_faults_through_mavlink_are_said_and_recorded(tmp_path):
    """Lockstep: a degraded motor from 4 s and vehicle 2's position stream stuck for 0.3 s (under
    the station's 0.5 s stale bound): the vehicles say so, the station relays it, the flight
    completes, and sitl_summary.json records each edge at its sim time."""
    text = short_paper(tmp_path, duration=10.0).read_text() + (
        '\n[[faults]]\nt_s = 4.0\nvehicle = 1\nkind = "motor_degraded"\nmotor = 2\n'
        '\n[[faults]]\nt_s = 6.0\nvehicle = 2\nkind = "position_stuck"\nduration_s = 0.3\n')
    mission = tmp_path / "faults.toml"
    mission.write_text(text)
    r = fly(mission, tmp_path / "out", "--lockstep", offset=1900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "vehicle 1 says: Failure injected: motor 2 degraded" in r.stderr
    assert "vehicle 2 says: Failure injected: position stuck" in r.stderr
    assert "vehicle 2 says: Failure cleared: position ok" in r.stderr
    faults = json.loads((tmp_path / "out" / "sitl_summary.json").read_text())["faults"]
    assert [(f["vehicle"], f["unit"], f["type"], round(f["t_s"], 3)) for f in faults] == [
        (1, "motor", "degraded", 4.0), (2, "position", "stuck", 6.0), (2, "position", "ok", 6.3)]


def test_through_mavlink_the_station_releases_a_failed_vehicle_or_holds_the_fleet(tmp_path):
    """`quadlift fly --lockstep`: on missions/hexa.toml the station sends vehicle 2 the gripper
    release (the simulator cuts its cable) and a forced disarm, and the flight completes with
    its numbers as in process; on missions/paper.toml it holds the fleet: lost, exit 3."""
    motor_off = "faults=[{t_s = 30.0, kind = \"motor_off\", vehicle = 2}]"
    r = fly("missions/hexa.toml", tmp_path / "hexa", "--lockstep", "--set", motor_off, offset=730)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "status: completed", r.stdout + r.stderr
    assert "vehicle 2 says: Gripper released: cable let go" in r.stderr, r.stderr[-2000:]
    s = json.loads((tmp_path / "hexa" / "summary.json").read_text())
    (lost,) = s["lost_vehicles"]
    assert lost["released"] and 30.0 < lost["t_s"] < 30.4
    crashes = s["sim"]["crashes"]
    assert crashes and all(c["released"] and c["body"] == "vehicle 2" for c in crashes), crashes
    inproc, _ = run_mission(mission_with("missions/hexa.toml", {"faults": [
        {"t_s": 30.0, "vehicle": 2, "kind": "motor_off"}]}))
    assert abs(s["windows"][0]["rms_m"]["norm"] - inproc["windows"][0]["rms_m"]["norm"]) < 0.005
    r = fly("missions/paper.toml", tmp_path / "paper", "--lockstep", "--set", motor_off, offset=740)
    assert r.returncode == 3, r.stdout + r.stderr
    first = r.stdout.splitlines()[0]
    assert first.startswith("status: lost: vehicle 2 stopped flying its setpoints"), r.stdout


def test_a_scheduled_gust_beyond_the_bounds_blows_and_the_payload_recovers():
    """A 1 - cos gust of 80 N (8x the paper's 10 N bound) on the payload for 2 s from 30 s: the
    gust field peaks at 80 N in its middle, carries no random gust on those channels meanwhile,
    and the payload, pushed well off its reference (measured 0.67 m; 1-2 m before the payload
    loop's initial gains of issue 27), is back within 0.15 m 8 s after it ends."""
    from quadlift.sim.wind import gusts_for

    gust = {"t_s": 30.0, "vehicle": 0, "kind": "gust", "force_n": [80.0, 0.0, 0.0], "duration_s": 2.0}
    m = mission_with("missions/paper.toml", {"faults": [gust]})
    f = gusts_for(m).sample(np.array([30.5, 31.0, 31.9]))
    late = 80.0 * 0.5 * (1 - np.cos(2 * np.pi * 0.95))
    np.testing.assert_allclose(f[:, :3], [[40.0, 0, 0], [80.0, 0, 0], [late, 0, 0]], atol=1e-9)
    s, log = run_mission(m)
    assert s["status"] == "completed", s["reason"]
    assert [(e["kind"], e["start"]) for e in s["faults"]] == [("gust", True), ("gust", False)]
    a = log.arrays()
    t, e = a["t"], np.linalg.norm(a["payload_pos"] - a["payload_ref"], axis=1)
    assert 0.4 < e[(t >= 30.0) & (t < 40.0)].max() < 1.0
    assert e[(t >= 40.0) & (t < 45.0)].max() < 0.15


def test_a_gust_needs_its_force_and_duration():
    with pytest.raises(MissionError) as e:
        parse_mission({"faults": [{"t_s": 1.0, "vehicle": 0, "kind": "gust", "duration_s": 1.0}]}, "t")
    assert str(e.value) == "t: faults[0]: a gust needs force_n (N, [x, y, z]) and duration_s"
    with pytest.raises(MissionError) as e:
        parse_mission({"faults": [{"t_s": 1.0, "vehicle": 0, "kind": "motor_off"}]}, "t")
    assert str(e.value).startswith("t: faults[0].vehicle: got 0; must be a vehicle, 1..4")


def test_a_lift_that_loses_a_vehicle_sets_the_payload_down_where_it_is_and_ends_lost():
    """missions/lift.toml (four vehicles, a ground): vehicle 2's motor off 50 s into the flight,
    on the route. Three cables cannot fly the route on, but they can lower the payload: its
    cable released, the route aborted, the payload set down below where it was, the others
    land, and the flight ends lost, saying so first."""
    s, log = run_mission(mission_with("missions/lift.toml", {"faults": [
        {"t_s": 50.0, "vehicle": 2, "kind": "motor_off"}]}))
    assert s["status"] == "lost", s
    assert s["reason"].endswith("; the payload set down where it was"), s["reason"]
    op = s["operation"]
    assert [(p["phase"], p["outcome"]) for p in op["phases"]][3:] == [
        ("route", "aborted"), ("transfer", "completed"), ("setdown", "completed"),
        ("slacken", "completed"), ("land", "completed"), ("done", "completed")]
    assert 0.0 < op["touchdown"]["payload_m_s"] <= 0.5
    a = log.arrays()
    where = a["payload_pos"][np.searchsorted(a["t"], s["lost_vehicles"][0]["t_s"])]
    end = a["payload_pos"][-1]
    assert np.hypot(*(end[:2] - where[:2])) < 1.5 and abs(end[2] - 0.5) < 0.01, (where, end)
    others = [0, 2, 3]
    assert np.all(a["quad_pos"][-1][others, 2] < 0.25)  # on their feet
    assert [c["released"] for c in s["crashes"]] == [True]  # vehicle 2's fall, let go
