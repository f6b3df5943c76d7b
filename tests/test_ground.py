"""The ground (quadlift.sim.contact through the plant) against mechanics: a resting body carries
its weight, a dropped one settles and its touchdown speed is free fall's, friction holds a box on
a slope below the friction angle and lets it slide at g (sin - mu cos) above it."""

import math

import numpy as np
import pytest
from quadlift.sim.layout import POS, QUAT, RATE, VEL, quad_offset, state_size
from quadlift.sim.model import PlantModel
from quadlift.sim.simulator import Plant

from quadlift.geometry import euler_to_matrix, matrix_to_quat
from quadlift.inprocess import run_mission
from quadlift.mission import MissionError, parse_mission

G = 9.81
GROUND = {"ground": {}, "initial": {"payload_position_m": [0.0, 0.0, 0.5]}}


def world(slope_deg: float = 0.0, lift: float = 0.0, attitude=(0.0, 0.0, 0.0)):
    """The payload box and four vehicles (rotors off) resting on a plane through the origin tilted
    by ``slope_deg`` about x: the box ``lift`` m above its face (the vehicles on their feet
    beside it, their cables slack: shorter than their rest length), turned by ``attitude``."""
    m = parse_mission(GROUND, "t")
    model = PlantModel.from_mission(m)
    s = math.radians(slope_deg)
    model.ground[3:] = (0.0, -math.sin(s), math.cos(s))
    tilt = euler_to_matrix(s, 0.0, 0.0)
    x = np.zeros(state_size(model.n))
    x[POS:POS + 3] = tilt @ (0.0, 0.0, 0.5 + lift)
    x[QUAT:QUAT + 4] = matrix_to_quat(tilt @ euler_to_matrix(*attitude))
    for i, (a, b) in enumerate(((1, -1), (1, 1), (-1, 1), (-1, -1))):
        o = quad_offset(i)
        x[o + POS:o + POS + 3] = tilt @ (1.2 * a, 1.2 * b, m.vehicle.gear_height_m)
        x[o + QUAT:o + QUAT + 4] = matrix_to_quat(tilt)
    return m, model, Plant(model, x, m.rates.physics_dt_s)


SINK = G / (2 * math.pi * 25.0) ** 2  # a body resting on four points sinks g / (2 pi f)^2


