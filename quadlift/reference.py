"""Desired payload trajectories r_Pd(t) with analytic velocity and acceleration.

Pure numpy, no state. Two entry points over the same formulas:

* :func:`reference_state` ``(ref, t) -> (p, v, a)`` for one time (each shape (3,)),
  written with scalar math so that it is cheap to call once per control tick;
* :func:`reference_track` ``(ref, t_array) -> (p, v, a)`` vectorized (each (n, 3)).

Kinds (see :class:`quadlift.mission.Reference`):

* ``paper``: ``[1.2 sin(0.2 pi t), 4.2 cos(0.1 pi t), 15]`` (docs/MODEL.md section 6);
* ``hover``: ``position_m``, constant;
* ``circle``: ``center_m + radius_m [cos(w t), sin(w t), 0]``, ``w = 2 pi / period_s``;
* ``waypoints``: ``points_m[k]`` at ``times_s[k]``; between two waypoints the position
  follows the quintic minimum-jerk law ``p = p_k + (p_k+1 - p_k) s(tau)``,
  ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t_k) / (t_k+1 - t_k)``, which has
  zero velocity and acceleration at both ends. Before ``times_s[0]`` the first point,
  after the last time the last point is held (zero velocity and acceleration).
"""

from __future__ import annotations

import math

import numpy as np

from quadlift.mission import Reference

__all__ = ["reference_state", "reference_track", "minimum_jerk"]

_W1 = 0.2 * math.pi  # paper x frequency, rad/s
_W2 = 0.1 * math.pi  # paper y frequency, rad/s
_AX = 1.2  # paper x amplitude, m
_AY = 4.2  # paper y amplitude, m
_Z = 15.0  # paper altitude, m


def minimum_jerk(tau):
    """Quintic time law ``s(tau)`` and its derivatives ``ds/dtau``, ``d2s/dtau2``.

    ``tau`` is clipped to [0, 1]; works on scalars and arrays.
    """
    tau = np.clip(tau, 0.0, 1.0)
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
    return s, ds, dds


def eased_start(t: float, duration: float) -> tuple[float, float, float]:
    """A motion at unit speed that starts from rest, its speed rising along a minimum-jerk
    ramp of ``duration``: (distance covered, speed, its derivative) at time t (0 before 0)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= duration:
        return t - 0.5 * duration, 1.0, 0.0
    tau = t / duration
    s, ds, _ = minimum_jerk(tau)
    return duration * tau**4 * (2.5 - 3.0 * tau + tau * tau), float(s), float(ds) / duration


def quintic_path(p0, v0, a0, p1, duration: float, v1=0.0, a1=0.0) -> np.ndarray:
    """(6, K) coefficients, in tau = t / duration, of the quintics that leave (p0, v0, a0) and
    arrive at (p1, v1, a1), each of K components (a point: K = 3), at rest by default: a
    minimum-jerk path that starts as the body is already moving, so a loop that takes over on
    it sees no step in position or velocity (``quintic_state``), and may end on a moving path
    (an operation's rejoin of its route)."""
    p0 = np.asarray(p0, float)
    c = np.zeros((6, p0.size))
    c[0], c[1], c[2] = p0, np.asarray(v0, float) * duration, 0.5 * np.asarray(a0, float) * duration**2
    # the end: p(1) = p1, p'(1) = v1 T, p''(1) = a1 T^2, in c3, c4, c5
    m = np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]])
    rhs = np.stack([np.asarray(p1, float) - c[0] - c[1] - c[2],
                    np.asarray(v1, float) * duration - c[1] - 2.0 * c[2],
                    np.asarray(a1, float) * duration**2 - 2.0 * c[2]])
    c[3:] = np.linalg.solve(m, rhs)
    return c


JOIN_MIN_S = 1.0  # the shortest join (s)


def join_path(dp, dv, da, v_max: float, a_max: float) -> tuple[float, np.ndarray]:
    """(duration, coefficients) of the shortest quintic correction from an offset (position
    ``dp``, velocity ``dv``, acceleration ``da`` from a path) to none, at rest relative to the
    path, whose speed stays within ``v_max`` (or the offset's own speed, if faster) and whose
    acceleration within ``a_max``: added to the path, it starts where the body is, as it moves,
    and joins the path without a step (``GroundController``'s join)."""
    dp, dv, da = (np.asarray(x, float) for x in (dp, dv, da))
    v_cap = max(v_max, float(np.linalg.norm(dv)))
    a_cap = max(a_max, float(np.linalg.norm(da)))
    taus = np.linspace(0.0, 1.0, 65)

    def fits(duration: float) -> bool:
        c = quintic_path(dp, dv, da, np.zeros(3), duration)
        v = np.array([quintic_state(c, duration, tau * duration)[1:] for tau in taus])
        return bool((np.linalg.norm(v[:, 0], axis=1) <= v_cap * 1.0001).all()
                    and (np.linalg.norm(v[:, 1], axis=1) <= a_cap * 1.0001).all())

    lo, hi = JOIN_MIN_S, JOIN_MIN_S
    while not fits(hi):
        lo, hi = hi, 2.0 * hi
    if hi > JOIN_MIN_S:
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi, quintic_path(dp, dv, da, np.zeros(3), hi)


