"""The operation from the ground and back (quadlift.control.operation), flown in process on
missions/lift.toml: closed-loop outcomes against the issue's bounds, and the mission's refusals."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from quadlift.inprocess import run_mission
from quadlift.mission import MissionError, load_mission, parse_mission

LIFT = Path(__file__).resolve().parents[1] / "missions" / "lift.toml"


@pytest.mark.parametrize("mass_error", [0.5, -0.5])
def test_the_lift_takes_off_lifts_flies_sets_down_and_lands(mass_error):
    """Every phase completed in order, no crash, the lift-off within 2x the hover tension, the
    payload set down at <= 0.5 m/s at its set-down point and every vehicle landed on the ground."""
    from quadlift.overrides import mission_with

    m = mission_with(str(LIFT), {"mass_error": mass_error})
    s, log = run_mission(m)
    op = s["operation"]
    assert s["status"] == "completed", s["reason"]
    assert [p["phase"] for p in op["phases"]] == ["takeoff", "pickup", "climb", "route", "transfer",
                                                  "setdown", "slacken", "land", "done"]
    assert all(p["outcome"] == "completed" for p in op["phases"]), op["phases"]
    assert s["crashes"] == []
    assert op["liftoff"]["ratio"] <= 2.0, op["liftoff"]
    assert 0.0 < op["touchdown"]["payload_m_s"] <= 0.5
    assert max(op["touchdown"]["vehicles_m_s"]) <= 0.5
    a = log.arrays()
    end = a["payload_pos"][-1]
    assert np.hypot(end[0] - 8.0, end[1]) < 0.3 and abs(end[2] - 0.5) < 0.01, end  # resting at (8, 0)
    assert np.all(a["quad_pos"][-1][:, 2] < m.vehicle.gear_height_m + 0.03)  # on their feet
    assert s["windows"][0]["rms_m"]["norm"] < 0.25  # the route, on route time


def test_a_phase_that_cannot_finish_times_out_and_the_flight_is_not_a_success():
    """A pickup that can never lift (a tension ramp far too slow for its timeout) ends the flight
    'diverged' with the phase and the reason, never 'completed'."""
    from quadlift.overrides import mission_with

    m = mission_with(str(LIFT), {"operation.pickup_tension_rate_n_s": 0.01,
                                 "operation.phase_timeout_s": 20.0})
    s, _ = run_mission(m)
    assert s["status"] == "diverged"
    assert s["reason"].startswith("operation pickup: not done after 20 s"), s["reason"]
    assert s["operation"]["phases"][-1]["outcome"] == "timed out"


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("[ground]\naltitude_m = 0.0\n", ""),
     "initial.on_ground: needs a [ground] to rest on"),
    (lambda t: t.replace("on_ground = true", "on_ground = false"),
     "operation: starts from the ground: set initial.on_ground = true"),
    (lambda t: t.replace("[0.0, 0.0, 0.5]", "[0.0, 0.0, 0.7]"),
     "initial.payload_position_m: z = 0.7 m; a payload on the ground rests at z = 0.5 m"),
    (lambda t: t.replace("pickup_slack_m = 0.3", "pickup_slack_m = 3.0"),
     "operation.pickup_slack_m: got 3 m; must be below cables.rest_length_m = 2.5 m"),
    (lambda t: t.replace("setdown_speed_m_s = 0.3", "setdown_speed_m_s = 0"), "operation.setdown_speed_m_s"),
])
def test_a_mission_that_cannot_fly_the_operation_is_refused_in_one_line(edit, message):
    with pytest.raises(MissionError) as e:
        parse_mission(tomllib.loads(edit(LIFT.read_text())), "lift.toml")
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_the_lift_mission_loads_with_its_operation():
    m = load_mission(LIFT)
    assert m.initial.on_ground and m.operation.enabled and m.ground.enabled


@pytest.mark.parametrize("mass_error", [0.5, -0.5])
def test_the_pickup_weighs_the_load_and_the_lift_off_is_bumpless_in_calm_air(mass_error):
    """Without wind the pickup weighs each vehicle (hovering on slack cables) within 1 % and
    the payload (as it leaves the ground) within 3 % of their true masses, with nominal
    masses 50 % off; the payload controller then starts from them, and the payload stays
    within 0.3 m of its climbing path over the 10 s after lift-off."""
    from quadlift.overrides import mission_with

    m = mission_with(str(LIFT), {"mass_error": mass_error, "wind.enabled": False})
    s, _ = run_mission(m)
    assert s["status"] == "completed", s["reason"]
    weighed = s["operation"]["weighed"]
    np.testing.assert_allclose(weighed["vehicles_kg"], m.vehicle.mass_kg, rtol=0.01)
    assert weighed["payload_kg"] == pytest.approx(m.payload.mass_kg, rel=0.03)
    assert s["operation"]["liftoff"]["max_error_10s_m"] <= 0.3, s["operation"]["liftoff"]
