"""The time-series flight log: one columnar .npz file with a documented schema.

Two rates: ``fast/*`` arrays hold the payload position at every ground tick (what
the RMS windows are computed from); the rest is decimated to ``log_hz`` for plots.
Schema (N vehicles, K log rows); every array is float64 unless noted:

    t                 (K,)      s, sim time
    payload_pos       (K, 3)    m, ENU
    payload_ref       (K, 3)    m, reference the payload loop tracked (take-off blend included)
    payload_err       (K, 3)    m, mission reference minus position
    payload_euler     (K, 3)    rad, roll pitch yaw
    quad_pos          (K, N, 3) m
    quad_quat         (K, N, 4) attitude quaternion of each vehicle, w, x, y, z (FLU -> ENU)
    cable_roll        (K, N)    rad, phi_C of the measured cable direction (payload-yaw frame)
    cable_pitch       (K, N)    rad, theta_C
    desired_dir       (K, N, 3) unit desired cable directions the controller commanded this tick
                                (ENU; the tilting formation turns them)
    cable_roll_d      (K, N)    rad, phi_C of desired_dir (the same payload-yaw frame as cable_roll)
    cable_pitch_d     (K, N)    rad, theta_C of it
    tension           (K, N)    N, simulated (for logs and plots only)
    tension_d         (K, N)    N, desired by the tension distribution
    rotor_mean        (K, N)    rad/s, mean rotor speed of each vehicle
    force_cmd         (K, 3)    N, u_P
    gains_payload     (K, 2, 3) q^, k^ of the payload loop
    gains_formation   (K, N, 2, 3)
    gains_attitude    (K, N, 2, 3)
    payload_quat      (K, 4)    payload attitude quaternion w, x, y, z (body -> ENU)
    fast_t            (M,)      s, every ground tick
    fast_payload_pos  (M, 3)    m
    ref_t, fast_ref_t (K,), (M,) s, the time along the mission's reference each row is judged
                                against: the sim time, less what a ground station paused the
                                reference while it held the fleet (``ref_shift``)
    desired_roll, desired_pitch (N,) rad: the formation's desired cable angles
    mission_json      ()        str, the mission flown (Mission.to_dict), in the file only
"""

import json

import numpy as np

from quadlift.geometry import quat_to_euler, quat_to_matrix
from quadlift.reference import reference_track

SCHEMA_VERSION = 1


def _cable_angles(d: np.ndarray, yaw):
    """(phi_C, theta_C) of unit directions ``d`` (..., 3) in the frame of heading ``yaw``
    (a float, or an array that broadcasts against ``d``'s leading axes)."""
    c, s = np.cos(yaw), np.sin(yaw)
    local_x = c * d[..., 0] + s * d[..., 1]
    local_y = -s * d[..., 0] + c * d[..., 1]
    return np.arcsin(np.clip(-local_y, -1.0, 1.0)), np.arctan2(local_x, d[..., 2])