def quintic_state(coeffs: np.ndarray, duration: float, t: float):
    """(p, v, a) of a ``quintic_path`` at time t from its start (held at its end after it)."""
    tau = min(max(t / duration, 0.0), 1.0)
    powers = tau ** np.arange(6)
    p = powers @ coeffs
    v = (np.arange(1, 6) * powers[:5]) @ coeffs[1:] / duration
    a = (np.array([2.0, 6.0, 12.0, 20.0]) * powers[:4]) @ coeffs[2:] / duration**2
    return p, v, a


def reference_state(ref: Reference, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired payload position, velocity and acceleration at time ``t`` (s)."""
    t = float(t)
    kind = ref.kind
    if kind == "paper":
        s1, c1 = math.sin(_W1 * t), math.cos(_W1 * t)
        s2, c2 = math.sin(_W2 * t), math.cos(_W2 * t)
        p = (_AX * s1, _AY * c2, _Z)
        v = (_AX * _W1 * c1, -_AY * _W2 * s2, 0.0)
        a = (-_AX * _W1 * _W1 * s1, -_AY * _W2 * _W2 * c2, 0.0)
    elif kind == "hover":
        p, v, a = ref.position_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    elif kind == "circle":
        w = 2.0 * math.pi / ref.period_s
        r = ref.radius_m
        c, s = math.cos(w * t), math.sin(w * t)
        cx, cy, cz = ref.center_m
        p = (cx + r * c, cy + r * s, cz)
        v = (-r * w * s, r * w * c, 0.0)
        a = (-r * w * w * c, -r * w * w * s, 0.0)
    elif kind == "waypoints":
        times, pts = ref.times_s, ref.points_m
        if t <= times[0]:
            p, v, a = pts[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        elif t >= times[-1]:
            p, v, a = pts[-1], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            k = 0
            while times[k + 1] <= t:
                k += 1
            dt = times[k + 1] - times[k]
            tau = (t - times[k]) / dt
            t2 = tau * tau
            s = tau * t2 * (10.0 - 15.0 * tau + 6.0 * t2)
            ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / dt
            dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (dt * dt)
            p0, p1 = pts[k], pts[k + 1]
            d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
            p = tuple(p0[j] + d[j] * s for j in range(3))
            v = tuple(d[j] * ds for j in range(3))
            a = tuple(d[j] * dds for j in range(3))
    else:
        raise ValueError(f"unknown reference kind {kind!r}")
    return np.array(p, dtype=float), np.array(v, dtype=float), np.array(a, dtype=float)


def reference_track(ref: Reference, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized :func:`reference_state`: ``t`` of shape (n,) gives three (n, 3) arrays."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1:
        raise ValueError(f"t must be 1-D, got shape {t.shape}")
    n = t.shape[0]
    p = np.zeros((n, 3))
    v = np.zeros((n, 3))
    a = np.zeros((n, 3))
    kind = ref.kind
    if kind == "paper":
        s1, c1 = np.sin(_W1 * t), np.cos(_W1 * t)
        s2, c2 = np.sin(_W2 * t), np.cos(_W2 * t)
        p[:, 0], p[:, 1], p[:, 2] = _AX * s1, _AY * c2, _Z
        v[:, 0], v[:, 1] = _AX * _W1 * c1, -_AY * _W2 * s2
        a[:, 0], a[:, 1] = -_AX * _W1**2 * s1, -_AY * _W2**2 * c2
    elif kind == "hover":
        p[:] = np.asarray(ref.position_m, dtype=float)
    elif kind == "circle":
        w = 2.0 * math.pi / ref.period_s
        r = ref.radius_m
        c, s = np.cos(w * t), np.sin(w * t)
        center = np.asarray(ref.center_m, dtype=float)
        p[:] = center
        p[:, 0] += r * c
        p[:, 1] += r * s
        v[:, 0], v[:, 1] = -r * w * s, r * w * c
        a[:, 0], a[:, 1] = -r * w * w * c, -r * w * w * s
    elif kind == "waypoints":
        times = np.asarray(ref.times_s, dtype=float)
        pts = np.asarray(ref.points_m, dtype=float).reshape(-1, 3)
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        dt = times[k + 1] - times[k]
        tau = (t - times[k]) / dt
        inside = (t > times[0]) & (t < times[-1])
        s, ds, dds = minimum_jerk(tau)
        d = pts[k + 1] - pts[k]
        p[:] = pts[k] + d * s[:, None]
        v[:] = d * np.where(inside, ds / dt, 0.0)[:, None]
        a[:] = d * np.where(inside, dds / (dt * dt), 0.0)[:, None]
    else:
        raise ValueError(f"unknown reference kind {kind!r}")
    return p, v, a
