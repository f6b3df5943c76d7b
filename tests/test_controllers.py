"""Every ground controller quadlift knows obeys the protocol the runners fly
(quadlift.control.base), and a user's class plugs in by import path, refused in one line when
it cannot fly."""

import subprocess
import sys

import numpy as np
import pytest

from quadlift.commands.run import mission_for
from quadlift.control.base import GroundControl
from quadlift.control.registry import BUILTIN, ControllerError, controller_class, make_controller
from quadlift.inprocess import run_mission
from quadlift.mission import MissionError
from tests.sitl_proc import ROOT
from tests.test_gcs import ENV

EXAMPLE = "examples.cascaded_pd:CascadedPD"
SPECS = [*BUILTIN, EXAMPLE]


@pytest.mark.parametrize("spec", SPECS)
def test_the_protocol(spec):
    """Built from a mission, it answers states with N finite targets within the vehicles'
    limits, keeps the fields the logs and the envelope read, and never needs the simulator."""
    m = mission_for(ROOT / "missions" / "hover.toml", mass_error=0.0)
    ctl = make_controller(m, spec)
    assert isinstance(ctl, GroundControl) and ctl.kind == spec
    p, q = np.asarray(m.initial.payload_position_m, float), np.array([1.0, 0.0, 0.0, 0.0])
    quads = p + ctl.attach_body + m.cables.rest_length_m * ctl.desired_directions
    for k in range(3):
        out = ctl.update(k * ctl.dt, p, np.zeros(3), q, quads, np.zeros((m.vehicle_count, 3)),
                         dt=ctl.dt if k == 2 else None)
        assert out.shape == (m.vehicle_count, 4) and np.isfinite(out).all()
        assert (out[:, 3] > 0).all() and (out[:, 3] <= m.vehicle.max_thrust_n).all()
        assert np.allclose(out[:, 2], m.controller.yaw_rad)
    # at its own hover the thrust carries the vehicle and its share of the payload, within 50 %
    share = (m.vehicle.mass_kg + m.payload.mass_kg / m.vehicle_count) * m.gravity_m_s2
    assert np.all(np.abs(out[:, 3] / share - 1.0) < 0.5), out[:, 3] / share
    t = ctl.tick
    assert t.ref.shape == t.error.shape == t.force.shape == (3,) and t.limited.shape == (m.vehicle_count,)
    assert np.allclose(t.error, t.ref - p)
    assert ctl.gains_p.shape == (2, 3) and ctl.gains_f.shape == (m.vehicle_count, 2, 3)
    assert ctl.accelerations(p, quads).shape == (m.vehicle_count + 1, 3)
    assert isinstance(ctl.qp_fallbacks, int)


@pytest.mark.parametrize("spec", ["asm", EXAMPLE])
def test_it_flies_the_hover_mission(spec):
    m = mission_for(ROOT / "missions" / "hover.toml", mass_error=0.0, controller=spec,
                    sets=["duration_s=12.0", 'windows=[{name = "hover", t0_s = 4.0, t1_s = 12.0}]'])
    s, _ = run_mission(m, m.controller.kind)
    assert s["status"] == "completed", s["reason"]
    assert s["windows"][0]["rms_m"]["norm"] < 0.2 and s["controller"] == spec


def test_a_users_controller_flies_through_the_protocol_boundary(tmp_path):
    """`quadlift fly --lockstep --controller module:Class`: the station imports it, the
    vehicles fly their onboard ASM attitude loop under it."""
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "fly", "missions/hover.toml", "--lockstep",
                        "--controller", EXAMPLE, "--mass-error", "0", "--set", "duration_s=6.0",
                        "--set", "safety.check_from_s=3.0", "--set",
                        'windows=[{name = "hover", t0_s = 3.0, t1_s = 6.0}]', "--quiet",
                        "--out", str(tmp_path / "out"), "--port-offset", "650"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.splitlines()[0] == "status: completed"


@pytest.mark.parametrize("spec, message", [
    ("nope", 'controller.kind: got "nope"; must be asm (adaptive sliding mode (the paper)), sm '),
    ("no_such_module:X", "controller.kind: no_such_module:X: cannot import 'no_such_module' (No module "
                         "named 'no_such_module')"),
    ("examples.cascaded_pd:Missing", "controller.kind: examples.cascaded_pd:Missing: module "
                                     "'examples.cascaded_pd' has no 'Missing'"),
    ("math:pi", "controller.kind: math:pi: is not a ground controller class (a subclass of "
                "quadlift.control.base.GroundControl)"),
])
def test_a_controller_that_cannot_fly_is_refused_in_one_line(spec, message):
    with pytest.raises(MissionError) as e:
        mission_for(None, controller=spec)
    assert message in str(e.value) and "\n" not in str(e.value)
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "run", "--controller", spec, "--quiet"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip() == f"error: {e.value}"


def test_builtin_names_are_one_class_in_three_modes():
    assert {controller_class(k) for k in BUILTIN} == {controller_class("asm")}
    with pytest.raises(ControllerError, match=r"^got 'a b'; must be asm "):
        controller_class("a b")
