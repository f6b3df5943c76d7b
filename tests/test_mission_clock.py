"""The station's mission clock (quadlift.control.clock): paused by a hold, eased back in."""

import pytest

from quadlift.control.clock import MissionClock


def test_the_clock_runs_at_sim_speed_until_a_hold():
    c = MissionClock(3.0)
    assert c.at(12.5) == (12.5, 1.0, 0.0)


def test_a_resumed_clock_starts_from_rest_and_ends_half_its_ramp_behind():
    """Resumed at mission time 30.6 at sim time 32.1: rate 0 at first, the distance and rate it
    reports are its own derivatives, sim speed after the ramp with the shift fixed."""
    c = MissionClock(3.0)
    c.resume(32.1, 30.6)
    assert c.at(32.1) == (30.6, 0.0, 0.0)
    h = 1e-6
    for t in (32.5, 33.6, 34.9):
        m, rate, rate_dot = c.at(t)
        assert rate == pytest.approx((c.at(t + h)[0] - c.at(t - h)[0]) / (2 * h), rel=1e-5)
        assert rate_dot == pytest.approx((c.at(t + h)[1] - c.at(t - h)[1]) / (2 * h), rel=1e-4)
        assert 30.6 < m < 30.6 + (t - 32.1)
    assert c.at(35.1) == pytest.approx((30.6 + 1.5, 1.0, 0.0))
    assert c.shift_s == pytest.approx(32.1 - 30.6 + 1.5)
    assert c.at(40.0) == pytest.approx((40.0 - c.shift_s, 1.0, 0.0))


def test_a_paused_clock_eases_to_rest_and_resumes_where_it_stopped():
    """An operator's Hold at sim time 50 (the clock at sim speed): the rate falls from 1 to 0 along
    the ramp, the mission time it reports is the rate's integral, it stands half a ramp on, and a
    resume starts from there, from rest."""
    c = MissionClock(3.0)
    c.pause(50.0)
    assert c.paused and c.at(50.0) == (50.0, 1.0, 0.0)
    h = 1e-6
    for t in (50.4, 51.5, 52.7):
        m, rate, rate_dot = c.at(t)
        assert 0.0 < rate < 1.0
        assert rate == pytest.approx((c.at(t + h)[0] - c.at(t - h)[0]) / (2 * h), rel=1e-5)
        assert rate_dot == pytest.approx((c.at(t + h)[1] - c.at(t - h)[1]) / (2 * h), rel=1e-4)
    assert c.at(53.0) == pytest.approx((51.5, 0.0, 0.0)) and c.at(70.0) == pytest.approx((51.5, 0.0, 0.0))
    c.resume(70.0, c.at(70.0)[0])
    assert not c.paused and c.at(70.0) == (51.5, 0.0, 0.0)
    assert c.at(80.0) == pytest.approx((51.5 + 10.0 - 1.5, 1.0, 0.0))


def _line(t):
    """A route along x at 1 m/s: (p, v, a)."""
    import numpy as np

    return np.array([t, 0.0, 5.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)


def test_a_take_over_joins_the_route_where_the_payload_was_left_however_long_ago():
    """A station started again at sim time 40 s over a payload its fleet held at x = 12.3 m (on
    the route at mission time 12.3 s): the clock resumes there, from rest."""
    from quadlift.control.clock import take_over

    c = MissionClock(3.0)
    tm, far = take_over(c, _line, [12.3, 0.4, 5.0], 40.0)
    assert tm == pytest.approx(12.3, abs=0.011) and far == pytest.approx(0.4, abs=1e-3)
    assert c.at(40.0) == (pytest.approx(tm), 0.0, 0.0)
    assert c.at(43.0)[1] == pytest.approx(1.0)


def test_a_payload_off_its_route_at_take_over_leaves_the_clock_alone():
    from quadlift.control.clock import TAKEOVER_NEAR_M, take_over

    c = MissionClock(3.0)
    assert take_over(c, _line, [12.3, TAKEOVER_NEAR_M + 0.1, 5.0], 40.0) is None
    assert c.at(41.0) == (41.0, 1.0, 0.0)


def test_a_take_over_on_a_route_that_crosses_itself_joins_its_latest_pass():
    import numpy as np

    from quadlift.control.clock import take_over

    def loop(t):  # a circle of period 10 s: the same point at 2.5 s and 12.5 s
        a = 2 * np.pi * t / 10.0
        return np.array([np.cos(a), np.sin(a), 5.0]), np.zeros(3), np.zeros(3)

    tm, _ = take_over(MissionClock(3.0), loop, [0.0, 1.0, 5.0], 14.0)
    assert tm == pytest.approx(12.5, abs=0.011)


def test_a_take_over_keeps_a_nearer_earlier_pass_over_a_later_one_farther_off():
    """Passes 0.05 m and 0.5 m from the payload: the nearer joins, whatever the later one."""
    import numpy as np

    from quadlift.control.clock import take_over

    def drifting_loop(t):  # a circle of period 10 s whose centre moves 0.045 m/s along y
        a = 2 * np.pi * t / 10.0
        return np.array([np.cos(a), np.sin(a) + 0.045 * t, 5.0]), np.zeros(3), np.zeros(3)

    tm, far = take_over(MissionClock(3.0), drifting_loop, [0.0, 1.0 + 0.045 * 2.5 + 0.05, 5.0], 14.0)
    assert tm == pytest.approx(2.5, abs=0.1) and far < 0.1
