"""The mission's [safety] envelope, checked each control tick on measured states.

The ground station (quadlift.gcs.station) and the in-process runner (quadlift.inprocess) both end a
flight that leaves it, with the same one-line reason, so a diverged flight never reads as
completed whichever way it was flown. The geometry (the lowest vehicle, the cable farthest
from vertical) is compiled: it runs every tick.
"""

import math
from dataclasses import replace

import numpy as np
from numba import njit


class Envelope:
    """``breach(...)`` says why a tick is outside the envelope, or None."""

    def __init__(self, mission, attach_body: np.ndarray):
        self.safety = mission.safety
        self._check_from = self.safety.check_time(mission)
        self._captured = False
        self._cos_cable = math.cos(math.radians(self.safety.max_cable_angle_deg))
        self._attach = np.asarray(attach_body, float)
        self._keep: list[int] | None = None  # the vehicles still bound by it (None: all; drop)

    def set_bounds(self, payload_error_m: float | None = None,
                   max_cable_angle_deg: float | None = None) -> None:
        """An operator's new bounds in flight (the payload vehicle's QL_ENV_ERR, QL_ENV_CABLE)."""
        sf = self.safety
        self.safety = replace(sf, payload_error_m=sf.payload_error_m if payload_error_m is None
                              else float(payload_error_m),
                              max_cable_angle_deg=sf.max_cable_angle_deg if max_cable_angle_deg is None
                              else float(max_cable_angle_deg))
        self._cos_cable = math.cos(math.radians(self.safety.max_cable_angle_deg))

    def drop(self, i: int) -> None:
        """Vehicle i has left the formation, its cable released (quadlift.control.loss): its
        height and its cable's angle no longer bound the flight."""
        self._keep = [j for j in (self._keep if self._keep is not None else range(len(self._attach)))
                      if j != i]

    def breach(self, t: float, since: float, error: float, p_p: np.ndarray, q_p: np.ndarray,
               quad_p: np.ndarray, payload_bounds: bool = True) -> str | None:
        """At sim time ``t``, ``since`` seconds after control began (a station that takes over
        late, after a Hold, starts where the payload is), with the payload ``error`` m from its
        reference, the payload at ``p_p`` / ``q_p`` and the vehicles at ``quad_p``.
        ``payload_bounds`` false (an operation's phases on the ground, cables slack): only the
        altitude floor holds, not the payload's error or the cable angles."""
        sf = self.safety
        if self._check_from is None:  # no windows: tight once the payload has been within it
            self._captured = self._captured or (payload_bounds and error <= sf.payload_error_m)
            tight = self._captured
        else:
            tight = since >= self._check_from
        bound = sf.payload_error_m if tight else sf.startup_error_m
        if payload_bounds and not error <= bound:
            return f"payload {error:.2f} m from its reference at t = {t:.2f} s (bound {bound:g} m)"
        if not p_p[2] >= sf.altitude_floor_m:
            return (f"payload at z = {p_p[2]:.2f} m below the floor "
                    f"{sf.altitude_floor_m:g} m at t = {t:.2f} s")
        keep = self._keep
        if keep == []:  # every vehicle released: no vehicle or cable left to bound
            return None
        if keep is None:
            low, low_z, steep, cos = lowest_and_steepest(quad_p, p_p, q_p, self._attach)
        else:
            low, low_z, steep, cos = lowest_and_steepest(np.ascontiguousarray(quad_p[keep]), p_p, q_p,
                                                         np.ascontiguousarray(self._attach[keep]))
            low, steep = keep[low], keep[steep]
        if not low_z >= sf.altitude_floor_m:
            return (f"vehicle {low + 1} at z = {low_z:.2f} m below the floor {sf.altitude_floor_m:g} m "
                    f"at t = {t:.2f} s")
        if payload_bounds and not cos >= self._cos_cable:
            ang = math.degrees(math.acos(max(-1.0, min(1.0, cos)))) if math.isfinite(cos) else math.nan
            return (f"cable {steep + 1} at {ang:.1f} deg from vertical at t = {t:.2f} s (bound "
                    f"{sf.max_cable_angle_deg:g} deg)")
        return None


@njit(cache=True)
def lowest_and_steepest(quad_p, p_p, q_p, attach_body):
    """(index of the lowest vehicle, its z, index of the steepest cable, its cos from vertical).

    A cable runs from the attachment point r_P + R_P b_i to vehicle i; ``q_p`` is the payload's
    attitude quaternion (w, x, y, z; body -> world)."""
    w, x, y, z = q_p[0], q_p[1], q_p[2], q_p[3]
    inv = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * inv, x * inv, y * inv, z * inv
    r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    low, low_z, steep, steep_cos = 0, np.inf, 0, np.inf
    for i in range(quad_p.shape[0]):
        bx, by, bz = attach_body[i, 0], attach_body[i, 1], attach_body[i, 2]
        dx = quad_p[i, 0] - (p_p[0] + r00 * bx + r01 * by + r02 * bz)
        dy = quad_p[i, 1] - (p_p[1] + r10 * bx + r11 * by + r12 * bz)
        dz = quad_p[i, 2] - (p_p[2] + r20 * bx + r21 * by + r22 * bz)
        c = dz / max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
        if not c >= steep_cos:  # NaN counts as the steepest
            steep, steep_cos = i, c
        if not quad_p[i, 2] >= low_z:
            low, low_z = i, quad_p[i, 2]
    return low, low_z, steep, steep_cos
