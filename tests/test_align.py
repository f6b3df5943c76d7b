"""The Smith predictor's integrator (quadlift.control.align): exact for piecewise-constant
accelerations, unchanged at a zero horizon."""

import numpy as np

from quadlift.control.align import CommandHistory, predict_attitude


def test_carry_integrates_each_command_over_its_own_interval():
    h = CommandHistory(2, size=4)
    h.add(0.0, np.array([[1.0, 0.0, 0.0], [0.0, -2.0, 0.0]]))
    h.add(1.0, np.array([[3.0, 0.0, 0.0], [0.0, 4.0, 0.0]]))
    p0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 5.0]])
    v0 = np.array([[0.5, 0.0, 0.0], [0.0, 1.0, 0.0]])
    p, v = h.carry(p0, v0, np.array([0.5, 0.0]), 2.0)
    # body 0: 0.5 s at 1 then 1 s at 3 from v = 0.5
    v_mid = 0.5 + 0.5 * 1.0
    assert np.allclose(v[0], [v_mid + 3.0, 0.0, 0.0])
    assert np.allclose(p[0], [1.0 + 0.5 * 0.5 + 0.5 * 0.25 + v_mid + 1.5, 0.0, 0.0])
    # body 1: 1 s at -2 then 1 s at 4 from v = 1
    assert np.allclose(v[1], [0.0, 1.0 - 2.0 + 4.0, 5.0 * 0.0])
    assert np.allclose(p[1], [0.0, (1.0 - 1.0) + (-1.0 + 2.0), 5.0])


def test_older_samples_than_the_history_use_its_oldest_command_and_the_ring_wraps():
    h = CommandHistory(1, size=2)
    for t, a in ((0.0, 9.0), (1.0, 2.0), (2.0, 3.0)):  # the first falls out of the ring
        h.add(t, np.array([[a, 0.0, 0.0]]))
    p, v = h.carry(np.zeros((1, 3)), np.zeros((1, 3)), np.array([0.0]), 3.0)
    assert np.allclose(v[0, 0], 2.0 * 2.0 + 3.0)  # 0..2 s at the oldest kept (2), then 3


def test_zero_horizon_and_empty_history():
    h = CommandHistory(1)
    p0, v0 = np.ones((1, 3)), np.full((1, 3), 2.0)
    p, v = h.carry(p0, v0, np.array([1.0]), 1.0)
    assert p is p0 and v is v0
    p, v = h.carry(p0, v0, np.array([0.0]), 0.5)  # nothing commanded yet: the body coasts
    assert np.allclose(p, 2.0) and np.allclose(v, 2.0)


def test_attitude_at_a_constant_rate_turns_by_rate_times_time():
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out = predict_attitude(q, np.array([0.0, 0.0, np.pi]), 0.5)  # a quarter turn about z
    assert np.allclose(out, [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    assert predict_attitude(q, np.array([1.0, 2.0, 3.0]), 0.0) is q
