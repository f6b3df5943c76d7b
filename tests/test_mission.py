"""Mission files: paper defaults, round trips, exact error messages, `quadlift check`."""

import dataclasses
import json
import math
import os
import subprocess
import sys
import tomllib
import types

import numpy as np
import pytest

from quadlift import cli
from quadlift.mission import (
    CHANNELS,
    OUTAGE_LINKS,
    Channel,
    Event,
    Link,
    LoopGains,
    Mission,
    MissionError,
    Outage,
    Safety,
    Window,
    cable_direction,
    load_mission,
    parse_mission,
)

BAD = "missions/bad.toml"


@pytest.fixture
def write(tmp_path, monkeypatch):
    """Write TOML text to ``missions/bad.toml`` under a temporary working directory."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "missions").mkdir()

    def _write(text: str, name: str = BAD) -> str:
        (tmp_path / name).write_text(text)
        return name

    return _write


def error_of(text: str, write) -> str:
    path = write(text)
    with pytest.raises(MissionError) as e:
        load_mission(path)
    return str(e.value)


# --------------------------------------------------------------------------------------
# defaults = the paper (docs/MODEL.md section 6)


def test_defaults_are_the_paper():
    m = load_mission(None)
    assert m == Mission()
    assert m.source == "<defaults>"
    assert m.n == 4 and m.duration_s == 100.0 and m.gravity_m_s2 == 9.81
    v = m.vehicle
    assert (v.mass_kg, v.inertia_kgm2, v.arm_length_m) == (4.0, (0.05, 0.05, 0.075), 0.4)
    assert (v.thrust_coeff, v.drag_coeff, v.rotor_time_constant_s) == (1.05e-4, 2.1e-6, 0.05)
    assert v.rotor_speed_max_rad_s == 900.0
    assert v.max_thrust_n == pytest.approx(340.2)
    p = m.payload
    assert p.shape == "box" and p.size_m == (1.0, 1.0, 1.0)
    assert (p.mass_kg, p.inertia_kgm2) == (12.0, (0.3, 0.3, 0.65))
    assert p.attachments_m == ((0.5, -0.5, 0.5), (0.5, 0.5, 0.5), (-0.5, 0.5, 0.5),
                               (-0.5, -0.5, 0.5))
    c = m.cables
    assert (c.stiffness_n_m, c.damping_ns_m, c.rest_length_m, c.tension_max_n,
            c.tension_min_n) == (1e5, 200.0, 2.5, 400.0, 5.0)
    f = m.formation
    assert np.degrees(f.desired_roll_rad) == pytest.approx([25, -25, -25, 25])
    assert np.degrees(f.desired_pitch_rad) == pytest.approx([25, 25, -25, -25])
    assert np.degrees(f.initial_roll_rad) == pytest.approx([10, -10, -10, 10])
    assert np.degrees(f.initial_pitch_rad) == pytest.approx([10, 10, -10, -10])
    assert m.initial.payload_position_m == (3.0, 0.0, 0.0)
    assert m.initial.payload_velocity_m_s == (0.0, 0.0, 0.0)
    assert m.initial.payload_attitude_rad == (0.0, 0.0, 0.0)
    assert m.reference.kind == "paper" and m.reference.takeoff_blend_s == 0.0
    assert m.events == (Event(60.0, 2.5, (0.15, 0.15, 0.32)),)
    assert m.windows == (Window("before", 10.0, 60.0), Window("after", 70.0, 100.0))
    w = m.wind
    assert w.enabled and w.seed == 1
    assert (w.quad_force_n, w.payload_force_n, w.quad_moment_nm, w.payload_moment_nm) == (
        2.0, 10.0, 0.005, 0.01)
    assert (m.nominal.mass_error, m.nominal.applies_to) == (0.5, "all")
    ctl = m.controller
    assert ctl.kind == "asm" and ctl.yaw_rad == 0.0 and ctl.max_tilt_deg == 45.0
    # ours (docs/DEVIATIONS.md): rotor-lag compensation, fallback weighting, caps, bias, k0
    assert (ctl.rotor_lag_target_s, ctl.fallback_vertical_weight, ctl.formation_heading_tau_s,
            ctl.feedforward_mass_tau_s, ctl.formation_command_feedforward,
            ctl.cable_hold_omega_rad_s) == (0.01, 0.02, 1.0, 5.0, 1.0, 20.0)
    assert (ctl.formation_rate_deg_s, ctl.join_speed_m_s, ctl.join_accel_m_s2) == (5.0, 3.0, 1.0)
    assert (ctl.formation_tilt, ctl.formation_tilt_tau_s, ctl.formation_tilt_max_deg) == (True, 0.5, 25.0)
    assert m.formation.changes == ()
    # q0, k0 ours (docs/DEVIATIONS.md, "Robust on missions it has never seen")
    assert ctl.payload == LoopGains(
        lam=(1.5, 1.5, 2.25), gamma_q=(0.1, 0.1, 0.2), gamma_k=(0.001,) * 3,
        epsilon=(0.1, 0.1, 0.2), mu=(0.5,) * 3, q0=(1.0, 1.0, 10.0), k0=(1.5, 1.5, 2.25),
        q_max=(30.0,) * 3, k_max=(3.0,) * 3, tau_b=(5.0, 5.0, 1.0), b_max=(30.0,) * 3)
    assert ctl.formation == LoopGains(
        lam=(20.0,) * 3, gamma_q=(0.1,) * 3, gamma_k=(0.002,) * 3, epsilon=(1.0,) * 3,
        mu=(2.0,) * 3, q0=(0.1,) * 3, k0=(0.1,) * 3, q_max=(3.0,) * 3, k_max=(2.0,) * 3,
        tau_b=(3.0,) * 3)
    assert ctl.attitude == LoopGains(
        lam=(60.0,) * 3, gamma_q=(0.1,) * 3, gamma_k=(0.001,) * 3, epsilon=(0.5,) * 3,
        mu=(2.0,) * 3, q0=(0.1,) * 3, k0=(3.0,) * 3, q_max=(20.0,) * 3, k_max=(10.0,) * 3)
    r = m.rates
    assert (r.physics_dt_s, r.attitude_hz, r.ground_hz) == (0.001, 500.0, 200.0)
    assert (r.attitude_steps, r.ground_steps) == (2, 5)
    # ours: a perfect link, and the ground station's safety envelope
    assert m.link == Link() and m.link.seed == 1 and not m.link.active
    assert m.safety == Safety(payload_error_m=2.0, startup_error_m=30.0, check_from_s=None,
                              altitude_floor_m=-5.0, max_cable_angle_deg=60.0)


def test_paper_toml_equals_defaults(repo_root):
    m = load_mission(repo_root / "missions" / "paper.toml")
    assert m.source.endswith("paper.toml")
    assert dataclasses.replace(m, source="<defaults>") == Mission()


def test_empty_file_is_the_paper(write):
    m = load_mission(write(""))
    assert m.source == BAD
    assert dataclasses.replace(m, source="<defaults>") == Mission()


def test_all_shipped_missions_load(repo_root):
    names = sorted(p.name for p in (repo_root / "missions").glob("*.toml"))
    assert {"paper.toml", "hover.toml", "circle.toml"} <= set(names)
    for name in names:
        load_mission(repo_root / "missions" / name)


def test_hover_and_circle_missions(repo_root):
    h = load_mission(repo_root / "missions" / "hover.toml")
    assert h.reference.kind == "hover" and h.reference.position_m == (0.0, 0.0, 5.0)
    assert h.initial.payload_position_m == (0.0, 0.0, 5.0)
    assert h.formation.initial_roll_rad == h.formation.desired_roll_rad
    assert h.formation.initial_pitch_rad == h.formation.desired_pitch_rad
    assert h.events == () and h.wind.enabled
    c = load_mission(repo_root / "missions" / "circle.toml")
    assert c.reference.kind == "circle"
    assert c.reference.radius_m == 5.0 and c.reference.center_m[2] == 10.0


# --------------------------------------------------------------------------------------
# round trips


@pytest.mark.parametrize("name", ["paper.toml", "hover.toml", "circle.toml"])
def test_to_dict_round_trip(repo_root, name):
    m = load_mission(repo_root / "missions" / name)
    d = m.to_dict()
    json.dumps(d)  # JSON-able
    assert parse_mission(d, m.source) == m
    assert parse_mission(json.loads(json.dumps(d)), m.source) == m


def test_round_trip_odd_values():
    m = parse_mission({
        "vehicles": {"count": 5},
        "formation": {"desired_roll_deg": [1.234567, -7.1, 3.3, 0.1, 12.9]},  # (the initial ones
        # must balance the payload at the start: tests of check_balance)
        "initial": {"payload_attitude_deg": [0.0, 0.0, 123.456]},
        "controller": {"yaw_deg": 33.3, "max_tilt_deg": 37.5,
                       "attitude": {"k_max": float("inf")}},
        "cables": {"tension_min_n": 0},
        "reference": {"kind": "waypoints", "points_m": [[0, 0, 1], [1, 2, 3], [4, 4, 4]],
                      "times_s": [0, 5, 12.5], "takeoff_blend_s": 2.5},
    }, "<dict>")
    d = m.to_dict()
    m2 = parse_mission(d, "<dict>")
    assert m2.to_dict() == d
    assert np.allclose(m2.formation.desired_roll_rad, m.formation.desired_roll_rad,
                       rtol=0, atol=1e-12)
    assert m2.controller.attitude.k_max == (math.inf,) * 3
    assert m2.reference == m.reference
    assert d["cables"]["tension_min_n"] == 0.0 and m2.cables.tension_min_n == 0.0
    assert d["reference"]["takeoff_blend_s"] == 2.5 and m2.reference.takeoff_blend_s == 2.5
    assert d["controller"]["max_tilt_deg"] == 37.5 and m2.controller.max_tilt_deg == 37.5


# --------------------------------------------------------------------------------------
# bad input: exact messages


BAD_CASES = [
    ("unknown key", "[payload]\nmas_kg = 3.0\n",
     "payload.mas_kg: unknown key; allowed keys: attachments_m, inertia_kgm2, mass_kg, shape,"
     " size_m"),
    ("unknown top-level key", "durration_s = 10\n",
     "durration_s: unknown key; allowed keys: cables, controller, description, duration_s, "
     "events, faults, formation, gravity_m_s2, ground, initial, link, name, nominal, operation, "
     "origin, payload, rates, reference, safety, seed, vehicles, wind, windows"),
    ("top-level key under a table", "[wind]\nenabled = false\nevents = []\n",
     "wind.events: unknown key; allowed keys: enabled, gust_duration_s, gust_gap_s, "
     "payload_force_n, payload_moment_nm, quad_force_n, quad_moment_nm, seed"),
    ("wrong type", '[vehicles]\nmass_kg = "four"\n',
     'vehicles.mass_kg: got "four" (str); must be a number'),
    ("bool for float", "[cables]\nstiffness_n_m = true\n",
     "cables.stiffness_n_m: got true (bool); must be a number"),
    ("negative mass", "[payload]\nmass_kg = -3.0\n",
     "payload.mass_kg: got -3.0; must be a positive number"),
    ("negative inertia element", "[payload]\ninertia_kgm2 = [0.3, -0.3, 0.65]\n",
     "payload.inertia_kgm2[1]: got -0.3; must be a positive number"),
    ("scalar for a vector", "[payload]\nsize_m = 1.0\n",
     "payload.size_m: got 1.0 (float); must be a list of 3 numbers"),
    ("float for an integer", "[vehicles]\ncount = 4.0\n",
     "vehicles.count: got 4.0 (float); must be an integer (write 4, not 4.0)"),
    ("too few vehicles", "[vehicles]\ncount = 2\n",
     "vehicles.count: got 2; must be an integer >= 3 (fewer cables cannot span 3-D)"),
    ("wrong list length", "[formation]\ndesired_roll_deg = [25, -25, -25]\n",
     "formation.desired_roll_deg: got 3 values; must be a list of 4 numbers "
     "(one per vehicle, vehicles.count = 4)"),
    ("wrong attachment count", "[payload]\nattachments_m = [[0.5, 0.5, 0.5]]\n",
     "payload.attachments_m: got 1 point; must be a list of 4 points [x, y, z] "
     "(one per vehicle, vehicles.count = 4)"),
    ("attachment outside the box",
     "[payload]\nattachments_m = [[0.5,-0.5,0.5],[0.5,0.5,0.5],[-0.5,0.7,0.5],[-0.5,-0.5,0.5]]\n",
     "payload.attachments_m[2]: got [-0.5, 0.7, 0.5]; must lie on or inside the box "
     "payload.size_m = [1.0, 1.0, 1.0] (|x| <= 0.5, |y| <= 0.5, |z| <= 0.5)"),
    ("cable angle out of range", "[formation]\ninitial_pitch_deg = [10, 10, -90, -10]\n",
     "formation.initial_pitch_deg[2]: got -90.0; must be a cable angle in (-90, 90) degrees"),
    ("coplanar formation",
     "[formation]\ndesired_roll_deg = [0, 0, 0, 0]\ndesired_pitch_deg = [25, 25, -25, -25]\n",
     "formation: desired cable directions do not span 3-D (rank 2); cables must not all lie "
     "in one plane through the payload"),
    ("formation cannot hold gravity",
     "[formation]\ndesired_roll_deg = [25, -25, -25, 25]\ndesired_pitch_deg = [25, 25, 10, 10]\n",
     "formation: desired cable directions cannot hold the payload's weight with non-negative "
     "tensions (residual 0.174 of a unit load); cables must lean so that straight up lies "
     "inside the cone they span, e.g. each leaning outward from the payload's centre"),
    ("unsorted events",
     "[[events]]\nt_s = 50\npayload_mass_kg = 6\npayload_inertia_kgm2 = [0.2, 0.2, 0.4]\n"
     "[[events]]\nt_s = 40\npayload_mass_kg = 3\npayload_inertia_kgm2 = [0.1, 0.1, 0.2]\n",
     "events[1].t_s: got 40.0; must be later than events[0].t_s = 50 (events sorted by time)"),
    ("event missing a key", "[[events]]\nt_s = 50\npayload_mass_kg = 6\n",
     "events[0].payload_inertia_kgm2: missing; every [[events]] entry needs t_s, "
     "payload_mass_kg, payload_inertia_kgm2"),
    ("default event beyond a short duration", "duration_s = 30\n",
     "events[0].t_s: got 60 (the default paper event); must be within [0, duration_s = 30], "
     "or set events = [] for none"),
    ("window outside duration",
     '[[windows]]\nname = "late"\nt0_s = 50\nt1_s = 120\n',
     "windows[0].t1_s: got 120.0; must be within [0, duration_s = 100]"),
    ("window reversed",
     '[[windows]]\nname = "w"\nt0_s = 50\nt1_s = 40\n',
     "windows[0]: t0_s = 50 is not before t1_s = 40; must have t0_s < t1_s"),
    ("bad reference kind", '[reference]\nkind = "spiral"\n',
     'reference.kind: got "spiral"; must be one of "circle", "hover", "paper", "waypoints"'),
    ("waypoints not from 0",
     '[reference]\nkind = "waypoints"\npoints_m = [[0,0,1],[1,1,1]]\ntimes_s = [1, 5]\n',
     "reference.times_s[0]: got 1.0; must be 0"),
    ("waypoints time count",
     '[reference]\nkind = "waypoints"\npoints_m = [[0,0,1],[1,1,1]]\ntimes_s = [0]\n',
     "reference.times_s: got 1 times for 2 points; must give one time per point in "
     "reference.points_m"),
    ("rates not dividing dt", "[rates]\nground_hz = 300\n",
     "rates.ground_hz: got 300 Hz, which is 1/(physics_dt_s * ground_hz) = 3.333 physics steps"
     " per tick; must be a whole number of steps >= 1 with physics_dt_s = 0.001, e.g. 1000, "
     "500, 250, 200, 125, 100 Hz"),
    ("dt too large", "[rates]\nphysics_dt_s = 0.02\n",
     "rates.physics_dt_s: got 0.02; must be in (0, 0.01] s"),
    ("hover thrust unachievable", "[vehicles]\nrotor_speed_max_rad_s = 300\n",
     "vehicles.rotor_speed_max_rad_s: got 300: max thrust 4 c_T w_max^2 = 37.8 N per vehicle "
     "is below 1.2 x (4 kg + 12 kg / 4) x 9.81 m/s^2 = 82.4 N; must be above 443 rad/s "
     "(or raise thrust_coeff, or lower the masses)"),
    ("rotor speed min above max", "[vehicles]\nrotor_speed_min_rad_s = 1000\n",
     "vehicles.rotor_speed_min_rad_s: got 1000.0; must be below "
     "vehicles.rotor_speed_max_rad_s = 900"),
    ("gain cap below initial gain", "[controller.payload]\nk_max = 0.05\n",
     "controller.payload.k_max[0]: got 0.05; must be >= controller.payload.k0[0] = 1.5"),
    ("bias in the attitude loop", "[controller.attitude]\ntau_b = 1.0\n",
     "controller.attitude.tau_b: got [1.0, 1.0, 1.0]; must be 0: the onboard attitude loop has no"
     " adaptive bias"),
    ("gain wrong type", '[controller.payload]\nlam = "fast"\n',
     'controller.payload.lam: got "fast" (str); must be a number or a list of 3 numbers'),
    ("mass error out of range", "[nominal]\nmass_error = 1.0\n",
     "nominal.mass_error: got 1.0; must be a number in (-1, 1) (nominal = true * (1 + "
     "mass_error))"),
    ("bad controller kind", '[controller]\nkind = "pid"\n',
     'controller.kind: got "pid"; must be asm (adaptive sliding mode (the paper)), sm (sliding mode '
     'with constant gains), fl (feedback linearisation), or a class of your own as '
     'package.module:Class (docs/CONTROLLERS.md)'),
    ("gust range reversed", "[wind]\ngust_duration_s = [4, 1]\n",
     "wind.gust_duration_s: got [4.0, 1.0]; must be [min, max] with min <= max"),
    ("number for a bool", "[wind]\nenabled = 1\n",
     "wind.enabled: got 1 (int); must be true or false"),
    ("nan", "[cables]\ndamping_ns_m = nan\n",
     "cables.damping_ns_m: got nan; must be a finite number"),
    ("table given as a value", "payload = 3\n",
     "payload: got 3 (int); must be a table"),
    ("tension min not below max", "[cables]\ntension_min_n = 400\n",
     "cables.tension_min_n: got 400.0; must be below cables.tension_max_n = 400"),
    ("takeoff blend not below duration",
     "duration_s = 30\nevents = []\nwindows = []\n[reference]\ntakeoff_blend_s = 30\n",
     "reference.takeoff_blend_s: got 30.0; must be below duration_s = 30 "
     "(0 disables the blend)"),
    ("max tilt out of range", "[controller]\nmax_tilt_deg = 85\n",
     "controller.max_tilt_deg: got 85.0; must be a tilt in (0, 80] degrees"),
    ("formation tilt not a boolean", "[controller.formation]\ntilt = 1\n",
     "controller.formation.tilt: got 1 (int); must be true or false"),
    ("formation tilt time constant zero", "[controller.formation]\ntilt_tau_s = 0\n",
     "controller.formation.tilt_tau_s: got 0.0; must be a time constant in (0, 10] s"),
    ("formation tilt bound too large", "[controller.formation]\ntilt_max_deg = 60\n",
     "controller.formation.tilt_max_deg: got 60.0; must be a tilt in (0, 45] degrees"),
    ("formation unknown key lists the tilt keys", "[controller.formation]\ntilts = true\n",
     "controller.formation.tilts: unknown key; allowed keys: b_max, epsilon, gamma_k, gamma_q, "
     "k0, k_max, lam, mu, q0, q_max, tau_b, tilt, tilt_disturbance_gain, "
     "tilt_disturbance_infeasible_only, tilt_disturbance_tau_s, tilt_max_deg, tilt_tau_s"),
    ("formation tilt disturbance gain too large", "[controller.formation]\ntilt_disturbance_gain = 3\n",
     "controller.formation.tilt_disturbance_gain: got 3.0; must be a number in [0, 2] (0 = off)"),
    ("formation tilt disturbance tau zero", "[controller.formation]\ntilt_disturbance_tau_s = 0\n",
     "controller.formation.tilt_disturbance_tau_s: got 0.0; must be a time constant in (0, 10] s"),
    ("origin latitude out of range", "[origin]\nlat_deg = 91\n",
     "origin.lat_deg: got 91.0; must be a latitude in [-90, 90] degrees"),
    ("origin longitude out of range", "[origin]\nlon_deg = -180.5\n",
     "origin.lon_deg: got -180.5; must be a longitude in [-180, 180] degrees"),
    ("origin altitude out of range", "[origin]\nalt_m = -2000\n",
     "origin.alt_m: got -2000.0; must be an altitude in [-1000, 100000] m AMSL"),
    ("origin latitude as text", '[origin]\nlat_deg = "47N"\n',
     'origin.lat_deg: got "47N" (str); must be a number'),
    ("origin unknown key", "[origin]\nlatitude = 47\n",
     "origin.latitude: unknown key; allowed keys: alt_m, lat_deg, lon_deg"),
    ("origin not a table", "origin = [47.4, 8.5, 488]\n",
     "origin: got [47.4, 8.5, 488] (list); must be a table"),
    ("link loss of one", "[link]\nloss = 1.0\n",
     "link.loss: got 1.0; must be a probability in [0, 1) (use [[link.outages]] to lose everything)"),
    ("link channel loss of one", "[link.gcs_up]\nloss = 1\n",
     "link.gcs_up.loss: got 1.0; must be a probability in [0, 1) (use [[link.outages]] to lose "
     "everything)"),
    ("link jitter above delay", "[link.api_down]\ndelay_ms = 20\njitter_ms = 30\n",
     "link.api_down.jitter_ms: got 30.0; must be <= link.api_down.delay_ms = 20, "
     "so that delay - jitter >= 0"),
    ("link shorthand jitter above the default delay", "[link]\njitter_ms = 5\n",
     "link.api_up.jitter_ms: got 5.0 (from link.jitter_ms); must be <= link.api_up.delay_ms = 0 "
     "(the default), so that delay - jitter >= 0"),
    ("link channel delay below the shorthand jitter",
     "[link]\ndelay_ms = 20\njitter_ms = 5\n[link.payload]\ndelay_ms = 2\n",
     "link.payload.jitter_ms: got 5.0 (from link.jitter_ms); must be <= link.payload.delay_ms = 2, "
     "so that delay - jitter >= 0"),
    ("link delay too long", "[link]\ndelay_ms = 20000\n",
     "link.delay_ms: got 20000.0; must be a delay in [0, 10000] ms"),
    ("link reorder above one", "[link.payload]\nreorder = 1.5\n",
     "link.payload.reorder: got 1.5; must be a probability in [0, 1]"),
    ("link negative duplicate", "[link]\nduplicate = -0.1\n",
     "link.duplicate: got -0.1; must be a probability in [0, 1)"),
    ("link unknown channel table", "[link.api_sideways]\nloss = 0.1\n",
     "link.api_sideways: unknown key; allowed keys: api_down, api_up, delay_ms, duplicate, "
     "gcs_down, gcs_up, jitter_ms, loss, outages, payload, reorder, seed"),
    ("link unknown channel key", "[link.api_up]\ndelay = 10\n",
     "link.api_up.delay: unknown key; allowed keys: delay_ms, duplicate, jitter_ms, loss, reorder"),
    ("link seed negative", "[link]\nseed = -1\n",
     "link.seed: got -1; must be an integer >= 0"),
    ("outage vehicle beyond the count",
     "[[link.outages]]\nstart_s = 30\nduration_s = 2\nvehicles = [1, 9]\n",
     "link.outages[0].vehicles[1]: got 9; must be a system id in 1..4 (vehicles.count = 4)"),
    ("outage vehicle repeated",
     "[[link.outages]]\nstart_s = 30\nduration_s = 2\nvehicles = [3, 3]\n",
     "link.outages[0].vehicles[1]: got 3; must not repeat link.outages[0].vehicles[0]"),
    ("outage unknown link",
     '[[link.outages]]\nstart_s = 30\nduration_s = 2\nlinks = ["api", "radio"]\n',
     'link.outages[0].links[1]: got "radio"; must be one of "api", "gcs", "payload"'),
    ("outage no links", "[[link.outages]]\nstart_s = 30\nduration_s = 2\nlinks = []\n",
     'link.outages[0].links: got []; must be a non-empty list of "api", "gcs", "payload"'),
    ("outage after the end", "[[link.outages]]\nstart_s = 100\nduration_s = 2\n",
     "link.outages[0].start_s: got 100.0; must be below duration_s = 100"),
    ("outage of no duration", "[[link.outages]]\nstart_s = 30\nduration_s = 0\n",
     "link.outages[0].duration_s: got 0.0; must be a positive number"),
    ("outage missing its duration", "[[link.outages]]\nstart_s = 30\n",
     "link.outages[0].duration_s: missing; every [[link.outages]] entry needs start_s, duration_s"),
    ("safety startup bound below the payload bound", "[safety]\nstartup_error_m = 1.0\n",
     "safety.startup_error_m: got 1.0; must be >= safety.payload_error_m = 2"),
    ("safety default startup bound below the payload bound", "[safety]\npayload_error_m = 50\n",
     "safety.startup_error_m: got 30 (the default); must be >= safety.payload_error_m = 50, so set "
     "safety.startup_error_m higher too"),
    ("safety payload bound zero", "[safety]\npayload_error_m = 0\n",
     "safety.payload_error_m: got 0.0; must be a positive number"),
    ("safety check time at the end", "[safety]\ncheck_from_s = 100\n",
     "safety.check_from_s: got 100.0; must be below duration_s = 100 (omit it for the start of "
     "the first window)"),
    ("safety cable angle straight down", "[safety]\nmax_cable_angle_deg = 180\n",
     "safety.max_cable_angle_deg: got 180.0; must be an angle in (0, 180) degrees from the vertical"),
    ("safety floor not finite", "[safety]\naltitude_floor_m = -inf\n",
     "safety.altitude_floor_m: got -inf; must be a finite number"),
    ("safety unknown key", "[safety]\nmax_tilt_deg = 30\n",
     "safety.max_tilt_deg: unknown key; allowed keys: altitude_floor_m, check_from_s, "
     "max_cable_angle_deg, payload_error_m, startup_error_m"),
]


@pytest.mark.parametrize("text,expected", [c[1:] for c in BAD_CASES],
                         ids=[c[0] for c in BAD_CASES])
def test_bad_input_exact_message(write, text, expected):
    assert error_of(text, write) == f"{BAD}: {expected}"


def test_missing_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissionError) as e:
        load_mission("missions/nope.toml")
    assert str(e.value) == "missions/nope.toml: file not found"


def test_invalid_toml(write):
    text = "[payload]\nmass_kg 12\n"
    with pytest.raises(tomllib.TOMLDecodeError) as te:
        tomllib.loads(text)
    msg = error_of(text, write)
    assert msg == f"{BAD}: invalid TOML: {te.value}"
    assert "line 2" in msg


def test_error_is_one_line_with_parts(write):
    path = write("[payload]\nmass_kg = -3.0\n")
    with pytest.raises(MissionError) as e:
        load_mission(path)
    err = e.value
    assert "\n" not in str(err)
    assert err.source == BAD and err.key == "payload.mass_kg"
    assert err.problem == "got -3.0; must be a positive number"


# --------------------------------------------------------------------------------------
# accepted variations


def test_ints_accepted_for_floats_and_gain_broadcast():
    m = parse_mission({"payload": {"mass_kg": 10}, "controller": {"formation": {"mu": 3}}}, "x")
    assert m.payload.mass_kg == 10.0 and isinstance(m.payload.mass_kg, float)
    assert m.controller.formation.mu == (3.0, 3.0, 3.0)


def test_degrees_converted():
    m = parse_mission({"controller": {"yaw_deg": 90},
                       "initial": {"payload_attitude_deg": [0, 0, 45]}}, "x")
    assert m.controller.yaw_rad == pytest.approx(math.pi / 2)
    assert m.initial.payload_attitude_rad[2] == pytest.approx(math.pi / 4)


def test_new_field_edges():
    m = parse_mission({"cables": {"tension_min_n": 0}, "reference": {"takeoff_blend_s": 0},
                       "controller": {"max_tilt_deg": 80}}, "x")
    assert (m.cables.tension_min_n, m.reference.takeoff_blend_s,
            m.controller.max_tilt_deg) == (0.0, 0.0, 80.0)
    for data, msg in [
        ({"cables": {"tension_min_n": -1}}, "x: cables.tension_min_n: got -1.0; "
         "must be a number >= 0"),
        ({"reference": {"takeoff_blend_s": -1}}, "x: reference.takeoff_blend_s: got -1.0; "
         "must be a number >= 0"),
        ({"controller": {"max_tilt_deg": 0}}, "x: controller.max_tilt_deg: got 0.0; "
         "must be a tilt in (0, 80] degrees"),
        # defaults that clash with other values say so
        ({"cables": {"tension_max_n": 4}}, "x: cables.tension_min_n: got 5 (the default); "
         "must be below cables.tension_max_n = 4, so set cables.tension_min_n lower too"),
    ]:
        with pytest.raises(MissionError) as e:
            parse_mission(data, "x")
        assert str(e.value) == msg


def test_check_shows_new_fields(capsys):
    assert cli.main(["check"]) == 0
    out = capsys.readouterr().out
    for line in ("tension_min_n            5", "takeoff_blend_s          0",
                 "max_tilt_deg             45", "q_max                    [30, 30, 30]",
                 "k_max                    [3, 3, 3]"):
        assert line in out


def test_origin_default_and_given(write):
    """[origin]: PX4 SITL's home unless given; the poles and the date line are allowed."""
    assert load_mission(None).origin.as_tuple() == (47.397742, 8.545594, 488.0)
    m = load_mission(write("[origin]\nlat_deg = -33.86\nlon_deg = 151\n"))
    assert m.origin.as_tuple() == (-33.86, 151.0, 488.0)
    assert m.to_dict()["origin"] == {"lat_deg": -33.86, "lon_deg": 151.0, "alt_m": 488.0}
    assert parse_mission(m.to_dict(), m.source) == m
    edge = parse_mission({"origin": {"lat_deg": -90, "lon_deg": 180, "alt_m": -1000}}, "x")
    assert edge.origin.as_tuple() == (-90.0, 180.0, -1000.0)


