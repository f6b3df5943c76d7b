"""The formation's desired cable angles over time: planned moves, never steps (pure, no I/O).

The tension distribution solves for the payload's force along the *desired* cable directions,
and each vehicle feeds its desired tension forward along its *measured* cable. While the two
differ the payload gets another force than the one asked for: a step from the paper's initial
10 deg cables to its desired 25 deg ones asks 35.8 N per cable, which along the 10 deg cables
lifts the payload with 21 N more than its weight (12 kg, -50 % nominal masses: 0.4 m up in
2 s, then, with the loops' weight estimates spoilt by the transient, 3 m down; docs/DEVIATIONS.md,
"Formation moves"). So the controller starts from the formation the vehicles fly when it
takes over (measured), and every new formation (the mission's ``[[formation.changes]]``, an
operator's QL_CABLE_ANG) is reached along a minimum-jerk move per angle, at most
``rate`` rad/s on the angle that moves most, with its rates and accelerations for the
formation loop's feed-forward: the desired and the measured directions never part by more
than the loop's tracking error.
"""

import math

import numpy as np

from quadlift.reference import quintic_path, quintic_state

PEAK_RATE_RATIO = 1.875  # a minimum-jerk move's peak rate over its mean rate
MIN_MOVE_S = 1.0  # the shortest move (s)
SETTLED_RAD = 1e-6  # angles this close to the goal need no move


class FormationPlan:
    """Cable angles (roll, pitch), each (N,), that move to a goal when asked (``move_to``);
    ``at(t)`` gives (angles (2, N), rates, accelerations) while a move is under way, else None."""

    def __init__(self, roll, pitch, rate: float):
        self.angles = np.array([roll, pitch], dtype=float)  # (2, N): now, or the last move's goal
        self.rate = float(rate)
        self.goal = self.angles.copy()  # where the angles are going (or are)
        self._move = None  # (t0, duration, coefficients (6, 2N))

    @property
    def moving(self) -> bool:
        return self._move is not None

    def move_to(self, t: float, roll, pitch) -> float:
        """Start a move from the present angles (and their rates, if a move is under way) to
        (roll, pitch); returns its duration (0: already there)."""
        goal = np.array([roll, pitch], dtype=float)
        a, da, dda = self._state(t)
        span = float(np.abs(goal - a).max())
        if span < SETTLED_RAD and not da.any():
            self._move = None
            self.angles = goal
            return 0.0
        duration = max(MIN_MOVE_S, PEAK_RATE_RATIO * span / self.rate)
        path = quintic_path(a.ravel(), da.ravel(), dda.ravel(), goal.ravel(), duration)
        self._move = (float(t), duration, path)
        self.goal = goal
        return duration

    def at(self, t: float):
        """(angles, rates, accelerations), each (2, N), while a move is under way; None after it
        (the angles then stay at its goal)."""
        if self._move is None:
            return None
        t0, duration, c = self._move
        tau = (t - t0) / duration
        if tau >= 1.0:
            self._move = None
            self.angles = quintic_state(c, duration, duration)[0].reshape(self.angles.shape)
            z = np.zeros_like(self.angles)
            return self.angles, z, z
        shape = self.angles.shape
        return tuple(x.reshape(shape) for x in quintic_state(c, duration, t - t0))

    def _state(self, t: float):
        now = self.at(t)
        if now is None:
            z = np.zeros_like(self.angles)
            return self.angles, z, z
        return now


def directions(angles, rates, accels):
    """Unit cable directions n = [cos phi sin theta, -sin phi, cos phi cos theta] of (roll, pitch)
    ``angles`` (2, N), and their first and second time derivatives: three (N, 3) arrays."""
    phi, th = angles
    dphi, dth = rates
    ddphi, ddth = accels
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    n = np.stack([cp * st, -sp, cp * ct], axis=1)
    n_phi = np.stack([-sp * st, -cp, -sp * ct], axis=1)
    n_th = np.stack([cp * ct, np.zeros_like(cp), -cp * st], axis=1)
    n_pp = np.stack([-cp * st, sp, -cp * ct], axis=1)
    n_pt = np.stack([-sp * ct, np.zeros_like(cp), sp * st], axis=1)
    n_tt = np.stack([-cp * st, np.zeros_like(cp), -cp * ct], axis=1)
    d1 = n_phi * dphi[:, None] + n_th * dth[:, None]
    d2 = (n_phi * ddphi[:, None] + n_th * ddth[:, None] + n_pp * (dphi * dphi)[:, None]
          + 2.0 * n_pt * (dphi * dth)[:, None] + n_tt * (dth * dth)[:, None])
    return n, d1, d2


def measured_angles(quad_p, p_p, yaw: float, attach_body) -> np.ndarray:
    """(2, N) roll and pitch of each cable from the level payload's attachment point (heading
    ``yaw``) to its vehicle, in the heading's frame: the formation the vehicles fly now."""
    c, s = math.cos(yaw), math.sin(yaw)
    b = np.asarray(attach_body, float)
    lvl = np.stack([c * b[:, 0] - s * b[:, 1], s * b[:, 0] + c * b[:, 1], b[:, 2]], axis=1)
    d = np.asarray(quad_p, float) - (np.asarray(p_p, float) + lvl)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    x, y = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    return np.array([np.arcsin(np.clip(-y, -1.0, 1.0)), np.arctan2(x, d[:, 2])])
