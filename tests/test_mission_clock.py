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
