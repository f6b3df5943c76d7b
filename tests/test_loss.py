"""The lost-vehicle watch and the carry-on test (quadlift.control.loss): pure, no flight."""

import math

import numpy as np
import pytest

from quadlift.control.loss import (
    ASIDE_TILT_RAD,
    LOSS_DISTANCE_M,
    LOSS_HOLD_S,
    LOSS_TILT_HOLD_S,
    LOSS_TILT_RAD,
    OFF_SLOT_TILT_RAD,
    LossWatch,
    carry_on_without,
    tilt_errors,
)
from quadlift.mission import load_mission

TUMBLING = LOSS_TILT_RAD + 0.2
ASIDE = 0.5 * (OFF_SLOT_TILT_RAD + LOSS_TILT_RAD)  # tilted, not tumbling
ON = 0.5 * ASIDE_TILT_RAD  # flying its target


def _err(n, away=(), far=2.0 * LOSS_DISTANCE_M):
    e = np.full((n, 3), 0.01)
    for i in away:
        e[i] = (far, 0.0, 0.0)
    return e


def _tilt(n, **by_vehicle):
    """Tilt errors (rad): ON for every vehicle but those named, e.g. _tilt(4, v1=TUMBLING)."""
    t = np.full(n, ON)
    for k, v in by_vehicle.items():
        t[int(k[1:])] = v
    return t


def test_the_tilt_error_is_the_angle_between_the_thrust_axes():
    level = np.array([[1.0, 0.0, 0.0, 0.0]] * 3)
    tg = np.array([[0.0, 0.0, 0.0, 50.0], [0.3, 0.0, 1.0, 50.0], [0.0, -0.4, 2.0, 50.0]])
    out = np.zeros(3)
    tilt_errors(level, tg, out)
    np.testing.assert_allclose(out, [0.0, 0.3, 0.4], atol=1e-12)  # yaw turns no thrust axis
    a = 0.7  # a vehicle rolled by a, told to roll by a: none
    tilt_errors(np.array([[math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]]), np.array([[a, 0.0, 0.0, 1.0]]),
                out[:1])
    assert out[0] == pytest.approx(0.0, abs=1e-7)


def test_a_vehicle_tumbling_alone_is_lost_once_even_in_its_slot():
    w = LossWatch(4, check_from_s=10.0)
    assert w.update(5.0, _err(4), _tilt(4, v1=TUMBLING)) == []  # before the watch begins
    assert w.update(10.0, _err(4), _tilt(4, v1=TUMBLING)) == []
    assert w.update(10.0 + 0.5 * LOSS_TILT_HOLD_S, _err(4), _tilt(4, v1=TUMBLING)) == []
    assert w.update(10.0 + LOSS_TILT_HOLD_S, _err(4), _tilt(4, v1=TUMBLING)) == [1]
    assert w.update(10.5, _err(4, [1]), _tilt(4, v1=TUMBLING)) == [] and w.lost == [1]


def test_a_flying_vehicle_pulled_off_its_slot_is_never_lost():
    """Issue 28: a formation loosened by a delayed link (or a drop) moved a flying vehicle 0.5 m
    off its slot, and the slot-only watch ended the flight."""
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4), _tilt(4))
    for t in np.arange(0.01, 2.0, 0.01):
        assert w.update(t, _err(4, [2], far=5.0), _tilt(4)) == []
    assert w.lost == []


def test_a_tilted_vehicle_alone_off_its_slot_for_the_hold_is_lost():
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4), _tilt(4))
    assert w.update(0.01, _err(4, [2]), _tilt(4, v2=ASIDE)) == []
    assert w.update(0.01 + 0.5 * LOSS_HOLD_S, _err(4, [2]), _tilt(4, v2=ASIDE)) == []
    assert w.update(0.01 + LOSS_HOLD_S, _err(4, [2]), _tilt(4, v2=ASIDE)) == [2]


def test_a_formation_thrown_about_loses_nothing():
    """Several vehicles tumbling, or off their slots, at once: no vehicle's failure (a drop to a
    sixth of the payload under gusts of 0.8 of its weight released ten flying vehicles one after
    another)."""
    w = LossWatch(4, check_from_s=0.0)
    for t in np.arange(0.0, 1.0, 0.01):
        assert w.update(t, _err(4, [0, 1, 2, 3]), _tilt(4, v0=ASIDE)) == []  # never in their slots
    for t in np.arange(1.0, 2.0, 0.01):
        assert w.update(t, _err(4), _tilt(4, v0=TUMBLING, v3=ASIDE)) == []  # two tilted at once
    w.update(2.0, _err(4), _tilt(4))
    for t in np.arange(2.01, 3.0, 0.01):
        assert w.update(t, _err(4, [0, 2]), _tilt(4, v0=ASIDE, v2=ASIDE)) == []  # two off at once
    assert w.lost == []