class FlightLog:
    """Preallocated arrays filled tick by tick; ``save`` writes them as one .npz."""

    def __init__(self, mission, n_ticks: int, ground_hz: float, log_hz: float):
        n = mission.vehicle_count
        self.every = max(1, int(round(ground_hz / log_hz)))
        k = n_ticks // self.every + 1
        self.rows = 0
        self.fast_rows = 0
        f = mission.formation
        self.reference = mission.reference
        self.mission_dict = mission.to_dict()
        self.static = {
            "desired_roll": np.asarray(f.desired_roll_rad, float),
            "desired_pitch": np.asarray(f.desired_pitch_rad, float),
        }
        shapes = {
            "t": (), "ref_t": (), "payload_pos": (3,), "payload_ref": (3,), "payload_quat": (4,),
            "quad_pos": (n, 3), "quad_quat": (n, 4), "desired_dir": (n, 3),
            "tension": (n,),
            "tension_d": (n,), "rotor_mean": (n,), "force_cmd": (3,), "gains_payload": (2, 3),
            "gains_formation": (n, 2, 3), "gains_attitude": (n, 2, 3),
        }
        self.a = {name: np.full((k, *shp), np.nan) for name, shp in shapes.items()}
        self.fast_t = np.full(n_ticks, np.nan)
        self.fast_ref_t = np.full(n_ticks, np.nan)
        self.fast_pos = np.full((n_ticks, 3), np.nan)
        self.ref_shift = 0.0  # s the reference was paused for so far (a station's Hold)
        self.window_offset = 0.0  # s of sim time where the windows' time starts (an operation's route)
        self._attach_body = mission.payload.attachments()  # b_i, for the measured cable angles
        self.on_row = None  # called with the row's index after each full row (a live view's feed)

    def wants(self, tick: int) -> bool:
        """Whether ``record`` stores the full row at this tick (else only the fast columns)."""
        return tick % self.every == 0

    def record_fast(self, tick, t, payload_pos) -> None:
        self.fast_t[tick] = t
        self.fast_ref_t[tick] = t - self.ref_shift
        self.fast_pos[tick] = payload_pos
        self.fast_rows = tick + 1

    def record(self, tick, t, payload_pos, payload_quat, quad_pos, quad_quat, tension, rotor_mean, ctrl,
               attitude_gains):
        """One ground tick: always the fast columns, every ``every`` ticks the rest.

        Only what was measured and commanded is stored here (this runs inside the control
        loop); the Euler angles and the measured cable angles are derived in ``arrays``.
        ``ctrl`` is the ground controller (its last tick and gains).
        """
        self.record_fast(tick, t, payload_pos)
        if not self.wants(tick):
            return
        r = self.rows
        a = self.a
        a["t"][r] = t
        a["ref_t"][r] = t - self.ref_shift
        a["payload_pos"][r] = payload_pos
        a["payload_ref"][r] = ctrl.tick.ref
        a["payload_quat"][r] = payload_quat
        a["quad_pos"][r] = quad_pos
        a["quad_quat"][r] = quad_quat
        a["desired_dir"][r] = ctrl.desired_directions
        a["tension"][r] = tension
        a["tension_d"][r] = ctrl.tick.tension_d
        a["rotor_mean"][r] = rotor_mean
        a["force_cmd"][r] = ctrl.tick.force
        a["gains_payload"][r] = ctrl.gains_p
        a["gains_formation"][r] = ctrl.gains_f
        a["gains_attitude"][r] = attitude_gains
        self.rows = r + 1
        if self.on_row is not None:
            self.on_row(r)

    def row(self, r: int) -> dict:
        """Row ``r``'s recorded columns (views into the log)."""
        return {name: v[r] for name, v in self.a.items()}

    def arrays(self) -> dict:
        """Every column, trimmed to what was recorded, with the derived ones."""
        out = {name: v[: self.rows] for name, v in self.a.items()}
        rot = quat_to_matrix(out["payload_quat"])  # (K, 3, 3)
        out["payload_euler"] = quat_to_euler(out["payload_quat"])
        yaw = out["payload_euler"][:, 2:3]
        attach = out["payload_pos"][:, None, :] + np.einsum("kij,nj->kni", rot, self._attach_body)
        d = out["quad_pos"] - attach
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        out["cable_roll"], out["cable_pitch"] = _cable_angles(d, yaw)
        out["cable_roll_d"], out["cable_pitch_d"] = _cable_angles(out["desired_dir"], yaw)
        out["payload_err"] = reference_track(self.reference, out["ref_t"])[0] - out["payload_pos"]
        out["fast_t"] = self.fast_t[: self.fast_rows]
        out["fast_ref_t"] = self.fast_ref_t[: self.fast_rows]
        out["fast_payload_pos"] = self.fast_pos[: self.fast_rows]
        out.update(self.static)
        out["schema_version"] = np.array(SCHEMA_VERSION)
        return out

    def fast_error(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, mission reference minus payload position) at every ground tick (the reference
        taken at ``fast_ref_t``: where a paused mission resumed)."""
        t, k = self.fast_t[: self.fast_rows], self.fast_ref_t[: self.fast_rows]
        return t, reference_track(self.reference, k)[0] - self.fast_pos[: self.fast_rows]

    def save(self, path) -> None:
        """The arrays, and the mission flown as JSON (``mission_json``: what a replay draws)."""
        np.savez_compressed(path, **self.arrays(), mission_json=np.array(json.dumps(self.mission_dict)))
