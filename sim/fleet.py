"""The fleet in one compiled loop: plant physics plus every vehicle's onboard firmware.

Each vehicle's attitude loop runs every ``att_every`` physics steps on its own
state with its own gains (``att_par`` is (N, 11, 3)), turns the held attitude/thrust
target into a torque and mixes it into rotor commands (zero-order hold in between);
a disarmed vehicle (``armed[i]`` False) commands its rotors to their minimum speed.
The ground loop is outside: it sets ``targets`` between calls.

Rotor-lag compensation (``lead`` > 0, the mission's ``controller.rotor_lag_target_s``;
ours, not in the paper): the firmware runs a model of its rotors' first-order lag
(time constant ``tau`` from the vehicle parameters, speeds ``w_est``) and, per
attitude step h, commands c = w_est + (w_mix - w_est) (1 - exp(-h/lead)) /
(1 - exp(-h/tau)), clipped to the rotor speed range, so the rotor speed moves toward
the mixer's output w_mix as a lag of time constant ``lead`` would. With the 50 ms
rotor lag alone the attitude loop's rate gain lambda = 60 leaves its poles
damped at zeta ~ 0.05-0.3 (docs/DEVIATIONS.md, finding 3); with lead = 10 ms, zeta >= 0.4 for
k^ <= 20 and nominal inertias 0.5-1.5 x the true ones. ``lead = 0`` commands the
mixer's output directly (the model still tracks the rotors).
"""

import numpy as np
from numba import njit
from quadlift.sim.layout import BODY, QUAD, QUAT, quad_offset
from quadlift.sim.plant import physics_step
from quadlift.sim.rotors import mix

from quadlift.control.asm import MODES, initial_gains, law_params
from quadlift.control.attitude import attitude_torque, quat_euler


@njit(cache=True)
def fly(x, step0, n_steps, dt, att_every, targets, rate_ff, j_hat, att_par, att_gains, mode,
        armed, wcmd, saturated, sat_steps, world, w_est, lead, motor_scale):
    """Advance n_steps; targets rows are (roll, pitch, yaw, thrust N). Returns the new step."""
    quad = world[1]
    n = quad.shape[0]
    tau = np.empty(3)
    h = att_every * dt
    for k in range(n_steps):
        step = step0 + k
        if step % att_every == 0:
            for i in range(n):
                a = np.exp(-h / quad[i, 7])
                if not armed[i]:
                    for j in range(4):
                        wcmd[i, j] = quad[i, 8]
                        w_est[i, j] = wcmd[i, j] + (w_est[i, j] - wcmd[i, j]) * a
                    saturated[i] = False
                    continue
                o = BODY + QUAD * i
                attitude_torque(x[o + 6:o + 10], x[o + 10:o + 13], targets[i], rate_ff[i], j_hat[i],
                                att_par[i], att_gains[i], mode, h, not saturated[i], tau)
                saturated[i] = mix(targets[i, 3], tau[0], tau[1], tau[2], quad[i, 4], quad[i, 5],
                                   quad[i, 6], quad[i, 8], quad[i, 9], wcmd[i])
                gain = (1.0 - np.exp(-h / lead)) / (1.0 - a) if lead > 0.0 else 1.0
                for j in range(4):
                    c = w_est[i, j] + (wcmd[i, j] - w_est[i, j]) * gain
                    c = min(max(c, quad[i, 8]), quad[i, 9])
                    wcmd[i, j] = c * motor_scale[i, j]  # a failed motor (sitl/failures.py)
                    w_est[i, j] = c + (w_est[i, j] - c) * a
        for i in range(n):
            if saturated[i]:
                sat_steps[i] += 1
        physics_step(x, step, dt, wcmd, world)
    return step0 + n_steps


class Onboard:
    """Every vehicle's firmware state (rows per vehicle), shared in place with ``fly``.

    Targets start at each vehicle's initial attitude and ``thrust0``; all vehicles armed.
    """

    def __init__(self, mission, kind: str, x0: np.ndarray, thrust0: np.ndarray):
        n = mission.vehicle_count
        self.mode = MODES[kind]
        self.every = mission.rates.attitude_steps
        par = law_params(mission.controller.attitude)
        self.par = np.stack([par] * n)
        self.gains = np.stack([initial_gains(par) for _ in range(n)])
        self.armed = np.ones(n, dtype=np.bool_)
        self.j_hat = np.tile(np.asarray(mission.vehicle.inertia_kgm2, float)
                             * mission.nominal.factor("vehicle"), (n, 1))
        self.targets = np.zeros((n, 4))
        for i in range(n):
            o = quad_offset(i)
            self.targets[i, :3] = quat_euler(x0[o + QUAT:o + QUAT + 4])
        self.targets[:, 3] = thrust0
        self.rate_ff = np.zeros((n, 3))
        self.saturated = np.zeros(n, dtype=np.bool_)
        self.sat_steps = np.zeros(n, dtype=np.int64)
        self.lead = float(mission.controller.rotor_lag_target_s)
        # onboard model of the rotor speeds, starting where the plant's rotors start (thrust0)
        ct = mission.vehicle.thrust_coeff
        self.w_est = np.tile(np.sqrt(np.maximum(thrust0, 0.0) / (4.0 * ct))[:, None], (1, 4))
        # what of its commanded speed each motor reaches: 1, or less after an injected failure
        self.motor_scale = np.ones((n, 4))

    def fly(self, plant, n_steps: int) -> None:
        """Advance ``plant`` (a ``sim.simulator.Plant``) n_steps with this firmware on board."""
        plant.step = fly(plant.x, plant.step, n_steps, plant.dt, self.every, self.targets,
                         self.rate_ff, self.j_hat, self.par, self.gains, self.mode, self.armed,
                         plant.wcmd, self.saturated, self.sat_steps, plant.world, self.w_est,
                         self.lead, self.motor_scale)
