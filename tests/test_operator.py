"""An operator's orders in flight (quadlift.control.operation: go_to, rejoin, return_home), flown
in process on missions/lift.toml with the paper's gusts: closed-loop outcomes. The same orders
over MAVLink, from the payload vehicle, are in tests/test_payload_vehicle.py."""

from pathlib import Path

import numpy as np

import quadlift.inprocess as inprocess
from quadlift.control.operation import Operation
from quadlift.inprocess import run_mission
from quadlift.overrides import mission_with

LIFT = Path(__file__).resolve().parents[1] / "missions" / "lift.toml"
SPEED, ACCEL = 1.0, 0.5


def fly_with(monkeypatch, mission, script):
    """Fly ``mission`` in process, calling ``script(op, t, p_p, v_p)`` before every tick."""
    made = inprocess.make_controller

    def make(m, kind):
        op = made(m, kind)
        assert isinstance(op, Operation)

        def update(t, p_p, v_p, q_p, quad_p, quad_v, dt=None):
            script(op, t, np.array(p_p), np.array(v_p))
            return Operation.update(op, t, p_p, v_p, q_p, quad_p, quad_v, dt)

        op.update = update
        return op

    monkeypatch.setattr(inprocess, "make_controller", make)
    return run_mission(mission)


def test_a_go_to_holds_at_its_point_the_route_is_rejoined_and_the_return_sets_down_at_home(monkeypatch):
    """10 s into the route, a go-to 5.4 m away (4, -3, +2 m): the payload comes to rest within
    0.3 m of it and holds there; rejoined 25 s later, it is back on its route (within 0.3 m of it
    from 3 s after the rejoin's end); 10 s on, a return sets it down within 0.3 m of where it
    lifted off, and the fleet lands: status completed, the detours in the phase record."""
    m = mission_with(str(LIFT), {"mass_error": 0.5})
    seen = {"goto": None, "hold_err": [], "route_err": [], "rejoined": None, "rtl": False}

    def script(op, t, p, v):
        if op.phase == "route" and seen["goto"] is None and t - op.route_start_s >= 10.0:
            goal = p + np.array([4.0, -3.0, 2.0])
            assert op.go_to(t, p, v, goal, SPEED, ACCEL)
            seen["goto"] = (t, goal, op._path[1])
        elif op.phase == "goto":
            t0, goal, dur = seen["goto"]
            if t - t0 >= dur + 2.0:
                seen["hold_err"].append(float(np.linalg.norm(p - goal)))
            if t - t0 >= 25.0:
                assert op.rejoin(t, p, v, SPEED, ACCEL)
        elif op.phase == "route" and seen["goto"] is not None:
            if seen["rejoined"] is None:
                seen["rejoined"] = t
            if t - seen["rejoined"] >= 3.0:
                seen["route_err"].append(float(np.linalg.norm(op.inner.tick.error)))
            if t - seen["rejoined"] >= 10.0 and not seen["rtl"]:
                assert op.return_home(t, p, v, SPEED, ACCEL)
                seen["rtl"] = True

    s, log = fly_with(monkeypatch, m, script)
    assert s["status"] == "completed", s["reason"]
    phases = [(p["phase"], p["outcome"]) for p in s["operation"]["phases"]]
    assert phases == [("takeoff", "completed"), ("pickup", "completed"), ("climb", "completed"),
                      ("route", "interrupted"), ("goto", "completed"), ("rejoin", "completed"),
                      ("route", "interrupted"), ("return", "completed"), ("transfer", "completed"),
                      ("setdown", "completed"), ("slacken", "completed"), ("land", "completed"),
                      ("done", "completed")], phases
    assert max(seen["hold_err"]) < 0.3, max(seen["hold_err"])
    assert max(seen["route_err"]) < 0.3, max(seen["route_err"])
    end = log.arrays()["payload_pos"][-1]
    assert np.hypot(*end[:2]) < 0.3 and abs(end[2] - 0.5) < 0.01, end  # at rest where it lifted off
    assert s["crashes"] == []


def test_orders_outside_the_flying_phases_are_refused():
    """On the ground (take-off, pickup) no go-to, return or rejoin: each says False and the
    operation is unchanged."""
    from quadlift.control.registry import make_controller

    op = make_controller(mission_with(str(LIFT), {}))
    p, v = np.array([0.0, 0.0, 0.5]), np.zeros(3)
    assert not op.go_to(0.0, p, v, p + 5.0, SPEED, ACCEL)
    assert not op.return_home(0.0, p, v, SPEED, ACCEL)
    assert not op.rejoin(0.0, p, v, SPEED, ACCEL)
    assert [r.name for r in op.timeline] == ["takeoff"]


def test_every_phase_has_a_name_on_the_wire_and_a_mode_on_the_payload_vehicle():
    """The station's view record and the payload vehicle name each phase the operation can enter
    (a phase missing from either ended a flight that entered it)."""
    from quadlift.gcs.payload_vehicle import PHASES as MODES
    from quadlift.mavlink_bridge.station_wire import PHASES as WIRE

    names = set(inspect_phases())
    assert names <= set(WIRE) and names <= set(MODES), (names - set(WIRE), names - set(MODES))


def inspect_phases():
    """Every phase name the operation's source enters (``_enter(t, "name")``)."""
    import inspect
    import re

    from quadlift.control import operation

    src = inspect.getsource(operation)
    return set(re.findall(r'_enter\(t, "(\w+)"\)', src)) | {"takeoff"} | set(operation.DETOUR_PHASES)