def test_sitl_origin_flag_overrides_the_mission():
    from quadlift.sitl_cmd import origin_of

    m = parse_mission({"origin": {"lat_deg": 10, "lon_deg": 20, "alt_m": 30}}, "x")
    assert origin_of(None, m, cli.CliError) == (10.0, 20.0, 30.0)
    assert origin_of("-1.5,2.5,3", m, cli.CliError) == (-1.5, 2.5, 3.0)
    for bad in ("91,0,0", "1,2", "a,b,c", "1,2,nan"):
        with pytest.raises(cli.CliError) as e:
            origin_of(bad, m, cli.CliError)
        assert str(e.value) == (f"--origin: got {bad!r}; must be LAT,LON,ALT with "
                                "-90 <= LAT <= 90, -180 <= LON <= 180, ALT finite")


LINK_TOML = """\
seed = 5
[link]
seed = 7
loss = 0.1
delay_ms = 25
jitter_ms = 5
[link.api_down]
loss = 0.2
[link.payload]
delay_ms = 10
reorder = 1
[[link.outages]]
start_s = 30
duration_s = 2
vehicles = [1, 3]
links = ["api", "payload"]
[[link.outages]]
start_s = 80.5
duration_s = 40
"""


def test_link_shorthand_overrides_and_outages(write):
    """[link]: the shorthand sets every channel, a channel's table overrides it key by key."""
    m = load_mission(write(LINK_TOML))
    lk = m.link
    assert lk.seed == 7 and lk.active
    shorthand = Channel(loss=0.1, delay_ms=25.0, jitter_ms=5.0)
    assert lk.api_up == lk.gcs_up == lk.gcs_down == shorthand
    assert lk.api_down == Channel(loss=0.2, delay_ms=25.0, jitter_ms=5.0)
    assert lk.payload == Channel(loss=0.1, delay_ms=10.0, jitter_ms=5.0, reorder=1.0)
    assert [lk.channel(c) for c in CHANNELS] == [lk.api_up, lk.api_down, lk.gcs_up, lk.gcs_down,
                                                 lk.payload]
    with pytest.raises(ValueError, match="^channel must be one of api_up, api_down, gcs_up, gcs_down, "
                                         "payload, got 'api'$"):
        lk.channel("api")
    assert lk.outages == (Outage(30.0, 2.0, (1, 3), ("api", "payload")),
                          Outage(80.5, 40.0, (), OUTAGE_LINKS))
    o = lk.outages[0]
    assert o.covers(30.0) and o.covers(31.999) and not o.covers(32.0) and not o.covers(29.9)
    assert o.hits(3, "api") and o.hits(1, "payload") and not o.hits(2, "api") and not o.hits(1, "gcs")
    assert lk.outages[1].hits(4, "gcs")
    # written back fully resolved: no shorthand, every channel in full, lists for the outages
    d = m.to_dict()["link"]
    assert set(d) == {"seed", *CHANNELS, "outages"}
    assert d["api_down"] == {"loss": 0.2, "delay_ms": 25.0, "jitter_ms": 5.0, "duplicate": 0.0,
                             "reorder": 0.0}
    assert d["outages"] == [
        {"start_s": 30.0, "duration_s": 2.0, "vehicles": [1, 3], "links": ["api", "payload"]},
        {"start_s": 80.5, "duration_s": 40.0, "vehicles": [], "links": ["api", "gcs", "payload"]}]
    json.dumps(m.to_dict())
    assert parse_mission(m.to_dict(), m.source) == m
    assert parse_mission(json.loads(json.dumps(m.to_dict())), m.source) == m