def test_a_box_at_rest_carries_its_weight_in_contact_force():
    m, model, plant = world(lift=-SINK)
    plant.advance(2000)
    x = plant.x
    assert np.abs(x[VEL:VEL + 3]).max() < 1e-6 and np.abs(x[RATE:RATE + 3]).max() < 1e-6
    wrench = plant.contact_wrench()
    np.testing.assert_allclose(wrench[0, :3], [0.0, 0.0, m.payload.mass_kg * G], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(wrench[0, 3:], 0.0, atol=1e-6)
    # it sinks mg / (4 k) = g / (2 pi f)^2 into the ground, resting flat
    assert x[POS + 2] == pytest.approx(0.5 - SINK, abs=1e-6)
    assert plant.tension.max() == 0.0 and plant.contact_impact[0] < 1e-3
    for i in range(m.n):  # and each vehicle its own on its four feet
        np.testing.assert_allclose(wrench[i + 1, :3], [0.0, 0.0, m.vehicle.mass_kg * G], rtol=1e-6)


def test_a_dropped_box_settles_flat_and_touches_down_at_free_fall_speed():
    # released tilted 10 deg with its lowest corner 1 m up: it lands, rocks, and comes to rest
    roll = math.radians(10.0)
    low = 0.5 * (math.cos(roll) + math.sin(roll))  # centre height above the lowest corner
    m, model, plant = world(lift=1.0 + low - 0.5, attitude=(roll, 0.0, 0.0))
    while plant.contact_impact[0] == 0.0 and plant.t < 1.0:
        plant.advance(1)
    # the first corner meets the ground at free fall's speed after 1 m (a later one may slam harder)
    assert plant.contact_impact[0] == pytest.approx(math.sqrt(2 * G * 1.0), rel=0.01)
    heights = []
    for _ in range(40):
        plant.advance(100)
        heights.append(plant.x[POS + 2])
    x = plant.x
    assert max(heights[5:]) < 1.0 + low  # it never bounces back to where it was released
    q = x[QUAT:QUAT + 4]
    assert abs(q[1]) < 1e-4 and abs(q[2]) < 1e-4  # flat on its face
    assert x[POS + 2] == pytest.approx(0.5, abs=1e-3)
    assert np.abs(x[VEL:VEL + 3]).max() < 1e-3


def test_a_dropped_vehicle_lands_on_its_gear():
    m, model, plant = world()
    o = quad_offset(0)
    plant.x[o + POS + 2] += 0.3
    plant.advance(3000)
    np.testing.assert_allclose(plant.contact_wrench()[1, :3], [0.0, 0.0, m.vehicle.mass_kg * G], rtol=1e-5)
    assert plant.x[o + POS + 2] == pytest.approx(m.vehicle.gear_height_m - SINK, abs=1e-5)
    assert plant.contact_impact[1] == pytest.approx(math.sqrt(2 * G * 0.3), rel=0.01)


def test_friction_holds_the_box_below_the_friction_angle():
    # mu = 0.6: the friction angle is 31 deg; at 20 deg the box sticks (creeps nowhere)
    m, model, plant = world(20.0)
    plant.advance(500)
    start = plant.x[POS:POS + 3].copy()
    plant.advance(3000)
    assert np.linalg.norm(plant.x[POS:POS + 3] - start) < 1e-6
    assert np.abs(plant.x[VEL:VEL + 3]).max() < 1e-6


def test_above_the_friction_angle_the_box_slides_at_g_sin_minus_mu_cos():
    slope = 40.0
    s = math.radians(slope)
    m, model, plant = world(slope)
    plant.advance(200)  # settle into the surface
    p0, v0 = plant.x[POS:POS + 3].copy(), plant.x[VEL:VEL + 3].copy()
    plant.advance(1000)
    down = np.array([0.0, -math.cos(s), -math.sin(s)])  # down the slope, in the plane
    a = G * (math.sin(s) - 0.6 * math.cos(s))
    travelled = (plant.x[POS:POS + 3] - p0) @ down
    assert travelled == pytest.approx(v0 @ down * 1.0 + 0.5 * a * 1.0, rel=0.02)
    assert (plant.x[VEL:VEL + 3] - v0) @ down == pytest.approx(a * 1.0, rel=0.02)


def test_without_a_ground_table_there_is_no_ground_and_a_box_below_one_is_refused():
    assert not parse_mission({}, "t").ground.enabled
    assert parse_mission(GROUND, "t").ground.enabled
    with pytest.raises(MissionError, match=r"^t: initial.payload_position_m: the payload's box starts at "
                       r"z = -0.5 m, below the ground \(ground.altitude_m = 0\); raise it by 0.5 m or "
                       r"lower the ground$"):
        parse_mission({"ground": {}}, "t")
    with pytest.raises(MissionError, match=r"^t: ground.contact_frequency_hz: got 100.0; must be at "
                       r"most 60 Hz \(stiffer contact makes the 1 kHz RK4 step unstable on the "
                       r"payload's corners\)$"):
        parse_mission({**GROUND, "ground": {"contact_frequency_hz": 100.0}}, "t")


def test_a_fall_onto_the_ground_is_a_crash_by_name_time_and_speed():
    # the paper's formation 3 m over a ground, thrown down at 12 m/s: the in-process run says who
    # hit the ground, when and how fast, and the flight is diverged
    m = parse_mission({"ground": {"crash_speed_m_s": 3.0}, "duration_s": 2.0, "events": [], "windows": [],
                       "initial": {"payload_position_m": [3.0, 0.0, 3.0],
                                   "payload_velocity_m_s": [0.0, 0.0, -12.0]},
                       "safety": {"startup_error_m": 100.0, "payload_error_m": 100.0}}, "t")
    s, _ = run_mission(m)
    assert s["status"] == "diverged" and s["crashes"], s["reason"]
    first = s["crashes"][0]
    assert first["speed_m_s"] > 3.0 and 0.1 < first["t_s"] < 1.0
    assert s["reason"] == (f"{first['body']} hit the ground at {first['speed_m_s']:.2f} m/s at "
                           f"t = {first['t_s']:.2f} s (crash speed 3 m/s)")
