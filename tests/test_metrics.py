"""quadlift.metrics.health: the Health numbers of docs/DEVIATIONS.md from a flight log."""

import numpy as np
import pytest

from quadlift.metrics import health


def _log(k=5001, hz=50.0):
    t = np.arange(k) / hz
    tension = np.full((k, 4), 30.0)
    tension[:, 0] = 36.0  # spread (36 - 30) / 31.5
    tension[(t >= 80.0) & (t < 81.0), 2] = 0.0  # 1 s with a slack cable after the drop
    roll_d = np.radians([25.0, -25.0, -25.0, 25.0])
    pitch_d = np.radians([25.0, 25.0, -25.0, -25.0])
    q = np.zeros((k, 2, 3))
    q[:, 0, 0] = np.where(t < 60.0, 1.0, 2.0)
    return {"t": t, "tension": tension, "desired_roll": roll_d, "desired_pitch": pitch_d,
            "cable_roll": np.broadcast_to(roll_d + np.radians(1.0), (k, 4)).copy(),
            "cable_pitch": np.broadcast_to(pitch_d, (k, 4)).copy(), "gains_payload": q}


def test_health_counts_slack_spread_and_angles():
    a = _log()
    h = health(a)
    assert [w["s"] for w in h["slack_s"]] == [0.0, pytest.approx(1.0)]
    assert h["tension_spread"][0]["median"] == pytest.approx(6.0 / 31.5)
    assert h["cable_angle_rms_deg"] == pytest.approx(1.0) and h["cable_angle_max_deg"] == pytest.approx(1.0)
    assert not h["commanded_desired_angles"]
    assert h["payload_q_xy_before_drop"] == [1.0, 0.0] and h["payload_q_xy_max_after_drop"] == [2.0, 0.0]
    # commanded desired angles per row are used when the log has them
    a["cable_roll_d"] = a["cable_roll"].copy()
    a["cable_pitch_d"] = a["cable_pitch"] + np.radians(2.0)
    h = health(a)
    assert h["commanded_desired_angles"] and h["cable_angle_rms_deg"] == pytest.approx(2.0)
    assert h["cable_angle_rms_static_deg"] == pytest.approx(1.0)