def test_link_defaults_and_seed():
    """A perfect link unless told; link.seed follows the mission seed like wind.seed."""
    assert not Channel().active and Channel(reorder=0.5).active
    assert not Link().active
    assert Link(outages=(Outage(1.0, 1.0),)).active
    assert Link(gcs_down=Channel(duplicate=0.01)).active
    assert parse_mission({"seed": 7}, "x").link.seed == 7
    assert parse_mission({"seed": 7, "link": {"seed": 3}}, "x").link.seed == 3
    m = load_mission(None).with_seed(11)
    assert (m.seed, m.wind.seed, m.link.seed) == (11, 11, 11)
    # edges: delay at its bound, jitter equal to delay, reorder 1, every vehicle listed
    m = parse_mission({"link": {
        "delay_ms": 10000, "jitter_ms": 10000, "reorder": 1, "duplicate": 0.5,
        "outages": [{"start_s": 0, "duration_s": 0.001, "vehicles": [4, 1, 2, 3],
                     "links": ["gcs"]}]}}, "x")
    assert m.link.gcs_up == Channel(delay_ms=10000.0, jitter_ms=10000.0, duplicate=0.5, reorder=1.0)
    assert m.link.outages[0].vehicles == (4, 1, 2, 3)
    assert parse_mission(m.to_dict(), "x") == m


