"""The lost-vehicle watch and the carry-on test (quadlift.control.loss): pure, no flight."""

import numpy as np

from quadlift.control.loss import LOSS_DISTANCE_M, LOSS_HOLD_S, LossWatch, carry_on_without
from quadlift.mission import load_mission


def _err(n, away=(), far=2.0 * LOSS_DISTANCE_M):
    e = np.full((n, 3), 0.01)
    for i in away:
        e[i] = (far, 0.0, 0.0)
    return e


def test_one_vehicle_out_of_its_slot_for_the_hold_is_lost_once():
    w = LossWatch(4, check_from_s=10.0)
    assert w.update(5.0, _err(4, [1])) == []  # before the watch begins
    assert w.update(10.0, _err(4)) == []
    assert w.update(10.01, _err(4, [1])) == []
    assert w.update(10.01 + 0.5 * LOSS_HOLD_S, _err(4, [1])) == []
    assert w.update(10.01 + LOSS_HOLD_S, _err(4, [1])) == [1]
    assert w.update(10.5, _err(4, [1])) == [] and w.lost == [1]


def test_after_a_hold_a_vehicle_is_watched_again_only_once_back_in_its_slot():
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4))
    w.rearm()  # the station re-engaged after holding the fleet
    for t in np.arange(0.01, 1.0, 0.01):  # vehicle 2 on its way back from where Hold left it
        assert w.update(t, _err(4, [2])) == []
    w.update(1.0, _err(4))  # back in its slot: watched again
    assert w.update(1.01, _err(4, [2])) == [] and w.update(1.01 + LOSS_HOLD_S, _err(4, [2])) == [2]


def test_a_vehicle_the_station_has_not_heard_from_is_not_judged():
    """Its state is the station's extrapolation (its position stream stopped): however far that
    drifts, the vehicle is not called lost (it was, before the stale check held the fleet, in
    tests/test_gcs.py's 1.5 s telemetry silence at the simulator's 2x); heard again, it is."""
    w = LossWatch(4, check_from_s=0.0)
    w.update(0.0, _err(4))
    unheard = [True, True, True, False]
    for t in np.arange(0.01, 1.0, 0.01):
        assert w.update(t, _err(4, [3]), unheard) == []
    assert w.update(1.0, _err(4, [3])) == [] and w.update(1.0 + LOSS_HOLD_S, _err(4, [3])) == [3]


def test_a_formation_thrown_off_as_a_whole_or_never_in_its_slots_loses_nothing():
    w = LossWatch(4, check_from_s=0.0)
    for t in np.arange(0.0, 1.0, 0.01):
        assert w.update(t, _err(4, [0, 1, 2, 3])) == []  # never in its slots
    w.update(1.0, _err(4))
    for t in np.arange(1.01, 2.0, 0.01):
        assert w.update(t, _err(4, [0, 2])) == []  # two at once: not one vehicle's failure
    assert w.lost == []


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
    w.update(0.0, _err(4))
    assert w.update(0.01, _err(4, [2])) == [] and w.update(0.01 + LOSS_HOLD_S, _err(4, [2])) == [2]
    r = respond(mission, w, 2, 0.06, ctrl, ctrl, np.zeros(3), np.zeros(3))
    assert r.released and not r.carry_on and ctrl.set_down == 1 and ctrl.dropped == [2]
    assert r.reason.startswith("vehicle 3 stopped flying its setpoints at t = 0.06 s; the 3 cables left")
    for t in np.arange(0.1, 2.0, 0.01):  # vehicle 2 pulled off its slot alone, then vehicle 4
        assert w.update(t, _err(4, [1] if t < 1.0 else [3])) == []
    assert w.lost == [2] and ctrl.dropped == [2]


def test_while_the_cables_left_carry_the_payload_the_watch_goes_on():
    from quadlift.control.loss import respond

    mission = load_mission("missions/hexa.toml")
    w, ctrl = LossWatch(6, check_from_s=0.0), _SettingDown()
    w.update(0.0, _err(6))
    assert w.update(0.01, _err(6, [1])) == [] and w.update(0.01 + LOSS_HOLD_S, _err(6, [1])) == [1]
    r = respond(mission, w, 1, 0.06, ctrl, ctrl, np.zeros(3), np.zeros(3))
    assert r.released and r.carry_on and r.reason is None and ctrl.set_down == 0
    w.update(0.5, _err(6, [1]))  # (the released one is out of its slot for good)
    assert w.update(0.6, _err(6, [1, 4])) == [] and w.update(0.6 + LOSS_HOLD_S, _err(6, [1, 4])) == [4]