def test_after_a_hold_a_vehicle_is_watched_again_only_once_back_in_its_slot():
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4), _tilt(4))
    w.rearm()  # the station re-engaged after holding the fleet
    for t in np.arange(0.01, 1.0, 0.01):  # vehicle 2 on its way back from where Hold left it
        assert w.update(t, _err(4, [2]), _tilt(4, v2=ASIDE)) == []
    w.update(1.0, _err(4), _tilt(4))  # back in its slot: watched again
    assert w.update(1.01, _err(4, [2]), _tilt(4, v2=ASIDE)) == []
    assert w.update(1.01 + LOSS_HOLD_S, _err(4, [2]), _tilt(4, v2=ASIDE)) == [2]


def test_a_vehicle_the_station_has_not_heard_from_is_not_judged():
    """Its state is the station's extrapolation (its position stream stopped): however far that
    drifts, the vehicle is not called lost (it was, before the stale check held the fleet, in
    tests/test_gcs.py's 1.5 s telemetry silence at the simulator's 2x); heard again, it is."""
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4), _tilt(4))
    unheard = [True, True, True, False]
    for t in np.arange(0.01, 1.0, 0.01):
        assert w.update(t, _err(4, [3]), _tilt(4, v3=TUMBLING), unheard) == []
    assert w.update(1.0, _err(4, [3]), _tilt(4, v3=TUMBLING)) == []
    assert w.update(1.0 + LOSS_TILT_HOLD_S, _err(4, [3]), _tilt(4, v3=TUMBLING)) == [3]


def test_who_can_carry_on():
    ok, why = carry_on_without(load_mission("missions/hexa.toml"), [1])
    assert ok and why.startswith("the 5 cables left hold the payload"), why
    ok, why = carry_on_without(load_mission("missions/paper.toml"), [1])
    assert not ok and why.startswith("the 3 cables left cannot hold the payload still"), why
    ok, why = carry_on_without(load_mission("missions/hexa.toml"), [0, 1, 2, 3])
    assert not ok and why == "2 cable(s) left; at least 3 are needed"


class _SettingDown:
    """The two calls respond makes of a runner's controller and phase machine."""

    def __init__(self):
        self.dropped, self.set_down = [], 0

    def drop_vehicle(self, i):
        self.dropped.append(i)
        return True

    def set_down_now(self, t, p_p, v_p):
        self.set_down += 1
        return True


def test_once_the_cables_left_cannot_hold_the_payload_the_watch_stands_down():
    """The payload is then set down on cables that cannot hold it still, which pull the vehicles
    left off their slots: none of them is judged lost, nor released (a loaded CI run released
    all four one after another and dropped the payload)."""
    from quadlift.control.loss import respond

    mission = load_mission("missions/lift.toml")
    w, ctrl = LossWatch(4, check_from_s=0.0), _SettingDown()
    w.update(0.0, _err(4), _tilt(4))
    assert w.update(0.01, _err(4), _tilt(4, v2=TUMBLING)) == []
    assert w.update(0.01 + LOSS_TILT_HOLD_S, _err(4), _tilt(4, v2=TUMBLING)) == [2]
    r = respond(mission, w, 2, 0.06, ctrl, ctrl, np.zeros(3), np.zeros(3))
    assert r.released and not r.carry_on and ctrl.set_down == 1 and ctrl.dropped == [2]
    assert r.reason.startswith("vehicle 3 stopped flying its setpoints at t = 0.06 s; the 3 cables left")
    for t in np.arange(0.1, 2.0, 0.01):  # vehicle 2 pulled off its slot and tumbling alone, then vehicle 4
        who = 1 if t < 1.0 else 3
        assert w.update(t, _err(4, [who]), _tilt(4, **{f"v{who}": TUMBLING})) == []
    assert w.lost == [2] and ctrl.dropped == [2]


def test_while_the_cables_left_carry_the_payload_the_watch_goes_on():
    from quadlift.control.loss import respond

    mission = load_mission("missions/hexa.toml")
    w, ctrl = LossWatch(6, check_from_s=0.0), _SettingDown()
    w.update(0.0, _err(6), _tilt(6))
    assert w.update(0.01, _err(6), _tilt(6, v1=TUMBLING)) == []
    assert w.update(0.01 + LOSS_TILT_HOLD_S, _err(6), _tilt(6, v1=TUMBLING)) == [1]
    r = respond(mission, w, 1, 0.06, ctrl, ctrl, np.zeros(3), np.zeros(3))
    assert r.released and r.carry_on and r.reason is None and ctrl.set_down == 0
    w.update(0.5, _err(6, [1]), _tilt(6, v1=TUMBLING))  # (the released one falls, tumbling, for good)
    assert w.update(0.6, _err(6, [1]), _tilt(6, v4=TUMBLING)) == []
    assert w.update(0.6 + LOSS_TILT_HOLD_S, _err(6, [1]), _tilt(6, v4=TUMBLING)) == [4]
