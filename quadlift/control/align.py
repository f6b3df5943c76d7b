"""Bring states sampled at different times to the one time a command will act.

A ground station behind a link sees the payload and each vehicle at their own sample
times, and its command reaches the vehicles one uplink delay later. Mixing states of
different ages inside one control law makes relative quantities wrong (a cable's length
from a vehicle sampled 5 ms after the payload is off by 5 ms of relative motion, which
the slack-cable hold turns into thrust), and acting on old states adds the round trip to
every loop. Each state is carried forward to the actuation time through the accelerations
the station itself commanded over that interval (what it knows of the motion to come: a
Smith predictor). A zero horizon returns the state unchanged, bit for bit.
"""

import numpy as np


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


class CommandHistory:
    """The accelerations the station commanded, each from the sim time it acts until the next:
    what the bodies do between their sample and the actuation time (a Smith predictor's model).

    A state sampled one round trip ago has since felt every command of that round trip, not
    just the newest: carrying it forward at the newest acceleration alone is exact only while
    the commands do not change, and the formation loop's change tick to tick. ``carry``
    integrates the piecewise-constant history exactly. Bodies: rows of the (M, 3) arrays
    (the payload and each vehicle)."""

    def __init__(self, bodies: int, size: int = 64):
        self._t = np.full(size, np.nan)  # sim time each command acts from, s (ring)
        self._a = np.zeros((size, bodies, 3))
        self._k = 0  # entries written

    def add(self, t: float, a: np.ndarray) -> None:
        """The command acting from ``t`` (s; not before the previous one's) with accelerations ``a``."""
        i = self._k % self._t.size
        self._t[i] = t
        self._a[i] = a
        self._k += 1

    def carry(self, p: np.ndarray, v: np.ndarray, t_from: np.ndarray,
              t_to: float) -> tuple[np.ndarray, np.ndarray]:
        """(p, v) (M, 3) sampled at ``t_from`` (M,) brought to ``t_to`` through the history;
        before its first entry the oldest command is assumed, with none the bodies coast."""
        if not (t_from != t_to).any():
            return p, v
        n = min(self._k, self._t.size)
        if n == 0:
            return p + (t_to - t_from)[:, None] * v, v
        order = (np.arange(self._k - n, self._k)) % self._t.size
        start = self._t[order]  # (n,) ascending
        end = np.append(start[1:], np.inf)
        start = start.copy()
        start[0] = -np.inf
        lo = np.maximum(start[:, None], t_from[None, :])  # (n, M)
        hi = np.minimum(end[:, None], t_to)
        d = np.maximum(hi - lo, 0.0)
        tail = np.where(d > 0.0, t_to - hi, 0.0)  # time from each segment's end to t_to
        a = self._a[order]  # (n, M, 3)
        dv = np.einsum("nm,nmj->mj", d, a)
        dp = np.einsum("nm,nmj->mj", d * tail + 0.5 * d * d, a)
        return p + (t_to - t_from)[:, None] * v + dp, v + dv