def test_safety_defaults_given_and_round_trip(write):
    """[safety]: the check time defaults to the first window; check_from_s written only if given."""
    m = load_mission(None)
    assert m.safety.check_time(m) == 10.0
    assert "check_from_s" not in m.to_dict()["safety"]
    assert m.to_dict()["safety"] == {"payload_error_m": 2.0, "startup_error_m": 30.0,
                                     "altitude_floor_m": -5.0, "max_cable_angle_deg": 60.0}
    short = parse_mission({"duration_s": 20, "events": [], "windows": []}, "x")
    assert short.safety.check_time(short) is None  # the station: once the payload is within the bound
    later = parse_mission({"windows": [{"name": "b", "t0_s": 40, "t1_s": 50},
                                       {"name": "a", "t0_s": 5, "t1_s": 30}]}, "x")
    assert later.safety.check_time(later) == 5.0  # the earliest window, not the first listed
    m = load_mission(write("[safety]\npayload_error_m = 1.5\nstartup_error_m = 1.5\n"
                           "check_from_s = 0\naltitude_floor_m = -2.5\nmax_cable_angle_deg = 45\n"))
    assert m.safety == Safety(1.5, 1.5, 0.0, -2.5, 45.0)
    assert m.safety.check_time(m) == 0.0
    assert m.to_dict()["safety"]["check_from_s"] == 0.0
    assert parse_mission(m.to_dict(), m.source) == m
    assert parse_mission(json.loads(json.dumps(m.to_dict())), m.source) == m


