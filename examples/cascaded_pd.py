"""A ground controller of your own: cascaded PD loops over the paper's tension distribution.

The worked example of docs/CONTROLLERS.md. Fly it with
``quadlift run missions/hover.toml --mass-error 0 --controller examples.cascaded_pd:CascadedPD``
from the repository's root (the module must be importable: ``PYTHONPATH=.`` for the
``quadlift`` script). No adaptation, so it needs good nominal masses.
"""

import numpy as np

from quadlift.control.allocation import TensionAllocator
from quadlift.control.base import GroundControl
from quadlift.control.loops import thrust_attitude
from quadlift.geometry import cable_directions, quat_to_matrix
from quadlift.reference import reference_state


class CascadedPD(GroundControl):
    """Payload PD -> bounded least-norm tensions -> each vehicle's PD about its formation slot."""

    KP_P, KD_P = 4.0, 4.0  # payload loop, 1/s^2 and 1/s (critically damped at 2 rad/s)
    KP_Q, KD_Q = 36.0, 12.0  # vehicles' position loops (critically damped at 6 rad/s)

    def __init__(self, mission, kind):
        super().__init__(mission, kind)
        f, c = mission.formation, mission.cables
        self._d = cable_directions(f.desired_roll_rad, f.desired_pitch_rad)  # (3, N) body = world at yaw 0
        self._alloc = TensionAllocator(self.n, c.tension_max_n, c.tension_min_n)
        self._length = c.rest_length_m
        self._yaw = mission.controller.yaw_rad
        self._max_tilt = np.radians(mission.controller.max_tilt_deg)
        self._max_thrust = mission.vehicle.max_thrust_n
        self._targets = np.zeros((self.n, 4))

    def update(self, t, p_p, v_p, q_p, quad_p, quad_v, dt=None):
        k, g = self.tick, np.array([0.0, 0.0, self.g])
        ref_p, ref_v, ref_a = reference_state(self.mission.reference, t)
        k.ref[:] = ref_p
        k.error[:] = ref_p - p_p
        k.force[:] = self.m_p_hat * (ref_a + self.KD_P * (ref_v - v_p) + self.KP_P * k.error + g)
        k.tension_d[:] = self._alloc.solve(self._d, k.force)
        attach = p_p + self.attach_body @ quat_to_matrix(q_p).T
        for i in range(self.n):
            slot = p_p + self.attach_body[i] + self._length * self._nd[i]  # a level payload's slot
            e, e_dot = slot - quad_p[i], v_p - quad_v[i]
            cable = quad_p[i] - attach[i]
            u = (self.m_q_hat[i] * (ref_a + self.KD_Q * e_dot + self.KP_Q * e + g)
                 + k.tension_d[i] * cable / np.linalg.norm(cable))
            roll, pitch, thrust, lim = thrust_attitude(u[0], u[1], u[2], self._yaw, self._max_tilt)
            k.limited[i] = lim or thrust > self._max_thrust
            self._targets[i] = roll, pitch, self._yaw, min(thrust, self._max_thrust)
            k.formation_error[i] = e
        k.targets[:] = self._targets
        return self._targets
