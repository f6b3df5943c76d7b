"""Onboard position hold: what a vehicle flies when it has no ground station (PX4 "Hold").

Uses only the vehicle's own state (position, velocity, attitude) and its own nominal
mass; it knows nothing about the payload, the cables or the other vehicles. It produces
the same (roll, pitch, yaw [rad, ENU/FLU Z-Y-X], thrust [N]) targets the onboard
attitude loop takes from SET_ATTITUDE_TARGET.

Law (a PID on position with a load feed-forward):

    F = F_0 + m^ (k_p e + k_i int(e) dt - k_d v),   e = p_hold - p

* ``p_hold`` and the heading are captured when hold engages;
* ``F_0`` is the thrust vector the vehicle was producing at that moment,
  ``T_cmd R e3``: if it was not accelerating, that force balanced its weight plus
  its cable's pull, so it is a feed-forward of gravity and the (unmeasured) cable load;
  the integral term absorbs what that estimate misses (the cable load changes as the
  formation moves, an event changes the payload mass);
* the force vector becomes roll/pitch at the held yaw by docs/MODEL.md eqs. 56-57 and
  thrust ``|F|``, with the tilt limited to ``tilt_max`` and thrust to ``[0, thrust_max]``.

Defaults: k_p = 16 s^-2, k_d = 24 s^-1, k_i = 2 s^-3; |int(e)| is clamped to ``i_max`` m s.
The velocity gain is the one that matters: the payload's swing under the cables (a pendulum
of about 3 s period) can only lose energy through the vehicles, and with the earlier k_d = 8
(a critically damped pair at 4 rad/s) the vehicles rode the swing (up to 0.47 m) instead of
damping it. Measured with the compiled plant, gusts on, 20 s from the mission's start
(worst payload excursion): missions/paper.toml (cables at 10 deg), wind seeds 1..8:
0.18-0.30 m (seeds 1..4 at k_d = 8: 0.38-0.59 m); missions/hover.toml (cables at 25 deg),
seeds 1..8: 0.08-0.13 m (seeds 1..3 at k_d = 8: 0.26-0.40 m). On paper.toml the vehicles
stay within 0.15 m of their start (0.47 m at k_d = 8). With true (not 1.5x) nominal masses
the paper's worst over seeds 1..8 is 0.35 m, with 0.7x masses 0.45 m. k_d = 50 (75
effective with the 1.5x mass) lost one seed of four (4.2 m), so 24 keeps a factor 2.

Tried and dropped: estimating the cable pull from the vehicle's own acceleration and thrust,
``m^ (a + g e3) - T b3``, to shift the hold point with the pull (admittance). With the
nominal mass off by 50 % that estimate contains half the vehicle's own thrust
(``1.5 F_cable + 0.5 T b3``), which feeds back positively: it diverged for either sign.
"""

import math

import numpy as np


class PositionHold:
    def __init__(self, mass_hat: float, thrust_max: float, kp: float = 16.0, kd: float = 24.0,
                 ki: float = 2.0, tilt_max: float = math.radians(45.0), i_max: float = 2.0):
        self.mass_hat = float(mass_hat)
        self.thrust_max = float(thrust_max)
        self.kp, self.kd, self.ki = kp, kd, ki
        self.tilt_max = tilt_max
        self.i_max = i_max
        self.p_hold = np.zeros(3)
        self.f0 = np.array([0.0, 0.0, self.mass_hat * 9.81])
        self.yaw = 0.0
        self.integral = np.zeros(3)
        self.engaged = False

    def engage(self, position, quaternion, thrust_n: float) -> None:
        """Capture the hold point, heading and load feed-forward from the current state."""
        w, x, y, z = (float(c) for c in quaternion)
        # body z axis in the inertial frame (third column of R)
        bz = np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])
        self.p_hold = np.array(position, dtype=float)
        self.f0 = max(float(thrust_n), 0.0) * bz
        if not np.isfinite(self.f0).all() or self.f0[2] <= 0.0:
            self.f0 = np.array([0.0, 0.0, self.mass_hat * 9.81])
        self.yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self.integral[:] = 0.0
        self.engaged = True

    def update(self, dt: float, position, velocity, climb: float = 0.0) -> tuple[float, float, float, float]:
        """(roll, pitch, yaw, thrust) for the current position and velocity (ENU); ``climb``
        (m/s, up) moves the hold point vertically at that speed (take-off, landing) and is the
        velocity the law damps toward, so the ramp is followed without lag."""
        self.p_hold[2] += climb * dt
        e = self.p_hold - np.asarray(position, dtype=float)
        self.integral = np.clip(self.integral + e * dt, -self.i_max, self.i_max)
        v = np.asarray(velocity, dtype=float)
        f = self.f0 + self.mass_hat * (self.kp * e + self.ki * self.integral
                                       - self.kd * (v - (0.0, 0.0, climb)))
        return force_to_attitude(f, self.yaw, self.tilt_max, self.thrust_max)


def force_to_attitude(f, yaw: float, tilt_max: float, thrust_max: float):
    """(roll, pitch, yaw, thrust) making the body-z force ``f`` (ENU), docs/MODEL.md eqs. 56-57."""
    u1, u2, u3 = float(f[0]), float(f[1]), max(float(f[2]), 1e-6)
    # limit the tilt by shrinking the horizontal part
    h = math.hypot(u1, u2)
    hmax = u3 * math.tan(tilt_max)
    if h > hmax:
        u1, u2 = u1 * hmax / h, u2 * hmax / h
    c, s = math.cos(yaw), math.sin(yaw)
    a = u1 * c + u2 * s
    roll = math.atan((u1 * s - u2 * c) / math.sqrt(a * a + u3 * u3))
    pitch = math.atan(a / u3)
    thrust = min(math.sqrt(u1 * u1 + u2 * u2 + u3 * u3), thrust_max)
    return roll, pitch, yaw, thrust