def test_empty_events_and_windows():
    m = parse_mission({"duration_s": 20, "events": [], "windows": []}, "x")
    assert m.events == () and m.windows == ()


def test_wind_seed_follows_mission_seed():
    assert parse_mission({"seed": 7}, "x").wind.seed == 7
    assert parse_mission({"seed": 7, "wind": {"seed": 3}}, "x").wind.seed == 3
    m = load_mission(None).with_seed(11)
    assert (m.seed, m.wind.seed) == (11, 11)


@pytest.mark.parametrize("n", [3, 5, 6, 8])
def test_other_vehicle_counts_get_sound_defaults(n):
    m = parse_mission({"vehicles": {"count": n}}, "x")
    assert m.n == n
    b = m.payload.attachments()
    assert b.shape == (n, 3)
    assert np.all(np.abs(b) <= 0.5 + 1e-12)
    dirs = m.formation.desired_directions()
    assert dirs.shape == (n, 3)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    # every cable leans outward, away from the payload's vertical axis
    assert np.all(np.einsum("ij,ij->i", dirs[:, :2], b[:, :2]) > 0)


def test_paper_cables_lean_outward():
    m = load_mission(None)
    dirs = m.formation.desired_directions()
    b = m.payload.attachments()
    assert np.all(np.sign(dirs[:, :2]) == np.sign(b[:, :2]))
    assert cable_direction(0.0, 0.0) == pytest.approx([0, 0, 1])


