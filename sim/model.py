"""The plant's parameter arrays, built from a mission (true parameters, not nominal)."""

from dataclasses import dataclass

import numpy as np
from quadlift.sim.layout import CABLE_PARAMS, PAYLOAD_PARAMS, QUAD_PARAMS


@dataclass
class PlantModel:
    """Numeric arrays the kernels read; ``payload`` changes in place at mass events."""

    payload: np.ndarray  # (4,) mass, Jx, Jy, Jz
    quads: np.ndarray  # (N, 10) see sim.layout Q_*
    cables: np.ndarray  # (N, 6) attachment (payload body), k, c, L0
    gravity: float
    events: np.ndarray  # (E, 5) time, mass, Jx, Jy, Jz

    @property
    def n(self) -> int:
        return self.quads.shape[0]

    def copy(self) -> "PlantModel":
        return PlantModel(
            self.payload.copy(), self.quads.copy(), self.cables.copy(), self.gravity,
            self.events.copy(),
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
        return cls(payload, quads, cables, float(mission.gravity_m_s2), events)
