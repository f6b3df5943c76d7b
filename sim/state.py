"""Building plant states: static hover equilibria and the mission's initial state."""

import numpy as np
from quadlift.sim.layout import POS, QUAT, RATE, ROTORS, VEL, quad_offset, state_size
from quadlift.sim.model import PlantModel

from quadlift.geometry import BALANCE_TOL, cable_directions, euler_to_matrix, matrix_to_quat, tilt_to
from quadlift.geometry import static_tensions as balance


def static_tensions(model: PlantModel, directions: np.ndarray, payload_r: np.ndarray) -> np.ndarray:
    """Tensions holding the payload still: net force m_P g up and zero moment.

    Raises ValueError when the formation cannot balance the payload to within
    ``geometry.BALANCE_TOL`` of its weight with non-negative tensions (the mission's
    validation refuses such formations first, so a user sees a one-line error).
    """
    weight = model.payload[0] * model.gravity
    t, resid = balance(model.cables[:, :3], directions, payload_r, weight)
    if resid > BALANCE_TOL * weight or np.any(t < 0.0):
        raise ValueError(
            f"no static equilibrium for this formation (force/moment residual {resid:.3g} N, "
            f"tensions {np.round(t, 3).tolist()} N)"
        )
    return t


def hover_state(model, position, roll, pitch, attitude=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)):
    """State, rotor commands and tensions of the payload hanging still at ``position``.

    Cables leave the payload at the cable angles (roll, pitch per cable, in the
    payload-yaw frame), stretched to the static tension; each quadrotor is tilted
    so its thrust balances gravity plus its cable, rotors spinning at that thrust.
    With ``velocity`` every body translates uniformly (no longer an equilibrium).
    """
    n = model.n
    rp = euler_to_matrix(*attitude)
    dirs = cable_directions(roll, pitch, attitude[2])
    tens = static_tensions(model, dirs, rp)
    x = np.zeros(state_size(n))
    x[POS:POS + 3], x[VEL:VEL + 3] = position, velocity
    x[QUAT:QUAT + 4] = matrix_to_quat(rp)
    wcmd = np.zeros((n, 4))
    for i in range(n):
        o = quad_offset(i)
        m, ct = model.quads[i, 0], model.quads[i, 5]
        k, l0 = model.cables[i, 3], model.cables[i, 5]
        length = l0 + tens[i] / k
        x[o + POS:o + POS + 3] = position + rp @ model.cables[i, :3] + length * dirs[:, i]
        x[o + VEL:o + VEL + 3] = velocity
        f = tens[i] * dirs[:, i] + np.array([0.0, 0.0, m * model.gravity])
        x[o + QUAT:o + QUAT + 4] = matrix_to_quat(tilt_to(f, attitude[2]))
        x[o + RATE:o + RATE + 3] = 0.0
        wcmd[i] = np.sqrt(np.linalg.norm(f) / (4.0 * ct))
        x[o + ROTORS:o + ROTORS + 4] = wcmd[i]
    return x, wcmd, tens


def ground_state(mission, model: PlantModel):
    """A start on the ground: the payload resting level at its initial position, each vehicle
    landed (feet on the ground, level, rotors stopped) below its pickup point, beside the
    payload (along the formation's desired direction), so every cable is slack."""
    n = model.n
    ground = mission.ground.altitude_m
    x = np.zeros(state_size(n))
    p = np.asarray(mission.initial.payload_position_m, dtype=float)
    x[POS:POS + 3] = p
    x[QUAT] = 1.0
    dirs = np.asarray(mission.formation.desired_directions(), dtype=float)
    spot = p + model.cables[:, :3] + dirs * mission.cables.rest_length_m
    for i in range(n):
        o = quad_offset(i)
        x[o + POS:o + POS + 2] = spot[i, :2]
        x[o + POS + 2] = ground + mission.vehicle.gear_height_m
        x[o + QUAT] = 1.0
    return x, np.zeros((n, 4)), np.zeros(n)


def initial_state(mission, model: PlantModel):
    """The mission's start: payload at its initial pose, cables at the initial angles, in balance
    (or resting on the ground, ``initial.on_ground``: :func:`ground_state`)."""
    if mission.initial.on_ground:
        return ground_state(mission, model)
    ini, f = mission.initial, mission.formation
    return hover_state(
        model,
        np.asarray(ini.payload_position_m, dtype=float),
        np.asarray(f.initial_roll_rad),
        np.asarray(f.initial_pitch_rad),
        attitude=tuple(ini.payload_attitude_rad),
        velocity=np.asarray(ini.payload_velocity_m_s, dtype=float),
    )