def test_hover_tension_matches_findings():
    # docs/DEVIATIONS.md, finding 1: m_P g / (4 cos(phi) cos(theta)) = 35.83 N
    m = load_mission(None)
    d = m.formation.desired_directions().T
    f = np.linalg.lstsq(d, [0, 0, m.payload.mass_kg * m.gravity_m_s2], rcond=None)[0]
    assert f == pytest.approx([35.83] * 4, abs=0.01)


def test_helpers():
    m = load_mission(None)
    assert m.payload_at(59.999) == (12.0, (0.3, 0.3, 0.65))
    assert m.payload_at(60.0) == (2.5, (0.15, 0.15, 0.32))
    mp, jp = m.nominal_payload()
    assert mp == pytest.approx(18.0) and jp == pytest.approx((0.45, 0.45, 0.975))
    assert m.nominal_vehicle()[0] == pytest.approx(6.0)
    p = parse_mission({"nominal": {"applies_to": "payload", "mass_error": -0.5}}, "x")
    assert p.nominal_payload()[0] == pytest.approx(6.0)
    assert p.nominal_vehicle() == (4.0, (0.05, 0.05, 0.075))
    assert np.array_equal(m.gravity, [0, 0, -9.81])
    assert m.hover_thrust_need_n() == pytest.approx(7 * 9.81)


