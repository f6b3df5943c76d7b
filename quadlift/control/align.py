"""Bring states sampled at different times to the one time a command will act.

A ground station behind a link sees the payload and each vehicle at their own sample
times, and its command reaches the vehicles one uplink delay later. Mixing states of
different ages inside one control law makes relative quantities wrong (a cable's length
from a vehicle sampled 5 ms after the payload is off by 5 ms of relative motion, which
the slack-cable hold turns into thrust), and acting on old states adds the round trip to
every loop. Each state is carried forward to the actuation time at constant acceleration,
with the acceleration the station itself commanded (what it knows of the motion to come).
A zero horizon returns the state unchanged, bit for bit.
"""

import numpy as np


def predict(p: np.ndarray, v: np.ndarray, a: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(position, velocity) ``h`` seconds after a sample (p, v), at acceleration ``a``."""
    if h == 0.0:
        return p, v
    return p + h * v + (0.5 * h * h) * a, v + h * a


def predict_attitude(q: np.ndarray, rate_body: np.ndarray, h: float) -> np.ndarray:
    """The attitude quaternion (w, x, y, z; body -> world) ``h`` seconds on at a constant body
    rate: q exp(h w / 2). The payload's attachment points move with it; predicting its
    position alone would misplace them by w x r h (cable stretches are a tenth of a mm)."""
    if h == 0.0:
        return q
    wx, wy, wz = (0.5 * h * float(c) for c in rate_body)
    a = (wx * wx + wy * wy + wz * wz) ** 0.5
    c, k = (np.cos(a), np.sin(a) / a) if a > 1e-12 else (1.0, 1.0)
    dw, dx, dy, dz = c, k * wx, k * wy, k * wz
    w, x, y, z = (float(v) for v in q)
    return np.array([w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
                     w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw])


def predict_fleet(p: np.ndarray, v: np.ndarray, a: np.ndarray,
                  h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same for N bodies: p, v (N, 3), horizons h (N,), one common acceleration a (3,)."""
    if not h.any():
        return p, v
    hh = h[:, None]
    return p + hh * v + (0.5 * hh * hh) * a, v + hh * a
