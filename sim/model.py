"""The plant's parameter arrays, built from a mission (true parameters, not nominal)."""

from dataclasses import dataclass

import numpy as np
from quadlift.sim.layout import CABLE_PARAMS, PAYLOAD_PARAMS, QUAD_PARAMS

#: the largest |lambda dt| the contact damping may give a body's rocking (RK4: stable to 2.79)
_ROCKING_STEP = 1.5


@dataclass
class PlantModel:
    """Numeric arrays the kernels read; ``payload`` changes in place at mass events."""

    payload: np.ndarray  # (4,) mass, Jx, Jy, Jz
    quads: np.ndarray  # (N, 10) see sim.layout Q_*
    cables: np.ndarray  # (N, 6) attachment (payload body), k, c, L0
    gravity: float
    events: np.ndarray  # (E, 5) time, mass, Jx, Jy, Jz
    # ground contact (sim.contact): plane, each body's points (body 0 the payload), their
    # farthest distance, per-point stiffness and damping; the crash speed (m/s)
    ground: np.ndarray  # (6,) enabled, d, mu, normal
    contact_pts: np.ndarray  # (N + 1, 8, 3)
    contact_n: np.ndarray  # (N + 1,) int64
    contact_radius: np.ndarray  # (N + 1,)
    contact_k: np.ndarray  # (N + 1,)
    contact_c: np.ndarray  # (N + 1,)
    crash_speed: float

    @property
    def n(self) -> int:
        return self.quads.shape[0]

    def copy(self) -> "PlantModel":
        return PlantModel(
            self.payload.copy(), self.quads.copy(), self.cables.copy(), self.gravity,
            self.events.copy(), self.ground.copy(), self.contact_pts.copy(), self.contact_n.copy(),
            self.contact_radius.copy(), self.contact_k.copy(), self.contact_c.copy(), self.crash_speed,
        )

    @classmethod
    def from_mission(cls, mission) -> "PlantModel":
        n = mission.vehicle_count
        v, p, c = mission.vehicle, mission.payload, mission.cables
        payload = np.zeros(PAYLOAD_PARAMS)
        payload[0], payload[1:4] = p.mass_kg, p.inertia_kgm2
        quads = np.zeros((n, QUAD_PARAMS))
        quads[:] = [
            v.mass_kg, *v.inertia_kgm2, v.arm_length_m, v.thrust_coeff, v.drag_coeff,
            v.rotor_time_constant_s, v.rotor_speed_min_rad_s, v.rotor_speed_max_rad_s,
        ]
        cables = np.zeros((n, CABLE_PARAMS))
        cables[:, 0:3] = np.asarray(p.attachments_m, dtype=float)
        cables[:, 3:6] = [c.stiffness_n_m, c.damping_ns_m, c.rest_length_m]
        events = np.array(
            [[e.t_s, e.payload_mass_kg, *e.payload_inertia_kgm2] for e in mission.events],
            dtype=float,
        ).reshape(-1, 5)
        gr = mission.ground
        ground = np.array([float(gr.enabled), gr.altitude_m, gr.friction, 0.0, 0.0, 1.0])
        pts = np.zeros((n + 1, 8, 3))
        sx, sy, sz = (0.5 * float(s) for s in p.size_m)
        pts[0] = [(a * sx, b * sy, cz * sz) for a in (-1, 1) for b in (-1, 1) for cz in (-1, 1)]
        h = 0.5 * v.arm_length_m
        pts[1:, :4] = [(a * h, b * h, -v.gear_height_m) for a in (-1, 1) for b in (-1, 1)]
        npts = np.array([8] + [4] * n, dtype=np.int64)
        radius = np.linalg.norm(pts, axis=2).max(axis=1)
        # per point, sized so that the body resting on four bounces at f with damping ratio zeta;
        # the damping capped so that the body rocking on those four points (damping rate
        # c sum(r_perp^2) / J about its worst axis) stays inside RK4's stable range at the
        # physics step: the paper's payload, 0.3 kg m^2 for a 1 m box, then rocks at zeta ~0.24
        mass = np.array([p.mass_kg] + [v.mass_kg] * n)
        inertia = np.array([p.inertia_kgm2] + [v.inertia_kgm2] * n)
        w = 2.0 * np.pi * gr.contact_frequency_hz
        damping = 2.0 * gr.contact_damping_ratio * mass * w / 4.0
        for b in range(n + 1):
            rest = pts[b, :npts[b]][pts[b, :npts[b], 2] == pts[b, :npts[b], 2].min()]
            x2, y2, z2 = (rest**2).sum(axis=0)
            rate = max((y2 + z2) / inertia[b, 0], (x2 + z2) / inertia[b, 1], (x2 + y2) / inertia[b, 2])
            damping[b] = min(damping[b], _ROCKING_STEP / (mission.rates.physics_dt_s * rate))
        return cls(payload, quads, cables, float(mission.gravity_m_s2), events, ground, pts, npts, radius,
                   mass * w * w / 4.0, damping, float(gr.crash_speed_m_s))