def test_replace_revalidates():
    m = load_mission(None)
    m2 = m.replace(duration_s=20.0, events=(), windows=())
    assert m2.duration_s == 20.0 and m.duration_s == 100.0
    with pytest.raises(MissionError) as e:
        m.replace(duration_s=30.0)
    assert str(e.value) == ("<defaults> (after replace): events[0].t_s: got 60.0; "
                            "must be within [0, duration_s = 30]")


def test_frozen():
    m = load_mission(None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.duration_s = 5.0  # type: ignore[misc]


# --------------------------------------------------------------------------------------
# quadlift check


def test_cli_sets_mavlink2():
    assert os.environ.get("MAVLINK20") == "1"


def test_check_good_file(repo_root, capsys):
    assert cli.main(["check", str(repo_root / "missions" / "paper.toml")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("mission paper")
    for title in ("[vehicles]", "[payload]", "[formation]", "[[events]]", "[controller.attitude]",
                  "[rates]", "[derived]"):
        assert title in out
    assert "desired_roll_deg         [25, -25, -25, 25]" in out


def test_check_json(repo_root, capsys):
    path = str(repo_root / "missions" / "hover.toml")
    assert cli.main(["check", "--json", path]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == load_mission(path).to_dict()


def test_check_defaults(capsys):
    assert cli.main(["check"]) == 0
    assert "(<defaults>)" in capsys.readouterr().out


def test_check_bad_file(write, capsys):
    path = write("[payload]\nmass_kg = -3.0\n")
    assert cli.main(["check", path]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == f"error: {BAD}: payload.mass_kg: got -3.0; must be a positive number\n"


def test_check_missing_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["check", "missions/nope.toml"]) == 2
    assert capsys.readouterr().err == "error: missions/nope.toml: file not found\n"


def test_version_and_usage(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == "quadlift 0.1.0"
    assert cli.main([]) == 2
    assert cli.main(["no-such-command"]) == 2


def test_command_registration(monkeypatch, capsys):
    mod = types.ModuleType("_fake_quadlift_cmd")

    def register(sub):
        p = sub.add_parser("hello", help="say hello")
        p.add_argument("--name", default="world")
        p.set_defaults(func=lambda args: print(f"hello {args.name}") or 0)

    mod.register = register
    monkeypatch.setitem(sys.modules, "_fake_quadlift_cmd", mod)
    monkeypatch.setattr(cli, "COMMANDS", [*cli.COMMANDS, "_fake_quadlift_cmd:register"])
    assert cli.main(["hello", "--name", "quad"]) == 0
    assert capsys.readouterr().out == "hello quad\n"


def test_check_as_subprocess(repo_root):
    env = dict(os.environ)
    env.pop("MAVLINK20", None)
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "check", "missions/paper.toml"],
                       cwd=repo_root, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("mission paper  (missions/paper.toml)")
    bad = subprocess.run([sys.executable, "-m", "quadlift.cli", "check", "missions/nope.toml"],
                         cwd=repo_root, capture_output=True, text=True, env=env, timeout=60)
    assert bad.returncode == 2
    assert bad.stderr == "error: missions/nope.toml: file not found\n"


# --------------------------------------------------------------------------------------
# what check accepts flies


@pytest.mark.parametrize("n", [3, 5, 6, 8])
def test_the_default_formation_of_any_count_holds_the_payload_still(n):
    """Radial cables on a regular N-gon: exact static balance with equal tensions, the same
    vertical share as the paper's square."""
    from quadlift.geometry import cable_directions, static_tensions

    m = parse_mission({"vehicles": {"count": n}}, "<test>")
    for roll, pitch in ((m.formation.desired_roll_rad, m.formation.desired_pitch_rad),
                        (m.formation.initial_roll_rad, m.formation.initial_pitch_rad)):
        d = cable_directions(roll, pitch)
        t, resid = static_tensions(np.asarray(m.payload.attachments_m), d, np.eye(3), 117.72)
        assert resid < 1e-9 and np.ptp(t) < 1e-9 and (t > 0).all()
    cos = cable_directions(m.formation.desired_roll_rad, m.formation.desired_pitch_rad)[2]
    assert np.allclose(cos, np.cos(np.radians(25.0)) ** 2)


def test_a_start_that_cannot_be_balanced_is_refused_in_one_line():
    with pytest.raises(MissionError) as e:
        parse_mission({"formation": {"initial_roll_deg": [40.0] * 4, "initial_pitch_deg": [0.0] * 4}},
                      "m.toml")  # every cable leaning the same way
    assert str(e.value).startswith("m.toml: formation.initial_roll_deg: the initial cable angles cannot "
                                   "hold the payload still (balance missed by ")
    assert "\n" not in str(e.value)


def test_more_vehicles_than_the_port_plan_holds_are_refused_by_check(tmp_path, repo_root):
    path = tmp_path / "many.toml"
    path.write_text("[vehicles]\ncount = 33\n")
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "check", str(path)], capture_output=True,
                       text=True, timeout=60, cwd=repo_root)
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"error: {path}: vehicles.count: got 33; must be at most 32 (the fleet's UDP port plan and "
        "system ids, docs/SITL.md)")


def test_the_port_plan_skips_the_gcs_port_past_ten_vehicles():
    from quadlift.mavlink_bridge.ports import MAX_VEHICLES, api_port

    from quadlift.sitl_cmd import port_clash

    api = [api_port(14540, i) for i in range(MAX_VEHICLES)]
    assert api[:10] == list(range(14540, 14550)) and api[10] == 14551 and 14550 not in api
    assert port_clash(MAX_VEHICLES, 14550, 18570, 14540, 14580) is None  # the defaults hold 32
    # bases that overlap are named with the first port two vehicles would share
    assert port_clash(16, 14550, 18570, 14540, 14555) == (
        "vehicles.count: 16 vehicles do not fit these ports: vehicle 15's --api-remote-base port = 14555 "
        "is also vehicle 1's --api-local-base port; move the bases apart (--api-remote-base, "
        "--api-local-base, --gcs-local-base, --gcs-port) or fly fewer vehicles")
    assert port_clash(4, 14550, 65534, 14540, 14580) == (
        "vehicles.count: vehicle 3's --gcs-local-base port would be 65536, outside 1..65535")
