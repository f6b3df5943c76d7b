"""Mission files: one TOML file = one scenario, validated into frozen dataclasses.

Every key has a default equal to the paper's scenario (``docs/MODEL.md`` section 6),
so an empty file *is* the paper's scenario and a file only says what differs.
The file format is documented key by key in ``docs/MISSION_FORMAT.md``.

Conventions:

* SI units everywhere; inertial frame ENU (z up).
* Angles are radians in the dataclasses. In the file, a key ending in ``_deg`` is
  in degrees and is converted on load (and back in :meth:`Mission.to_dict`). The
  exceptions are ``Controller.max_tilt_deg``, ``Safety.max_cable_angle_deg`` and the
  geodetic ``Origin`` (latitude and longitude), kept in degrees under their file names.
* Vectors are tuples of floats; the helper methods hand out numpy arrays.
* Every error is a :class:`MissionError` whose ``str`` is one line::

      <file>: <key.path>: <what is wrong>; <what is allowed>

  List elements and arrays of tables are addressed with 0-based indexes, e.g.
  ``formation.desired_roll_deg[2]`` or ``events[1].t_s``.

Public API::

    load_mission(path | None) -> Mission      # None -> the paper's defaults
    parse_mission(data: dict, source: str) -> Mission
    cable_direction(roll, pitch) -> ndarray   # R_C e3 with psi = 0
    MissionError, Mission, Vehicle, Payload, Cables, Formation, Initial,
    Reference, Event, Wind, Window, Nominal, LoopGains, Controller, Rates, Origin,
    Link, Channel, Outage, Safety, CHANNELS, OUTAGE_LINKS
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadlift.mavlink_bridge.ports import MAX_VEHICLES

Vec3 = tuple[float, float, float]

__all__ = [
    "Cables",
    "Channel",
    "Controller",
    "Event",
    "Formation",
    "FormationChange",
    "Initial",
    "Link",
    "LoopGains",
    "Mission",
    "MissionError",
    "Nominal",
    "Origin",
    "Outage",
    "Payload",
    "Rates",
    "Reference",
    "Safety",
    "Vehicle",
    "Wind",
    "Window",
    "CHANNELS",
    "OUTAGE_LINKS",
    "REFERENCE_KINDS",
    "NOMINAL_APPLIES_TO",
    "PAYLOAD_SHAPES",
    "HOVER_THRUST_MARGIN",
    "cable_direction",
    "default_attachments",
    "default_formation",
    "load_mission",
    "read_mission_data",
    "parse_mission",
]

REFERENCE_KINDS = ("circle", "hover", "paper", "waypoints")
NOMINAL_APPLIES_TO = ("all", "payload")
PAYLOAD_SHAPES = ("box",)

#: The hover check asks for this much thrust headroom over the static hover need.
HOVER_THRUST_MARGIN = 1.2

#: Tolerances of the geometric checks.
_BOX_TOL = 1e-9
_RANK_TOL = 1e-6
_NNLS_TOL = 1e-6
_STEP_TOL = 1e-6


class MissionError(Exception):
    """Bad mission input. ``str(e)`` is the complete one-line message.

    The parts are kept as attributes: ``source`` (file path or ``"<defaults>"``),
    ``key`` (dotted key path, ``None`` for file-level problems) and ``problem``
    (the text after the key).
    """

    def __init__(self, message: str, *, source: str = "", key: str | None = None,
                 problem: str = ""):
        super().__init__(message)
        self.source = source
        self.key = key
        self.problem = problem or message


# --------------------------------------------------------------------------------------
# cable geometry helpers


def cable_direction(roll, pitch) -> np.ndarray:
    """Unit cable direction ``R_C e3`` for cable roll ``phi`` and pitch ``theta`` (rad).

    With zero cable yaw (docs/MODEL.md section 1): ``[cos phi sin theta, -sin phi,
    cos phi cos theta]``. Scalars give shape (3,); arrays of shape (N,) give (N, 3).
    """
    phi = np.asarray(roll, dtype=float)
    theta = np.asarray(pitch, dtype=float)
    return np.stack(
        [np.cos(phi) * np.sin(theta), -np.sin(phi), np.cos(phi) * np.cos(theta)], axis=-1
    )


def default_attachments(n: int, size_m: Vec3 = (1.0, 1.0, 1.0)) -> tuple[Vec3, ...]:
    """Default cable attachment points (payload body frame) for ``n`` cables.

    ``n == 4``: the corners of the upper face of the box, in the paper's order
    (+x-y, +x+y, -x+y, -x-y). Otherwise: ``n`` points evenly spaced on the circle of
    radius ``0.5 * min(sx, sy)`` on the upper face, at angles ``-45 deg + 360 deg * i / n``.
    """
    sx, sy, sz = (float(v) for v in size_m)
    if n == 4:
        hx, hy, hz = 0.5 * sx, 0.5 * sy, 0.5 * sz
        return ((hx, -hy, hz), (hx, hy, hz), (-hx, hy, hz), (-hx, -hy, hz))
    r = 0.5 * min(sx, sy)
    out = []
    for i in range(n):
        a = math.radians(-45.0 + 360.0 * i / n)
        out.append((r * math.cos(a), r * math.sin(a), 0.5 * sz))
    return tuple(out)


def default_formation(n: int, tilt_deg: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Default cable (roll, pitch) angles in degrees for ``n`` cables leaning outward.

    ``n == 4``: the paper's square, roll = tilt*(+1, -1, -1, +1), pitch =
    tilt*(+1, +1, -1, -1). Otherwise cable i leans straight outward at the azimuth of its
    default attachment point (``a = -45 deg + 360 deg i / n``), as far from the vertical as
    the square's cables (cos = cos(tilt)^2): a regular N-gon of radial cables, in exact
    static balance with equal tensions (a first-order roll/pitch formula missed it by 0.1 %
    of the weight for N = 3, and the start could not be built).
    """
    t = float(tilt_deg)
    if n == 4:
        return (t, -t, -t, t), (t, t, -t, -t)
    c = math.cos(math.radians(t)) ** 2
    s = math.sqrt(1.0 - c * c)
    roll, pitch = [], []
    for i in range(n):
        a = math.radians(-45.0 + 360.0 * i / n)
        nx, ny = s * math.cos(a), s * math.sin(a)
        # rounded so that float noise (1e-15, -0.0) does not show up in printed missions
        roll.append(round(math.degrees(-math.asin(ny)), 12) + 0.0)
        pitch.append(round(math.degrees(math.atan2(nx, c)), 12) + 0.0)
    return tuple(roll), tuple(pitch)


def _rad(values) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


def _deg(x: float) -> float:
    # rounded so that a degree value written in a file survives rad -> deg exactly
    return round(math.degrees(x), 10)


# --------------------------------------------------------------------------------------
# dataclasses


@dataclass(frozen=True)
class Vehicle:
    """One quadrotor (all vehicles are identical).

    ``rotor_speed_max_rad_s`` is not given by the paper. The default 900 rad/s gives a
    maximum thrust of ``4 c_T w_max^2 = 4 * 1.05e-4 * 900^2 = 340.2 N`` per vehicle.
    Against the vehicle plus its share of the payload, ``(4 + 12/4) * 9.81 = 68.7 N``,
    that is a thrust-to-weight ratio of about 4.95, i.e. a rotor-speed margin of
    ``900 / 404 = 2.2`` over the hover speed of about 404 rad/s. The headroom is
    deliberate: the formation holds the cables at 25/25 deg, the vehicles pull
    sideways as well as up, and the adaptive loops ask for large transients during
    the 15.9 m initial error of the paper's scenario. With 1.2x the hover need as the
    minimum the loader accepts, the limit can be lowered to about 450 rad/s for the
    default masses before a mission is rejected.
    """

    mass_kg: float = 4.0
    inertia_kgm2: Vec3 = (0.05, 0.05, 0.075)
    arm_length_m: float = 0.4
    thrust_coeff: float = 1.05e-4  # c_T, N s^2 (thrust F = c_T w^2)
    drag_coeff: float = 2.1e-6  # c_D, N m s^2 (drag moment M = c_D w^2)
    rotor_time_constant_s: float = 0.05  # first-order lag 1/(tau s + 1) = 20/(s + 20)
    rotor_speed_min_rad_s: float = 0.0
    rotor_speed_max_rad_s: float = 900.0
    gear_height_m: float = 0.2  # landing-gear feet below the centre of mass (the [ground])

    @property
    def max_thrust_n(self) -> float:
        """Total thrust with all four rotors at ``rotor_speed_max_rad_s``."""
        return 4.0 * self.thrust_coeff * self.rotor_speed_max_rad_s**2

    def inertia(self) -> np.ndarray:
        """Inertia as a 3x3 diagonal matrix."""
        return np.diag(np.asarray(self.inertia_kgm2, dtype=float))

    def rotor_speed_for_thrust(self, thrust_n: float) -> float:
        """Equal rotor speed making ``thrust_n`` in total (no limits applied)."""
        return math.sqrt(max(thrust_n, 0.0) / (4.0 * self.thrust_coeff))


@dataclass(frozen=True)
class Payload:
    """The rigid payload. ``attachments_m``: one point per cable, payload body frame."""

    shape: str = "box"
    size_m: Vec3 = (1.0, 1.0, 1.0)
    mass_kg: float = 12.0
    inertia_kgm2: Vec3 = (0.3, 0.3, 0.65)
    attachments_m: tuple[Vec3, ...] = default_attachments(4)

    def inertia(self) -> np.ndarray:
        return np.diag(np.asarray(self.inertia_kgm2, dtype=float))

    def attachments(self) -> np.ndarray:
        """Attachment points as an (N, 3) array (row i = b_i)."""
        return np.asarray(self.attachments_m, dtype=float).reshape(-1, 3)


@dataclass(frozen=True)
class Cables:
    """Spring-damper cables (eq. 13), identical.

    ``tension_min_n`` and ``tension_max_n`` bound the desired tensions of the
    distribution QP (eqs. 46-48); neither is given by the paper. The lower bound,
    5 N, keeps every cable taut; the upper, 400 N, is about 11x the hover tension of
    35.8 N (docs/DEVIATIONS.md, finding 1). ``0 <= tension_min_n < tension_max_n``.
    """

    stiffness_n_m: float = 1e5
    damping_ns_m: float = 200.0
    rest_length_m: float = 2.5
    tension_max_n: float = 400.0
    tension_min_n: float = 5.0


@dataclass(frozen=True)
class FormationChange:
    """At mission time ``t_s`` the formation is asked for new desired cable angles (rad): the
    ground controller moves its cables there along a planned path (``quadlift.control.formation``)."""

    t_s: float
    desired_roll_rad: tuple[float, ...]
    desired_pitch_rad: tuple[float, ...]


@dataclass(frozen=True)
class Formation:
    """Desired and initial cable angles (rad), one entry per cable.

    Cable i points along :func:`cable_direction` ``(roll_i, pitch_i)`` from its
    attachment point to its quadrotor.
    """

    desired_roll_rad: tuple[float, ...] = _rad((25.0, -25.0, -25.0, 25.0))
    desired_pitch_rad: tuple[float, ...] = _rad((25.0, 25.0, -25.0, -25.0))
    initial_roll_rad: tuple[float, ...] = _rad((10.0, -10.0, -10.0, 10.0))
    initial_pitch_rad: tuple[float, ...] = _rad((10.0, 10.0, -10.0, -10.0))
    # new desired angles in flight, sorted by time (the controller flies each as a planned move)
    changes: tuple[FormationChange, ...] = ()

    def desired_directions(self) -> np.ndarray:
        """(N, 3) unit cable directions; the paper's D_d is the transpose."""
        return cable_direction(self.desired_roll_rad, self.desired_pitch_rad)

    def initial_directions(self) -> np.ndarray:
        """(N, 3) unit cable directions at t = 0."""
        return cable_direction(self.initial_roll_rad, self.initial_pitch_rad)


@dataclass(frozen=True)
class Initial:
    """Payload state at t = 0. Attitude is (roll, pitch, yaw) in rad, Z-Y-X Euler.

    The quadrotors start where the initial cable angles put them; whether the cables
    start at rest length or pre-stretched to equilibrium is the simulator's choice.
    """

    payload_position_m: Vec3 = (3.0, 0.0, 0.0)
    payload_velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    payload_attitude_rad: Vec3 = (0.0, 0.0, 0.0)
    # the payload rests level on the [ground] at payload_position_m (whose z must be its resting
    # height), the vehicles landed and disarmed beside it, every cable slack (the [operation])
    on_ground: bool = False

    def position(self) -> np.ndarray:
        return np.asarray(self.payload_position_m, dtype=float)

    def velocity(self) -> np.ndarray:
        return np.asarray(self.payload_velocity_m_s, dtype=float)


@dataclass(frozen=True)
class Reference:
    """Desired payload trajectory; evaluate it with :mod:`quadlift.reference`.

    * ``paper``: ``r(t) = [1.2 sin(0.2 pi t), 4.2 cos(0.1 pi t), 15]``
    * ``hover``: constant ``position_m``
    * ``circle``: ``center_m + radius_m [cos(2 pi t/T), sin(2 pi t/T), 0]``, T = ``period_s``
    * ``waypoints``: ``points_m[k]`` reached at ``times_s[k]`` (``times_s[0] = 0``),
      quintic minimum-jerk law per segment, last point held afterwards.

    ``takeoff_blend_s`` (ours, not in the paper): the reference the *controller* tracks
    starts at the payload's initial position and fades into ``r(t)`` over this many
    seconds, the initial offset ``p(0) - r(0)`` scaled by ``1 - s(t / T_b)`` with the
    quintic minimum-jerk ``s``. ``0`` disables it (the paper's raw step).
    ``0 <= takeoff_blend_s < duration_s``. The Table 1 errors are always measured
    against the mission reference ``r(t)`` itself, never against the blended one.
    """

    kind: str = "paper"
    position_m: Vec3 = (0.0, 0.0, 15.0)
    center_m: Vec3 = (0.0, 0.0, 15.0)
    radius_m: float = 3.0
    period_s: float = 20.0
    points_m: tuple[Vec3, ...] = ()
    times_s: tuple[float, ...] = ()
    takeoff_blend_s: float = 0.0


@dataclass(frozen=True)
class Event:
    """At ``t_s`` the payload's true mass and inertia change abruptly (the drop)."""

    t_s: float
    payload_mass_kg: float
    payload_inertia_kgm2: Vec3


FAULT_KINDS = ("motor_off", "motor_degraded", "position_off", "position_stuck", "link_off", "cable_cut",
               "gust")
#: the faults only a vehicle on MAVLink has (in process there is no telemetry and no link)
LINK_FAULTS = ("position_off", "position_stuck", "link_off")


@dataclass(frozen=True)
class Fault:
    """At ``t_s`` (sim time) vehicle ``vehicle`` (1..N) suffers ``kind`` (FAULT_KINDS): a motor
    (``motor`` 1-4) off or degraded (to ``QL_FAIL_MOT_EFF``, 0.5, of its thrust), its position
    stream off or stuck, its MAVLink link off, or its cable cut; for ``duration_s`` (None: to the
    end; a cut cable stays cut). The same failures as MAV_CMD_INJECT_FAILURE (docs/SITL.md).
    ``"gust"``: a 1 - cos gust of peak ``force_n`` (N, world axes, any size: beyond the
    [wind] bounds if asked) on body ``vehicle`` (0: the payload) lasting ``duration_s``, in
    place of the random gusts it overlaps (sim/wind.py, ``gusts_for``)."""

    t_s: float
    vehicle: int
    kind: str
    motor: int = 1
    duration_s: float | None = None
    force_n: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Wind:
    """Seeded discrete 1 - cosine gusts, independent per body and axis.

    Each gust's amplitude is bounded by the ``*_force_n`` / ``*_moment_nm`` values,
    its duration is uniform in ``gust_duration_s`` and the quiet gap before the next
    gust uniform in ``gust_gap_s``. ``seed`` defaults to the mission's ``seed``.
    """

    enabled: bool = True
    seed: int = 1
    quad_force_n: float = 2.0
    payload_force_n: float = 10.0
    quad_moment_nm: float = 0.005
    payload_moment_nm: float = 0.01
    gust_duration_s: tuple[float, float] = (1.0, 4.0)
    gust_gap_s: tuple[float, float] = (0.0, 2.0)


@dataclass(frozen=True)
class Window:
    """An evaluation window ``[t0_s, t1_s]`` for RMS errors (Table 1)."""

    name: str
    t0_s: float
    t1_s: float


@dataclass(frozen=True)
class Nominal:
    """Parameters the controllers believe: ``nominal = true * (1 + mass_error)``.

    Applied to masses *and* inertias, of the payload and (``applies_to = "all"``) the
    quadrotors. The controllers' nominal payload is derived from the payload's initial
    true values: they are not told about events.
    """

    mass_error: float = 0.5
    applies_to: str = "all"

    def factor(self, body: str) -> float:
        """Multiplier for ``body`` in {"payload", "vehicle"}."""
        if body == "payload":
            return 1.0 + self.mass_error
        if body == "vehicle":
            return 1.0 + self.mass_error if self.applies_to == "all" else 1.0
        raise ValueError(f"body must be 'payload' or 'vehicle', got {body!r}")


@dataclass(frozen=True)
class LoopGains:
    """Gains of one adaptive sliding-mode loop (Theorem 1, Remarks 5-6), per axis.

    ``lam`` = lambda, ``gamma_q``/``gamma_k`` = diagonals of Gamma_q/Gamma_k,
    ``epsilon`` = adaptation dead-band, ``mu`` = boundary-layer width, ``q0``/``k0`` =
    initial gains (also the floor of Remark 5). ``q_max``/``k_max`` cap the adaptive
    gains: not in the paper, added because unbounded adaptation runs away against the
    rotor lag (docs/DEVIATIONS.md, finding 3); ``inf`` disables a cap.

    ``tau_b`` (s) and ``b_max`` (m/s^2 for the position loops) are ours: the adaptive
    bias of ``quadlift.control.asm`` (b^' = (k^ s + q^ sat(s)) / tau_b inside the
    boundary layer, |b^| <= b_max); ``tau_b = 0`` turns it off (the paper's law). In the
    formation loop it learns only across the cable; the onboard attitude loop has none
    (its ``tau_b`` must be 0).
    """

    lam: Vec3
    gamma_q: Vec3
    gamma_k: Vec3
    epsilon: Vec3
    mu: Vec3
    q0: Vec3 = (0.1, 0.1, 0.1)
    k0: Vec3 = (0.1, 0.1, 0.1)
    q_max: Vec3 = (float("inf"),) * 3
    k_max: Vec3 = (float("inf"),) * 3
    tau_b: Vec3 = (0.0, 0.0, 0.0)
    b_max: Vec3 = (float("inf"),) * 3

    def arrays(self) -> dict[str, np.ndarray]:
        """All fields as numpy arrays of shape (3,)."""
        return {f.name: np.asarray(getattr(self, f.name), dtype=float)
                for f in dataclasses.fields(self)}


PAPER_PAYLOAD_GAINS = LoopGains(
    lam=(1.5, 1.5, 2.25), gamma_q=(0.1, 0.1, 0.2), gamma_k=(0.001, 0.001, 0.001),
    epsilon=(0.1, 0.1, 0.2), mu=(0.5, 0.5, 0.5), q0=(1.0, 1.0, 10.0), k0=(1.5, 1.5, 2.25),
    q_max=(30.0, 30.0, 30.0),
    k_max=(3.0, 3.0, 3.0), tau_b=(5.0, 5.0, 1.0), b_max=(30.0, 30.0, 30.0),
)
PAPER_FORMATION_GAINS = LoopGains(
    lam=(20.0, 20.0, 20.0), gamma_q=(0.1, 0.1, 0.1), gamma_k=(0.002, 0.002, 0.002),
    epsilon=(1.0, 1.0, 1.0), mu=(2.0, 2.0, 2.0), q_max=(3.0, 3.0, 3.0), k_max=(2.0, 2.0, 2.0),
    tau_b=(3.0, 3.0, 3.0),
)
PAPER_ATTITUDE_GAINS = LoopGains(
    lam=(60.0, 60.0, 60.0), gamma_q=(0.1, 0.1, 0.1), gamma_k=(0.001, 0.001, 0.001),
    epsilon=(0.5, 0.5, 0.5), mu=(2.0, 2.0, 2.0), k0=(3.0, 3.0, 3.0), q_max=(20.0, 20.0, 20.0),
    k_max=(10.0, 10.0, 10.0),
)


@dataclass(frozen=True)
class Controller:
    """Which controller flies and its gains.

    ``kind``: ``asm`` (adaptive sliding mode, the paper's), ``sm`` (the same law with
    constant gains) or ``fl`` (feedback linearization). ``yaw_rad`` is the desired
    quadrotor yaw psi_d of eqs. 56-57.

    ``max_tilt_deg`` (ours, **degrees**, in (0, 80]) limits the tilt when a formation
    thrust vector is turned into roll/pitch (eqs. 56-57): a request tilting further
    has its horizontal part shortened.

    The gain caps (q_max, k_max) are this project's addition (docs/DEVIATIONS.md, finding 3):
    payload q<=30, k<=3; formation q<=3, k<=2; attitude q<=20, k<=10 (k <= 30 is the
    attitude loop's stability limit with the 50 ms rotor lag at lambda = 60). The
    formation caps keep the formation loop slower than the attitude loop it drives
    (with the paper's q<=20 it oscillates at ~2 Hz with -50 % parameters). The payload
    loop's adaptive bias (``tau_b``) carries the constant gravity-compensation error.
    The attitude loop starts at k^(0) = 3 (paper: 0.1): with k^ ~ 0.1 its error
    decays at ~k^ = 0.1 1/s until the gains have adapted, far slower than the
    formation loop needs.

    ``rotor_lag_target_s`` (ours; 0 = off): the onboard mixer compensates the rotors'
    first-order lag (a model of it runs onboard, with the vehicle's time constant) so
    that rotor speed follows the mixer with this time constant instead (within the
    rotor speed limits). ``fallback_vertical_weight`` (ours, in (0, 1]): when the
    tension QP is infeasible the least-squares fallback weighs the vertical force
    error by this factor, so the tensions keep the horizontal force (which only they
    can carry) and the vertical shortfall goes to the quadrotors' thrust.
    ``formation_heading_tau_s`` (ours; 0 = the measured heading each tick): the
    formation follows the payload's heading (no twist) through a first-order filter
    of this time constant. ``feedforward_mass_tau_s`` (ours; 0 = off): time constant of
    the payload loop's feedforward mass adaptation (``quadlift.control.asm.
    adapt_feedforward_mass``): the mass on its horizontal reference-acceleration
    feedforward is learned, m^ (1 + theta), from the part of the robust term in phase
    with r_d''. ``formation_command_feedforward`` (ours; 0 = the paper's r_Pd''): the
    formation loop's horizontal feedforward acceleration is r_Pd'' plus this factor times
    the payload loop's feedback acceleration (lam e' + k^ s + q^ sat(s)), so the vehicles
    move with the payload as commanded instead of being dragged along by the cables.
    ``formation_rate_deg_s`` (ours): the formation never steps to new cable angles (the start's,
    a ``[[formation.changes]]`` entry's, an operator's): it moves there along a minimum-jerk path
    whose fastest angle peaks at this rate (``quadlift.control.formation``).
    ``join_speed_m_s``, ``join_accel_m_s2`` (ours; 0 = off, the paper's raw step): a payload off its
    path when control begins (a start away from the reference, at rest on a moving one, a
    take-over) flies a correction from where it is, as it moves, onto the path, the shortest
    within these limits (``quadlift.reference.join_path``).
    ``cable_hold_omega_rad_s`` (ours; 0 = off): a cable measured shorter than
    ``cables.rest_length_m`` is slack; its vehicle then aims at the rest length and
    pushes outward along the cable with a PD of this natural frequency
    (``quadlift.control.loops.formation_targets``).

    Tilting formation (ours; in the mission file ``[controller.formation]`` keys ``tilt``,
    ``tilt_tau_s``, ``tilt_max_deg``): with ``formation_tilt`` the whole set of desired cable
    directions (and the level payload's attachment points) is rotated by the rotation that
    takes the vertical onto the direction of the payload's reference acceleration minus
    gravity, r_Pd'' - g (mass-free), bounded to
    ``formation_tilt_max_deg`` (in (0, 45] degrees), through a critically damped second-order
    filter of time constant ``formation_tilt_tau_s`` (in (0, 10] s; natural frequency 1 / tau;
    with a lead that cancels its lag) (``quadlift.control.loops.formation_tilt``,
    ``GroundController``). Off: the paper's fixed formation. Keys ``tilt_disturbance_gain``
    (in [0, 2], 0 = off) and ``tilt_disturbance_tau_s`` (in (0, 10] s): the target is turned
    against the payload's unexplained horizontal acceleration (measured dv/dt - r_Pd'', through
    a first-order low-pass of that time constant) times the gain, without the filter's lead;
    with ``tilt_disturbance_infeasible_only`` (default true) only while the tension QP is
    infeasible (the previous tick's allocation fell back).
    """

    kind: str = "asm"
    yaw_rad: float = 0.0
    max_tilt_deg: float = 45.0
    rotor_lag_target_s: float = 0.01
    fallback_vertical_weight: float = 0.02
    formation_heading_tau_s: float = 1.0
    feedforward_mass_tau_s: float = 5.0
    formation_command_feedforward: float = 1.0
    cable_hold_omega_rad_s: float = 20.0
    formation_rate_deg_s: float = 5.0
    join_speed_m_s: float = 3.0
    join_accel_m_s2: float = 1.0
    formation_tilt: bool = True
    formation_tilt_tau_s: float = 0.5
    formation_tilt_max_deg: float = 25.0
    formation_tilt_disturbance_gain: float = 0.4
    formation_tilt_disturbance_tau_s: float = 1.5
    formation_tilt_disturbance_infeasible_only: bool = True
    payload: LoopGains = PAPER_PAYLOAD_GAINS
    formation: LoopGains = PAPER_FORMATION_GAINS
    attitude: LoopGains = PAPER_ATTITUDE_GAINS


@dataclass(frozen=True)
class Rates:
    """Physics step and controller rates (not given by the paper).

    Each controller runs every whole number of physics steps:
    ``1 / (physics_dt_s * rate)`` must be an integer >= 1.
    """

    physics_dt_s: float = 0.001
    attitude_hz: float = 500.0
    ground_hz: float = 200.0

    def steps(self, hz: float) -> int:
        """Physics steps per tick of a loop running at ``hz``."""
        return int(round(1.0 / (self.physics_dt_s * hz)))

    @property
    def attitude_steps(self) -> int:
        return self.steps(self.attitude_hz)

    @property
    def ground_steps(self) -> int:
        return self.steps(self.ground_hz)


#: Keys of ``[controller.formation]`` that are not loop gains: the tilting formation.
_TILT_KEYS = ("tilt", "tilt_tau_s", "tilt_max_deg", "tilt_disturbance_gain", "tilt_disturbance_tau_s",
              "tilt_disturbance_infeasible_only")

PAPER_EVENTS = (Event(t_s=60.0, payload_mass_kg=2.5, payload_inertia_kgm2=(0.15, 0.15, 0.32)),)
@dataclass(frozen=True)
class Origin:
    """The geodetic point of the ENU origin, for MAVLink's global positions (``quadlift sitl``).

    Flat earth about it. The default is PX4 SITL's home, which ground stations know (a map
    at lat = lon = 0 is ignored by QGroundControl). Degrees, and metres above mean sea level.
    """

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.lat_deg, self.lon_deg, self.alt_m)


#: The five channels of ``[link]``: each vehicle's API link (MAVLink port 14540+i, where the
#: ground station talks) and GCS link (14550, QGroundControl) up (ground -> vehicle) and down
#: (vehicle -> ground), and the payload stream over Zenoh.
CHANNELS = ("api_up", "api_down", "gcs_up", "gcs_down", "payload")

#: The links an outage can cut (each cuts both directions of that link).
OUTAGE_LINKS = ("api", "gcs", "payload")

#: Keys of a channel table (and of the shorthand at the top of ``[link]``).
_CHANNEL_KEYS = ("loss", "delay_ms", "jitter_ms", "duplicate", "reorder")


@dataclass(frozen=True)
class Channel:
    """What the simulator does to each datagram of one direction of one link (docs/MISSION_FORMAT.md).

    ``loss``: probability a datagram is lost, in [0, 1). ``delay_ms``: one-way delay, in
    [0, 10000] ms. ``jitter_ms``: the delay is uniform in [delay - jitter, delay + jitter],
    ``0 <= jitter_ms <= delay_ms``. ``duplicate``: probability a datagram is delivered twice
    (the copy gets its own delay draw), in [0, 1). ``reorder``: probability a datagram leaves
    FIFO order and keeps its own jittered time (the others never overtake an earlier one),
    in [0, 1].
    """

    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0

    @property
    def active(self) -> bool:
        """Whether the channel does anything to its datagrams (any value non-zero)."""
        return any(getattr(self, k) != 0.0 for k in _CHANNEL_KEYS)


@dataclass(frozen=True)
class Outage:
    """A burst outage: every datagram sent on the named links of the named vehicles in
    ``[start_s, start_s + duration_s)`` is lost.

    ``vehicles``: system ids 1..vehicles.count, ``()`` = every vehicle. ``links``: a
    non-empty subset of :data:`OUTAGE_LINKS` (both directions of each link).
    """

    start_s: float
    duration_s: float
    vehicles: tuple[int, ...] = ()
    links: tuple[str, ...] = OUTAGE_LINKS

    def covers(self, t: float) -> bool:
        """Whether a datagram sent at sim time ``t`` falls in the outage."""
        return self.start_s <= t < self.start_s + self.duration_s

    def hits(self, vehicle: int, link: str) -> bool:
        """Whether the outage cuts ``link`` (one of :data:`OUTAGE_LINKS`) of system id ``vehicle``."""
        return link in self.links and (not self.vehicles or vehicle in self.vehicles)


@dataclass(frozen=True)
class Link:
    """Link impairments the simulator applies (``quadlift sitl``; the ground station ignores them).

    ``up`` = ground -> vehicle, ``down`` = vehicle -> ground; ``payload`` = the Zenoh payload
    stream. Each (vehicle, link, direction) draws from its own random stream seeded from
    ``seed`` (default: the mission's ``seed``). The default is a perfect link.
    """

    seed: int = 1
    api_up: Channel = field(default_factory=Channel)
    api_down: Channel = field(default_factory=Channel)
    gcs_up: Channel = field(default_factory=Channel)
    gcs_down: Channel = field(default_factory=Channel)
    payload: Channel = field(default_factory=Channel)
    outages: tuple[Outage, ...] = ()

    @property
    def active(self) -> bool:
        """Whether any channel is impaired or any outage is scheduled."""
        return bool(self.outages) or any(self.channel(c).active for c in CHANNELS)

    def channel(self, name: str) -> Channel:
        """The channel called ``name``, one of :data:`CHANNELS`."""
        if name not in CHANNELS:
            raise ValueError(f"channel must be one of {', '.join(CHANNELS)}, got {name!r}")
        return getattr(self, name)


@dataclass(frozen=True)
class Safety:
    """The ground station's safety envelope: leaving it ends the flight 'diverged' with the
    fleet in Hold (``quadlift gcs`` / ``quadlift fly`` exit with status 5).

    Checked each ground control tick on the received states. ``payload_error_m`` bounds
    ``|r_P - r_Pd|`` from :meth:`check_time` on, ``startup_error_m`` (>= it) before.
    ``check_from_s``: ``None`` = the start of the earliest ``[[windows]]``; without windows,
    from the first tick the payload is within ``payload_error_m``. Payload and vehicles must
    stay at or above ``altitude_floor_m`` (ENU z, m), and every cable (vehicle minus
    attachment point) within ``max_cable_angle_deg`` (**degrees**, in (0, 180)) of the vertical.
    """

    payload_error_m: float = 2.0
    startup_error_m: float = 30.0
    check_from_s: float | None = None
    altitude_floor_m: float = -5.0  # the paper starts the payload at z = 0, in free air
    max_cable_angle_deg: float = 60.0

    def check_time(self, mission: Mission) -> float | None:
        """When ``payload_error_m`` takes over from ``startup_error_m`` (s); None: once the
        payload has been within it (a mission without windows, whose start may be far off)."""
        if self.check_from_s is not None:
            return self.check_from_s
        return min((w.t0_s for w in mission.windows), default=None)


@dataclass(frozen=True)
class Ground:
    """A horizontal ground plane at ``altitude_m`` (ENU z) with penalty contact (sim/contact.py).

    The paper's scenario starts its payload at z = 0 in free air, so a mission has no ground
    unless it has a ``[ground]`` table (then ``enabled`` defaults to true). The payload touches
    it with the eight corners of its box, each vehicle with four landing-gear feet at
    (+-arm/2, +-arm/2, -``vehicles.gear_height_m``). Each contact point is a spring-damper
    sized per body so that the body resting on four points bounces at
    ``contact_frequency_hz`` with ``contact_damping_ratio`` (stiffness m (2 pi f)^2 / 4; the
    default 25 Hz sinks the paper's payload 0.4 mm and keeps RK4 at 1 kHz far from its
    stability limit), plus Coulomb friction ``friction`` (stick: a tangential spring to an
    anchor; slip: the anchor follows at mu times the normal force). A body whose contact point
    meets the ground faster than ``crash_speed_m_s`` (downward) has crashed.
    """

    enabled: bool = False
    altitude_m: float = 0.0
    contact_frequency_hz: float = 25.0
    contact_damping_ratio: float = 0.5
    friction: float = 0.6
    crash_speed_m_s: float = 3.0


@dataclass(frozen=True)
class Operation:
    """The operation around the route (``quadlift.control.operation``, docs/OPERATION.md): take
    off to the pickup points, the pickup ramp, lift-off, a climb to the route's start, the
    route for ``route_s``, a transfer above ``setdown_m``, the set-down, slackening, landing
    ``land_offset_m`` outward. Speeds in m/s, times in s. With an operation the ``[[windows]]``
    are in route time (from the start of the route phase: the RMS of the route); ``events``
    stay on sim time (the simulator applies them, and it does not know the phases)."""

    enabled: bool = False
    takeoff_speed_m_s: float = 1.0
    pickup_slack_m: float = 0.3
    pickup_speed_m_s: float = 0.1
    pickup_tension_rate_n_s: float = 8.0
    liftoff_height_m: float = 0.05
    climb_s: float = 10.0
    route_s: float = 60.0
    transfer_s: float = 10.0
    setdown_m: tuple[float, float] = (8.0, 0.0)
    setdown_height_m: float = 1.0
    setdown_speed_m_s: float = 0.3
    slacken_speed_m_s: float = 0.2
    land_offset_m: float = 1.0
    land_speed_m_s: float = 0.5
    phase_timeout_s: float = 60.0


PAPER_WINDOWS = (Window("before", 10.0, 60.0), Window("after", 70.0, 100.0))
PAPER_DESCRIPTION = (
    "The paper's scenario: Doakhan, Kabganian, Azimi, Eur. J. Control 69 (2023), section 4"
)


@dataclass(frozen=True)
class Mission:
    """A complete, validated scenario. Build it with :func:`load_mission`."""

    name: str = "paper"
    description: str = PAPER_DESCRIPTION
    source: str = "<defaults>"
    duration_s: float = 100.0
    seed: int = 1
    gravity_m_s2: float = 9.81
    vehicle_count: int = 4
    vehicle: Vehicle = field(default_factory=Vehicle)
    payload: Payload = field(default_factory=Payload)
    cables: Cables = field(default_factory=Cables)
    formation: Formation = field(default_factory=Formation)
    initial: Initial = field(default_factory=Initial)
    reference: Reference = field(default_factory=Reference)
    events: tuple[Event, ...] = PAPER_EVENTS
    wind: Wind = field(default_factory=Wind)
    windows: tuple[Window, ...] = PAPER_WINDOWS
    nominal: Nominal = field(default_factory=Nominal)
    controller: Controller = field(default_factory=Controller)
    rates: Rates = field(default_factory=Rates)
    origin: Origin = field(default_factory=Origin)
    link: Link = field(default_factory=Link)
    safety: Safety = field(default_factory=Safety)
    ground: Ground = field(default_factory=Ground)
    operation: Operation = field(default_factory=Operation)
    faults: tuple[Fault, ...] = ()

    # ---- conveniences
    @property
    def n(self) -> int:
        """Number of quadrotors (= cables)."""
        return self.vehicle_count

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the ENU inertial frame, ``[0, 0, -g]``."""
        return np.array([0.0, 0.0, -self.gravity_m_s2])

    def payload_at(self, t: float) -> tuple[float, Vec3]:
        """True payload (mass, inertia diagonal) at time ``t``, events applied."""
        m, j = self.payload.mass_kg, self.payload.inertia_kgm2
        for ev in self.events:
            if t >= ev.t_s:
                m, j = ev.payload_mass_kg, ev.payload_inertia_kgm2
        return m, j

    def nominal_payload(self) -> tuple[float, Vec3]:
        """(mass, inertia diagonal) the controllers believe for the payload."""
        f = self.nominal.factor("payload")
        return self.payload.mass_kg * f, tuple(f * v for v in self.payload.inertia_kgm2)

    def nominal_vehicle(self) -> tuple[float, Vec3]:
        """(mass, inertia diagonal) the controllers believe for each quadrotor."""
        f = self.nominal.factor("vehicle")
        return self.vehicle.mass_kg * f, tuple(f * v for v in self.vehicle.inertia_kgm2)

    def hover_thrust_need_n(self) -> float:
        """Static hover thrust per vehicle for the heaviest payload state (no margin)."""
        m_p = max([self.payload.mass_kg] + [e.payload_mass_kg for e in self.events])
        return (self.vehicle.mass_kg + m_p / self.vehicle_count) * self.gravity_m_s2

    def replace(self, **changes) -> Mission:
        """A copy with top-level fields replaced (``dataclasses.replace``), re-validated.

        Nested changes go through the nested dataclass, e.g.
        ``m.replace(wind=dataclasses.replace(m.wind, enabled=False))``.
        Raises :class:`MissionError` if the result is not a valid mission.
        """
        new = dataclasses.replace(self, **changes)
        parse_mission(new.to_dict(), f"{new.source} (after replace)")
        return new

    def with_seed(self, seed: int) -> Mission:
        """A copy with the mission seed, the wind seed and the link seed all set to ``seed``."""
        return self.replace(seed=seed, wind=dataclasses.replace(self.wind, seed=seed),
                            link=dataclasses.replace(self.link, seed=seed))

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as a plain JSON-able dict in the file's layout.

        Angles are in degrees under ``*_deg`` keys, so ``parse_mission(m.to_dict(), s)``
        gives back the same mission (with ``source = s``). ``source`` is not included.
        """
        v, p, c, f, i, r, w = (self.vehicle, self.payload, self.cables, self.formation,
                               self.initial, self.reference, self.wind)

        def lst(x):
            return [float(a) for a in x]

        def gains(g: LoopGains):
            return {fl.name: lst(getattr(g, fl.name)) for fl in dataclasses.fields(g)}

        return {
            "name": self.name,
            "description": self.description,
            "duration_s": float(self.duration_s),
            "seed": int(self.seed),
            "gravity_m_s2": float(self.gravity_m_s2),
            "vehicles": {
                "count": int(self.vehicle_count),
                "mass_kg": float(v.mass_kg),
                "inertia_kgm2": lst(v.inertia_kgm2),
                "arm_length_m": float(v.arm_length_m),
                "thrust_coeff": float(v.thrust_coeff),
                "drag_coeff": float(v.drag_coeff),
                "rotor_time_constant_s": float(v.rotor_time_constant_s),
                "rotor_speed_min_rad_s": float(v.rotor_speed_min_rad_s),
                "rotor_speed_max_rad_s": float(v.rotor_speed_max_rad_s),
                "gear_height_m": float(v.gear_height_m),
            },
            "payload": {
                "shape": p.shape,
                "size_m": lst(p.size_m),
                "mass_kg": float(p.mass_kg),
                "inertia_kgm2": lst(p.inertia_kgm2),
                "attachments_m": [lst(b) for b in p.attachments_m],
            },
            "cables": {
                "stiffness_n_m": float(c.stiffness_n_m),
                "damping_ns_m": float(c.damping_ns_m),
                "rest_length_m": float(c.rest_length_m),
                "tension_max_n": float(c.tension_max_n),
                "tension_min_n": float(c.tension_min_n),
            },
            "formation": {
                "desired_roll_deg": [_deg(a) for a in f.desired_roll_rad],
                "desired_pitch_deg": [_deg(a) for a in f.desired_pitch_rad],
                "initial_roll_deg": [_deg(a) for a in f.initial_roll_rad],
                "initial_pitch_deg": [_deg(a) for a in f.initial_pitch_rad],
                **({"changes": [{"t_s": float(c.t_s),
                                 "desired_roll_deg": [_deg(a) for a in c.desired_roll_rad],
                                 "desired_pitch_deg": [_deg(a) for a in c.desired_pitch_rad]}
                                for c in f.changes]} if f.changes else {}),
            },
            "initial": {
                "payload_position_m": lst(i.payload_position_m),
                "payload_velocity_m_s": lst(i.payload_velocity_m_s),
                "payload_attitude_deg": [_deg(a) for a in i.payload_attitude_rad],
                **({"on_ground": True} if i.on_ground else {}),
            },
            "reference": {
                "kind": r.kind,
                "position_m": lst(r.position_m),
                "center_m": lst(r.center_m),
                "radius_m": float(r.radius_m),
                "period_s": float(r.period_s),
                "points_m": [lst(q) for q in r.points_m],
                "times_s": lst(r.times_s),
                "takeoff_blend_s": float(r.takeoff_blend_s),
            },
            "events": [
                {"t_s": float(e.t_s), "payload_mass_kg": float(e.payload_mass_kg),
                 "payload_inertia_kgm2": lst(e.payload_inertia_kgm2)}
                for e in self.events
            ],
            "wind": {
                "enabled": bool(w.enabled),
                "seed": int(w.seed),
                "quad_force_n": float(w.quad_force_n),
                "payload_force_n": float(w.payload_force_n),
                "quad_moment_nm": float(w.quad_moment_nm),
                "payload_moment_nm": float(w.payload_moment_nm),
                "gust_duration_s": lst(w.gust_duration_s),
                "gust_gap_s": lst(w.gust_gap_s),
            },
            "windows": [
                {"name": win.name, "t0_s": float(win.t0_s), "t1_s": float(win.t1_s)}
                for win in self.windows
            ],
            "nominal": {
                "mass_error": float(self.nominal.mass_error),
                "applies_to": self.nominal.applies_to,
            },
            "controller": {
                "kind": self.controller.kind,
                "yaw_deg": _deg(self.controller.yaw_rad),
                "max_tilt_deg": float(self.controller.max_tilt_deg),
                "rotor_lag_target_s": float(self.controller.rotor_lag_target_s),
                "fallback_vertical_weight": float(self.controller.fallback_vertical_weight),
                "formation_heading_tau_s": float(self.controller.formation_heading_tau_s),
                "feedforward_mass_tau_s": float(self.controller.feedforward_mass_tau_s),
                "formation_command_feedforward": float(self.controller.formation_command_feedforward),
                "cable_hold_omega_rad_s": float(self.controller.cable_hold_omega_rad_s),
                "formation_rate_deg_s": float(self.controller.formation_rate_deg_s),
                "join_speed_m_s": float(self.controller.join_speed_m_s),
                "join_accel_m_s2": float(self.controller.join_accel_m_s2),
                "payload": gains(self.controller.payload),
                "formation": {**gains(self.controller.formation),
                              "tilt": bool(self.controller.formation_tilt),
                              "tilt_tau_s": float(self.controller.formation_tilt_tau_s),
                              "tilt_max_deg": float(self.controller.formation_tilt_max_deg),
                              "tilt_disturbance_gain": float(self.controller.formation_tilt_disturbance_gain),
                              "tilt_disturbance_tau_s":
                                  float(self.controller.formation_tilt_disturbance_tau_s),
                              "tilt_disturbance_infeasible_only":
                                  bool(self.controller.formation_tilt_disturbance_infeasible_only)},
                "attitude": gains(self.controller.attitude),
            },
            "rates": {
                "physics_dt_s": float(self.rates.physics_dt_s),
                "attitude_hz": float(self.rates.attitude_hz),
                "ground_hz": float(self.rates.ground_hz),
            },
            "origin": {k: float(v) for k, v in dataclasses.asdict(self.origin).items()},
            "link": {
                "seed": int(self.link.seed),
                **{ch: {k: float(v) for k, v in dataclasses.asdict(self.link.channel(ch)).items()}
                   for ch in CHANNELS},
                "outages": [
                    {"start_s": float(o.start_s), "duration_s": float(o.duration_s),
                     "vehicles": [int(x) for x in o.vehicles], "links": list(o.links)}
                    for o in self.link.outages
                ],
            },
            "safety": self._safety_dict(),
            **({"ground": {k: (v if isinstance(v, bool) else float(v))
                           for k, v in dataclasses.asdict(self.ground).items()}}
               if self.ground.enabled else {}),
            **({"operation": {k: (v if isinstance(v, bool) else lst(v) if isinstance(v, tuple) else float(v))
                              for k, v in dataclasses.asdict(self.operation).items()}}
               if self.operation.enabled else {}),
            **({"faults": [{k: v for k, v in dataclasses.asdict(f).items() if v is not None}
                           for f in self.faults]} if self.faults else {}),
        }

    def _safety_dict(self) -> dict[str, float]:
        sf = self.safety
        d = {"payload_error_m": float(sf.payload_error_m),
             "startup_error_m": float(sf.startup_error_m)}
        if sf.check_from_s is not None:
            d["check_from_s"] = float(sf.check_from_s)
        d["altitude_floor_m"] = float(sf.altitude_floor_m)
        d["max_cable_angle_deg"] = float(sf.max_cable_angle_deg)
        return d


# --------------------------------------------------------------------------------------
# loading


def load_mission(path: str | Path | None) -> Mission:
    """Load and validate a mission file; ``None`` gives the paper's scenario."""
    return parse_mission(*read_mission_data(path))


def read_mission_data(path: str | Path | None) -> tuple[dict, str]:
    """(the file's TOML as a dict, its source name) without validating it; ``None`` gives
    ({}, "<defaults>"). For callers that change keys before :func:`parse_mission`."""
    if path is None:
        return {}, "<defaults>"
    src = str(path)
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise MissionError(f"{src}: file not found", source=src, problem="file not found") from None
    except IsADirectoryError:
        raise MissionError(f"{src}: is a directory; must be a mission file (.toml)",
                           source=src) from None
    except OSError as e:
        raise MissionError(f"{src}: cannot read ({e.strerror})", source=src) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise MissionError(f"{src}: invalid TOML: not UTF-8 ({e.reason} at byte {e.start})",
                           source=src) from None
    except tomllib.TOMLDecodeError as e:
        raise MissionError(f"{src}: invalid TOML: {e}", source=src) from None
    return data, src


def parse_mission(data: dict, source: str) -> Mission:
    """Validate a mission given as a dict in the file's layout (as ``tomllib`` gives it).

    ``source`` names the origin in error messages (and is kept in ``Mission.source``).
    """
    return _Parser(source).mission(data)


# ---- value formatting for messages


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list | tuple):
        s = "[" + ", ".join(_show(x) for x in v) + "]"
        return s if len(s) <= 60 else s[:57] + "...]"
    if isinstance(v, dict):
        return "a table"
    return repr(v)


def _typename(v: Any) -> str:
    if isinstance(v, dict):
        return "table"
    if isinstance(v, list | tuple):
        return "list"
    return type(v).__name__


def _num_str(x: float) -> str:
    return f"{x:g}"


_MISSING = object()


class _Parser:
    def __init__(self, source: str):
        self.source = source

    # ---- error helpers
    def fail(self, key: str | None, problem: str):
        msg = f"{self.source}: {key}: {problem}" if key else f"{self.source}: {problem}"
        raise MissionError(msg, source=self.source, key=key, problem=problem)

    def bad(self, key: str, value: Any, allowed: str, typed: bool = False):
        got = f"got {_show(value)} ({_typename(value)})" if typed else f"got {_show(value)}"
        self.fail(key, f"{got}; {allowed}")

    # ---- tables
    def table(self, data: Any, path: str, allowed: tuple[str, ...]) -> dict:
        if not isinstance(data, dict):
            self.bad(path or "<top level>", data, "must be a table", typed=True)
        for k in data:
            if k not in allowed:
                where = f"{path}.{k}" if path else k
                self.fail(where, f"unknown key; allowed keys: {', '.join(sorted(allowed))}")
        return data

    # ---- scalars
    def number(self, v: Any, key: str, *, lo: float | None = None, lo_open: bool = True,
               hi: float | None = None, hi_open: bool = False, allow_inf: bool = False,
               what: str | None = None) -> float:
        """A float. ``lo``/``hi`` are bounds; open bounds are exclusive."""
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.bad(key, v, "must be a number", typed=True)
        x = float(v)
        if math.isnan(x) or (math.isinf(x) and not allow_inf):
            self.bad(key, v, "must be a finite number")
        ok = True
        if lo is not None:
            ok = ok and (x > lo if lo_open else x >= lo)
        if hi is not None:
            ok = ok and (x < hi if hi_open else x <= hi)
        if not ok:
            if what is None:
                if lo == 0.0 and lo_open and hi is None:
                    what = "must be a positive number"
                elif lo is not None and hi is None:
                    what = f"must be a number {'>' if lo_open else '>='} {_num_str(lo)}"
                elif lo is None and hi is not None:
                    what = f"must be a number {'<' if hi_open else '<='} {_num_str(hi)}"
                else:
                    lb = "(" if lo_open else "["
                    rb = ")" if hi_open else "]"
                    what = f"must be a number in {lb}{_num_str(lo)}, {_num_str(hi)}{rb}"
            self.bad(key, x, what)
        return x

    def positive(self, v, key, **kw) -> float:
        return self.number(v, key, lo=0.0, **kw)

    def nonneg(self, v, key, **kw) -> float:
        return self.number(v, key, lo=0.0, lo_open=False, **kw)

    def integer(self, v: Any, key: str, *, lo: int, what: str, hi: int | None = None) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                self.bad(key, v, f"must be an integer (write {int(v)}, not {v!r})", typed=True)
            self.bad(key, v, "must be an integer", typed=True)
        if v < lo or (hi is not None and v > hi):
            self.bad(key, v, what)
        return int(v)

    def string(self, v: Any, key: str) -> str:
        if not isinstance(v, str):
            self.bad(key, v, "must be a string", typed=True)
        return v

    def choice(self, v: Any, key: str, allowed: tuple[str, ...]) -> str:
        s = self.string(v, key)
        if s not in allowed:
            self.bad(key, s, "must be one of " + ", ".join(json.dumps(a) for a in allowed))
        return s

    def controller_kind(self, v: Any) -> str:
        """A built-in controller or an import path (imported only when it flies)."""
        from quadlift.control.registry import HELP, is_spec

        if not (isinstance(v, str) and is_spec(v)):
            self.bad("controller.kind", v, f"must be {HELP}")
        return v

    def boolean(self, v: Any, key: str) -> bool:
        if not isinstance(v, bool):
            self.bad(key, v, "must be true or false", typed=True)
        return v

    # ---- vectors
    def vector(self, v: Any, key: str, n: int, elem=None, *, broadcast: bool = False,
               count_note: str = "", **kw) -> tuple[float, ...]:
        """A list of ``n`` numbers, each checked by ``elem`` (default: any finite)."""
        elem = elem or self.number
        noun = f"a list of {n} numbers{count_note}"
        if broadcast and not isinstance(v, list | tuple):
            if isinstance(v, bool) or not isinstance(v, int | float):
                self.bad(key, v, f"must be a number or {noun}", typed=True)
            x = elem(v, key, **kw)
            return (x,) * n
        if not isinstance(v, list | tuple):
            self.bad(key, v, f"must be {noun}", typed=True)
        if len(v) != n:
            self.fail(key, f"got {len(v)} value{'s' if len(v) != 1 else ''}; must be {noun}")
        return tuple(elem(x, f"{key}[{j}]", **kw) for j, x in enumerate(v))

    def numbers(self, v: Any, key: str) -> tuple[float, ...]:
        """A list of any number of finite numbers."""
        if not isinstance(v, list | tuple):
            self.bad(key, v, "must be a list of numbers", typed=True)
        return tuple(self.number(x, f"{key}[{j}]") for j, x in enumerate(v))

    def points(self, v: Any, key: str, n: int | None, count_note: str = "") -> tuple[Vec3, ...]:
        """A list of [x, y, z] points (``n`` of them, or any number if ``None``)."""
        noun = (f"a list of {n} points [x, y, z]{count_note}" if n is not None
                else "a list of points [x, y, z]")
        if not isinstance(v, list | tuple):
            self.bad(key, v, f"must be {noun}", typed=True)
        if n is not None and len(v) != n:
            self.fail(key, f"got {len(v)} point{'s' if len(v) != 1 else ''}; must be {noun}")
        return tuple(self.vector(q, f"{key}[{j}]", 3) for j, q in enumerate(v))

    # ---- the mission
    TOP_KEYS = ("name", "description", "duration_s", "seed", "gravity_m_s2", "vehicles",
                "payload", "cables", "formation", "initial", "reference", "events", "wind",
                "windows", "nominal", "controller", "rates", "origin", "link", "safety", "ground",
                "operation", "faults")

    def mission(self, data: dict) -> Mission:
        d = self.table(data, "", self.TOP_KEYS)
        base = Mission()
        name = self.string(d.get("name", base.name), "name")
        description = self.string(d.get("description", base.description), "description")
        duration = self.positive(d.get("duration_s", base.duration_s), "duration_s")
        seed = self.integer(d.get("seed", base.seed), "seed", lo=0,
                            what="must be an integer >= 0")
        gravity = self.positive(d.get("gravity_m_s2", base.gravity_m_s2), "gravity_m_s2")

        count, vehicle = self.vehicles(d.get("vehicles", {}))
        cnote = f" (one per vehicle, vehicles.count = {count})"
        payload = self.payload(d.get("payload", {}), count, cnote)
        cables = self.cables(d.get("cables", {}))
        formation = self.formation(d.get("formation", {}), count, cnote, duration)
        initial = self.initial(d.get("initial", {}))
        reference = self.reference(d.get("reference", {}), duration)
        events = self.events(d.get("events", _MISSING), duration)
        wind = self.wind(d.get("wind", {}), seed)
        windows = self.windows(d.get("windows", _MISSING), duration)
        nominal = self.nominal(d.get("nominal", {}))
        controller = self.controller(d.get("controller", {}))
        rates = self.rates(d.get("rates", {}))

        m = Mission(name=name, description=description, source=self.source,
                    duration_s=duration, seed=seed, gravity_m_s2=gravity,
                    vehicle_count=count, vehicle=vehicle, payload=payload, cables=cables,
                    formation=formation, initial=initial, reference=reference, events=events,
                    wind=wind, windows=windows, nominal=nominal, controller=controller,
                    rates=rates, origin=self.origin(d.get("origin", {})),
                    link=self.link(d.get("link", {}), seed, count, duration),
                    safety=self.safety(d.get("safety", {}), duration),
                    ground=self.ground(d.get("ground", _MISSING)),
                    operation=self.operation(d.get("operation", _MISSING)),
                    faults=self.faults(d.get("faults", []), count, duration))
        self.check_formation(m)
        self.check_operation(m)
        self.check_above_ground(m)
        self.check_balance(m)
        self.check_hover_thrust(m)
        self.check_cable_load(m)
        self.check_gust_demand(m)
        return m

    def vehicles(self, data) -> tuple[int, Vehicle]:
        keys = ("count",) + tuple(f.name for f in dataclasses.fields(Vehicle))
        t = self.table(data, "vehicles", keys)
        b = Vehicle()
        count = self.integer(t.get("count", 4), "vehicles.count", lo=3,
                             what="must be an integer >= 3 (fewer cables cannot span 3-D)")
        if count > MAX_VEHICLES:
            self.bad("vehicles.count", count, f"must be at most {MAX_VEHICLES} (the fleet's UDP port "
                     "plan and system ids, docs/SITL.md)")
        k = "vehicles."
        vehicle = Vehicle(
            mass_kg=self.positive(t.get("mass_kg", b.mass_kg), k + "mass_kg"),
            inertia_kgm2=self.vector(t.get("inertia_kgm2", b.inertia_kgm2), k + "inertia_kgm2",
                                     3, self.positive),
            arm_length_m=self.positive(t.get("arm_length_m", b.arm_length_m), k + "arm_length_m"),
            thrust_coeff=self.positive(t.get("thrust_coeff", b.thrust_coeff), k + "thrust_coeff"),
            drag_coeff=self.positive(t.get("drag_coeff", b.drag_coeff), k + "drag_coeff"),
            rotor_time_constant_s=self.positive(
                t.get("rotor_time_constant_s", b.rotor_time_constant_s),
                k + "rotor_time_constant_s"),
            rotor_speed_min_rad_s=self.nonneg(
                t.get("rotor_speed_min_rad_s", b.rotor_speed_min_rad_s),
                k + "rotor_speed_min_rad_s"),
            rotor_speed_max_rad_s=self.positive(
                t.get("rotor_speed_max_rad_s", b.rotor_speed_max_rad_s),
                k + "rotor_speed_max_rad_s"),
            gear_height_m=self.positive(t.get("gear_height_m", b.gear_height_m), k + "gear_height_m"),
        )
        if vehicle.rotor_speed_min_rad_s >= vehicle.rotor_speed_max_rad_s:
            self.bad(k + "rotor_speed_min_rad_s", vehicle.rotor_speed_min_rad_s,
                     "must be below vehicles.rotor_speed_max_rad_s = "
                     f"{vehicle.rotor_speed_max_rad_s:g}")
        return count, vehicle

    def payload(self, data, n: int, cnote: str) -> Payload:
        keys = tuple(f.name for f in dataclasses.fields(Payload))
        t = self.table(data, "payload", keys)
        b = Payload()
        shape = self.choice(t.get("shape", b.shape), "payload.shape", PAYLOAD_SHAPES)
        size = self.vector(t.get("size_m", b.size_m), "payload.size_m", 3, self.positive)
        mass = self.positive(t.get("mass_kg", b.mass_kg), "payload.mass_kg")
        inertia = self.vector(t.get("inertia_kgm2", b.inertia_kgm2), "payload.inertia_kgm2", 3,
                              self.positive)
        if "attachments_m" in t:
            att = self.points(t["attachments_m"], "payload.attachments_m", n, cnote)
            half = [0.5 * s for s in size]
            for j, q in enumerate(att):
                if any(abs(q[a]) > half[a] + _BOX_TOL for a in range(3)):
                    self.bad(f"payload.attachments_m[{j}]", list(q),
                             f"must lie on or inside the box payload.size_m = {_show(list(size))}"
                             f" (|x| <= {half[0]:g}, |y| <= {half[1]:g}, |z| <= {half[2]:g})")
        else:
            att = default_attachments(n, size)
        return Payload(shape=shape, size_m=size, mass_kg=mass, inertia_kgm2=inertia,
                       attachments_m=att)

    def cables(self, data) -> Cables:
        t = self.table(data, "cables", tuple(f.name for f in dataclasses.fields(Cables)))
        b = Cables()
        c = Cables(
            stiffness_n_m=self.positive(t.get("stiffness_n_m", b.stiffness_n_m),
                                        "cables.stiffness_n_m"),
            damping_ns_m=self.nonneg(t.get("damping_ns_m", b.damping_ns_m),
                                     "cables.damping_ns_m"),
            rest_length_m=self.positive(t.get("rest_length_m", b.rest_length_m),
                                        "cables.rest_length_m"),
            tension_max_n=self.positive(t.get("tension_max_n", b.tension_max_n),
                                        "cables.tension_max_n"),
            tension_min_n=self.nonneg(t.get("tension_min_n", b.tension_min_n),
                                      "cables.tension_min_n"),
        )
        if c.tension_min_n >= c.tension_max_n:
            if "tension_min_n" in t:
                self.bad("cables.tension_min_n", c.tension_min_n,
                         f"must be below cables.tension_max_n = {c.tension_max_n:g}")
            self.fail("cables.tension_min_n",
                      f"got {c.tension_min_n:g} (the default); must be below "
                      f"cables.tension_max_n = {c.tension_max_n:g}, so set cables.tension_min_n "
                      "lower too")
        return c

    def formation(self, data, n: int, cnote: str, duration: float) -> Formation:
        keys = ("desired_roll_deg", "desired_pitch_deg", "initial_roll_deg", "initial_pitch_deg")
        t = self.table(data, "formation", keys + ("changes",))
        d_roll, d_pitch = default_formation(n, 25.0)
        i_roll, i_pitch = default_formation(n, 10.0)
        defaults = dict(zip(keys, (d_roll, d_pitch, i_roll, i_pitch), strict=True))
        out = {k: self.cable_angles(t.get(k, defaults[k]), f"formation.{k}", n, cnote) for k in keys}
        return Formation(desired_roll_rad=out["desired_roll_deg"],
                         desired_pitch_rad=out["desired_pitch_deg"],
                         initial_roll_rad=out["initial_roll_deg"],
                         initial_pitch_rad=out["initial_pitch_deg"],
                         changes=self.formation_changes(t.get("changes", []), n, cnote, duration))

    def cable_angles(self, v: Any, key: str, n: int, cnote: str) -> tuple[float, ...]:
        return _rad(self.vector(v, key, n, self.number, count_note=cnote, lo=-90.0, hi=90.0, hi_open=True,
                                what="must be a cable angle in (-90, 90) degrees"))

    def formation_changes(self, data, n: int, cnote: str, duration: float) -> tuple[FormationChange, ...]:
        if not isinstance(data, list):
            self.bad("formation.changes", data, "must be an array of tables ([[formation.changes]])",
                     typed=True)
        keys = ("t_s", "desired_roll_deg", "desired_pitch_deg")
        out: list[FormationChange] = []
        for j, c in enumerate(data):
            p = f"formation.changes[{j}]"
            t = self.table(c, p, keys)
            for k in keys:
                if k not in t:
                    self.fail(f"{p}.{k}",
                              "missing; every [[formation.changes]] entry needs " + ", ".join(keys))
            ts = self.nonneg(t["t_s"], p + ".t_s")
            if ts > duration:
                self.bad(p + ".t_s", ts, f"must be within [0, duration_s = {duration:g}]")
            if out and ts <= out[-1].t_s:
                self.bad(p + ".t_s", ts, f"must be later than formation.changes[{j - 1}].t_s = "
                         f"{out[-1].t_s:g} (changes sorted by time)")
            change = FormationChange(
                ts, self.cable_angles(t["desired_roll_deg"], p + ".desired_roll_deg", n, cnote),
                self.cable_angles(t["desired_pitch_deg"], p + ".desired_pitch_deg", n, cnote))
            self.check_directions(cable_direction(change.desired_roll_rad, change.desired_pitch_rad).T, p)
            out.append(change)
        return tuple(out)

    def initial(self, data) -> Initial:
        keys = ("payload_position_m", "payload_velocity_m_s", "payload_attitude_deg", "on_ground")
        t = self.table(data, "initial", keys)
        b = Initial()
        att = self.vector(t.get("payload_attitude_deg", [_deg(a) for a in b.payload_attitude_rad]),
                          "initial.payload_attitude_deg", 3)
        if abs(att[1]) >= 90.0:
            self.bad("initial.payload_attitude_deg[1]", att[1],
                     "pitch must be in (-90, 90) degrees")
        return Initial(
            payload_position_m=self.vector(t.get("payload_position_m", b.payload_position_m),
                                           "initial.payload_position_m", 3),
            payload_velocity_m_s=self.vector(t.get("payload_velocity_m_s",
                                                   b.payload_velocity_m_s),
                                             "initial.payload_velocity_m_s", 3),
            payload_attitude_rad=_rad(att),
            on_ground=self.boolean(t.get("on_ground", False), "initial.on_ground"),
        )

    def reference(self, data, duration: float) -> Reference:
        keys = tuple(f.name for f in dataclasses.fields(Reference))
        t = self.table(data, "reference", keys)
        b = Reference()
        kind = self.choice(t.get("kind", b.kind), "reference.kind", REFERENCE_KINDS)
        ref = Reference(
            kind=kind,
            position_m=self.vector(t.get("position_m", b.position_m), "reference.position_m", 3),
            center_m=self.vector(t.get("center_m", b.center_m), "reference.center_m", 3),
            radius_m=self.positive(t.get("radius_m", b.radius_m), "reference.radius_m"),
            period_s=self.positive(t.get("period_s", b.period_s), "reference.period_s"),
            points_m=self.points(t.get("points_m", []), "reference.points_m", None),
            times_s=self.numbers(t.get("times_s", []), "reference.times_s"),
            takeoff_blend_s=self.nonneg(t.get("takeoff_blend_s", b.takeoff_blend_s),
                                        "reference.takeoff_blend_s"),
        )
        if ref.takeoff_blend_s >= duration:
            self.bad("reference.takeoff_blend_s", ref.takeoff_blend_s,
                     f"must be below duration_s = {duration:g} (0 disables the blend)")
        if kind == "waypoints":
            if len(ref.points_m) < 2:
                self.fail("reference.points_m",
                          f"got {len(ref.points_m)} point{'s' if len(ref.points_m) != 1 else ''};"
                          " kind \"waypoints\" needs at least 2 points [x, y, z]")
            if len(ref.times_s) != len(ref.points_m):
                self.fail("reference.times_s",
                          f"got {len(ref.times_s)} times for {len(ref.points_m)} points; "
                          "must give one time per point in reference.points_m")
            if ref.times_s[0] != 0.0:
                self.bad("reference.times_s[0]", ref.times_s[0], "must be 0")
            for j in range(1, len(ref.times_s)):
                if ref.times_s[j] <= ref.times_s[j - 1]:
                    self.bad(f"reference.times_s[{j}]", ref.times_s[j],
                             f"must be greater than reference.times_s[{j - 1}] = "
                             f"{ref.times_s[j - 1]:g} (times strictly increasing)")
        return ref

    def events(self, data, duration: float) -> tuple[Event, ...]:
        if data is _MISSING:
            default = True
            data = [dataclasses.asdict(e) for e in PAPER_EVENTS]
        else:
            default = False
        if not isinstance(data, list):
            self.bad("events", data, "must be an array of tables ([[events]]), or [] for none",
                     typed=True)
        keys = ("t_s", "payload_mass_kg", "payload_inertia_kgm2")
        out: list[Event] = []
        for j, e in enumerate(data):
            p = f"events[{j}]"
            t = self.table(e, p, keys)
            for k in keys:
                if k not in t:
                    self.fail(f"{p}.{k}", "missing; every [[events]] entry needs "
                              + ", ".join(keys))
            ts = self.nonneg(t["t_s"], p + ".t_s")
            if ts > duration:
                if default:
                    self.fail(p + ".t_s", f"got {ts:g} (the default paper event); must be within "
                              f"[0, duration_s = {duration:g}], or set events = [] for none")
                self.bad(p + ".t_s", ts, f"must be within [0, duration_s = {duration:g}]")
            if out and ts <= out[-1].t_s:
                self.bad(p + ".t_s", ts, f"must be later than events[{j - 1}].t_s = "
                         f"{out[-1].t_s:g} (events sorted by time)")
            out.append(Event(
                t_s=ts,
                payload_mass_kg=self.positive(t["payload_mass_kg"], p + ".payload_mass_kg"),
                payload_inertia_kgm2=self.vector(t["payload_inertia_kgm2"],
                                                 p + ".payload_inertia_kgm2", 3, self.positive),
            ))
        return tuple(out)

    def wind(self, data, mission_seed: int) -> Wind:
        t = self.table(data, "wind", tuple(f.name for f in dataclasses.fields(Wind)))
        b = Wind()
        k = "wind."

        def rng(key, lo_positive):
            v = self.vector(t.get(key, getattr(b, key)), k + key, 2,
                            self.positive if lo_positive else self.nonneg)
            if v[0] > v[1]:
                self.bad(k + key, list(v), "must be [min, max] with min <= max")
            return v

        return Wind(
            enabled=self.boolean(t.get("enabled", b.enabled), k + "enabled"),
            seed=self.integer(t.get("seed", mission_seed), k + "seed", lo=0,
                              what="must be an integer >= 0"),
            quad_force_n=self.nonneg(t.get("quad_force_n", b.quad_force_n), k + "quad_force_n"),
            payload_force_n=self.nonneg(t.get("payload_force_n", b.payload_force_n),
                                        k + "payload_force_n"),
            quad_moment_nm=self.nonneg(t.get("quad_moment_nm", b.quad_moment_nm),
                                       k + "quad_moment_nm"),
            payload_moment_nm=self.nonneg(t.get("payload_moment_nm", b.payload_moment_nm),
                                          k + "payload_moment_nm"),
            gust_duration_s=rng("gust_duration_s", True),
            gust_gap_s=rng("gust_gap_s", False),
        )

    def windows(self, data, duration: float) -> tuple[Window, ...]:
        if data is _MISSING:
            default = True
            data = [dataclasses.asdict(w) for w in PAPER_WINDOWS]
        else:
            default = False
        if not isinstance(data, list):
            self.bad("windows", data, "must be an array of tables ([[windows]]), or [] for none",
                     typed=True)
        keys = ("name", "t0_s", "t1_s")
        extra = ", or give [[windows]] of your own" if default else ""
        out: list[Window] = []
        for j, w in enumerate(data):
            p = f"windows[{j}]"
            t = self.table(w, p, keys)
            for k in keys:
                if k not in t:
                    self.fail(f"{p}.{k}", "missing; every [[windows]] entry needs name, t0_s, t1_s")
            name = self.string(t["name"], p + ".name")
            if not name or any(o.name == name for o in out):
                self.bad(p + ".name", name, "must be a non-empty name not used by another window")
            t0 = self.nonneg(t["t0_s"], p + ".t0_s")
            t1 = self.nonneg(t["t1_s"], p + ".t1_s")
            for key, val in ((".t0_s", t0), (".t1_s", t1)):
                if val > duration:
                    self.bad(p + key, val, f"must be within [0, duration_s = {duration:g}]{extra}")
            if t0 >= t1:
                self.fail(p, f"t0_s = {t0:g} is not before t1_s = {t1:g}; must have t0_s < t1_s")
            out.append(Window(name=name, t0_s=t0, t1_s=t1))
        return tuple(out)

    def nominal(self, data) -> Nominal:
        t = self.table(data, "nominal", ("mass_error", "applies_to"))
        b = Nominal()
        return Nominal(
            mass_error=self.number(t.get("mass_error", b.mass_error), "nominal.mass_error",
                                   lo=-1.0, hi=1.0, hi_open=True,
                                   what="must be a number in (-1, 1) "
                                        "(nominal = true * (1 + mass_error))"),
            applies_to=self.choice(t.get("applies_to", b.applies_to), "nominal.applies_to",
                                   NOMINAL_APPLIES_TO),
        )

    def gains(self, data, path: str, base: LoopGains, extra_keys: tuple[str, ...] = ()) -> LoopGains:
        """A loop's gains; ``extra_keys`` are also allowed in its table (read by the caller)."""
        keys = tuple(f.name for f in dataclasses.fields(LoopGains))
        t = self.table(data, path, keys + extra_keys)
        checks = {"lam": self.positive, "gamma_q": self.nonneg, "gamma_k": self.nonneg,
                  "epsilon": self.nonneg, "mu": self.positive, "q0": self.nonneg,
                  "k0": self.nonneg, "tau_b": self.nonneg}
        vals: dict[str, tuple[float, ...]] = {}
        for k in keys:
            key = f"{path}.{k}"
            if k in ("q_max", "k_max", "b_max"):
                vals[k] = self.vector(t.get(k, getattr(base, k)), key, 3, self.nonneg,
                                      broadcast=True, allow_inf=True)
            else:
                vals[k] = self.vector(t.get(k, getattr(base, k)), key, 3, checks[k],
                                      broadcast=True)
        for cap, init in (("q_max", "q0"), ("k_max", "k0")):
            for j in range(3):
                if vals[cap][j] < vals[init][j]:
                    self.bad(f"{path}.{cap}[{j}]", vals[cap][j],
                             f"must be >= {path}.{init}[{j}] = {vals[init][j]:g}")
        if path.endswith("attitude") and any(v != 0.0 for v in vals["tau_b"]):
            self.bad(f"{path}.tau_b", list(vals["tau_b"]),
                     "must be 0: the onboard attitude loop has no adaptive bias")
        return LoopGains(**vals)

    def controller(self, data) -> Controller:
        t = self.table(data, "controller", ("kind", "yaw_deg", "max_tilt_deg", "rotor_lag_target_s",
                                            "fallback_vertical_weight", "formation_heading_tau_s",
                                            "feedforward_mass_tau_s", "formation_command_feedforward",
                                            "cable_hold_omega_rad_s", "formation_rate_deg_s",
                                            "join_speed_m_s", "join_accel_m_s2", "payload", "formation",
                                            "attitude"))
        b = Controller()
        form = t.get("formation", {})
        gains_f = self.gains(form, "controller.formation", b.formation, _TILT_KEYS)

        def top(key, **bounds):
            """``[controller] key``, defaulting to Controller.key."""
            return self.number(t.get(key, getattr(b, key)), f"controller.{key}", **bounds)

        def tilt(key, **bounds):
            """``[controller.formation] key``, defaulting to Controller.formation_key."""
            return self.number(form.get(key, getattr(b, f"formation_{key}")),
                               f"controller.formation.{key}", **bounds)

        return Controller(
            formation_tilt=self.boolean(form.get("tilt", b.formation_tilt), "controller.formation.tilt"),
            formation_tilt_tau_s=tilt("tilt_tau_s", lo=0.0, hi=10.0,
                                      what="must be a time constant in (0, 10] s"),
            formation_tilt_max_deg=tilt("tilt_max_deg", lo=0.0, hi=45.0,
                                        what="must be a tilt in (0, 45] degrees"),
            formation_tilt_disturbance_gain=tilt("tilt_disturbance_gain", lo=0.0, lo_open=False, hi=2.0,
                                                 what="must be a number in [0, 2] (0 = off)"),
            formation_tilt_disturbance_tau_s=tilt("tilt_disturbance_tau_s", lo=0.0, hi=10.0,
                                                  what="must be a time constant in (0, 10] s"),
            formation_tilt_disturbance_infeasible_only=self.boolean(
                form.get("tilt_disturbance_infeasible_only", b.formation_tilt_disturbance_infeasible_only),
                "controller.formation.tilt_disturbance_infeasible_only"),
            kind=self.controller_kind(t.get("kind", b.kind)),
            yaw_rad=math.radians(self.number(t.get("yaw_deg", 0.0), "controller.yaw_deg")),
            max_tilt_deg=top("max_tilt_deg", lo=0.0, hi=80.0, what="must be a tilt in (0, 80] degrees"),
            rotor_lag_target_s=top("rotor_lag_target_s", lo=0.0, lo_open=False, hi=1.0,
                                   what="must be a time constant in [0, 1] s"
                                        " (0 = no rotor-lag compensation)"),
            fallback_vertical_weight=top("fallback_vertical_weight", lo=0.0, hi=1.0,
                                         what="must be a weight in (0, 1]"),
            formation_heading_tau_s=top("formation_heading_tau_s", lo=0.0, lo_open=False, hi=100.0,
                                        what="must be a time constant in [0, 100] s (0 = no filter)"),
            feedforward_mass_tau_s=top("feedforward_mass_tau_s", lo=0.0, lo_open=False, hi=1000.0,
                                       what="must be a time constant in [0, 1000] s (0 = no adaptation)"),
            formation_command_feedforward=top(
                "formation_command_feedforward", lo=0.0, lo_open=False, hi=2.0,
                what="must be a factor in [0, 2] (0 = the reference acceleration only)"),
            cable_hold_omega_rad_s=top("cable_hold_omega_rad_s", lo=0.0, lo_open=False, hi=200.0,
                                       what="must be a natural frequency in [0, 200] rad/s (0 = off)"),
            formation_rate_deg_s=top("formation_rate_deg_s", lo=0.0, hi=90.0,
                                     what="must be a cable-angle rate in (0, 90] deg/s"),
            join_speed_m_s=top("join_speed_m_s", lo=0.0, lo_open=False, hi=20.0,
                               what="must be a speed in [0, 20] m/s (0 = no join: the raw step)"),
            join_accel_m_s2=top("join_accel_m_s2", lo=0.0, lo_open=False, hi=20.0,
                                what="must be an acceleration in [0, 20] m/s^2 (0 = no join)"),
            payload=self.gains(t.get("payload", {}), "controller.payload", b.payload),
            formation=gains_f,
            attitude=self.gains(t.get("attitude", {}), "controller.attitude", b.attitude),
        )

    def origin(self, data) -> Origin:
        t = self.table(data, "origin", tuple(f.name for f in dataclasses.fields(Origin)))
        b = Origin()
        return Origin(
            lat_deg=self.number(t.get("lat_deg", b.lat_deg), "origin.lat_deg", lo=-90.0,
                                lo_open=False, hi=90.0, what="must be a latitude in [-90, 90] degrees"),
            lon_deg=self.number(t.get("lon_deg", b.lon_deg), "origin.lon_deg", lo=-180.0,
                                lo_open=False, hi=180.0,
                                what="must be a longitude in [-180, 180] degrees"),
            alt_m=self.number(t.get("alt_m", b.alt_m), "origin.alt_m", lo=-1000.0, lo_open=False,
                              hi=100000.0, what="must be an altitude in [-1000, 100000] m AMSL"),
        )

    def channel_value(self, v: Any, key: str, name: str) -> float:
        """One of the five :class:`Channel` values, ``name`` in ``_CHANNEL_KEYS``."""
        if name == "loss":
            return self.number(v, key, lo=0.0, lo_open=False, hi=1.0, hi_open=True,
                               what="must be a probability in [0, 1) (use [[link.outages]] to lose "
                                    "everything)")
        if name == "delay_ms":
            return self.number(v, key, lo=0.0, lo_open=False, hi=10000.0,
                               what="must be a delay in [0, 10000] ms")
        if name == "jitter_ms":
            return self.nonneg(v, key)
        if name == "duplicate":
            return self.number(v, key, lo=0.0, lo_open=False, hi=1.0, hi_open=True,
                               what="must be a probability in [0, 1)")
        return self.number(v, key, lo=0.0, lo_open=False, hi=1.0, what="must be a probability in [0, 1]")

    def link(self, data, mission_seed: int, count: int, duration: float) -> Link:
        t = self.table(data, "link", ("seed", *_CHANNEL_KEYS, *CHANNELS, "outages"))
        # the shorthand: keys at the top of [link] set every channel
        short = {k: self.channel_value(t[k], f"link.{k}", k) for k in _CHANNEL_KEYS if k in t}
        b = Channel()
        channels = {}
        for ch in CHANNELS:
            p = f"link.{ch}"
            ct = self.table(t.get(ch, {}), p, _CHANNEL_KEYS)
            vals = {k: self.channel_value(ct[k], f"{p}.{k}", k) if k in ct else short.get(k, getattr(b, k))
                    for k in _CHANNEL_KEYS}
            if vals["jitter_ms"] > vals["delay_ms"]:
                # say where each value came from when it is not in the channel's own table
                note = {k: "" if k in ct else f" (from link.{k})" if k in short else " (the default)"
                        for k in ("jitter_ms", "delay_ms")}
                self.fail(f"{p}.jitter_ms",
                          f"got {_show(vals['jitter_ms'])}{note['jitter_ms']}; must be <= "
                          f"{p}.delay_ms = {vals['delay_ms']:g}{note['delay_ms']}, "
                          "so that delay - jitter >= 0")
            channels[ch] = Channel(**vals)
        outages = t.get("outages", [])
        if not isinstance(outages, list):
            self.bad("link.outages", outages,
                     "must be an array of tables ([[link.outages]]), or [] for none", typed=True)
        keys = ("start_s", "duration_s", "vehicles", "links")
        out: list[Outage] = []
        for j, o in enumerate(outages):
            p = f"link.outages[{j}]"
            ot = self.table(o, p, keys)
            for k in keys[:2]:
                if k not in ot:
                    self.fail(f"{p}.{k}", "missing; every [[link.outages]] entry needs start_s, duration_s")
            start = self.nonneg(ot["start_s"], p + ".start_s")
            if start >= duration:
                self.bad(p + ".start_s", start, f"must be below duration_s = {duration:g}")
            out.append(Outage(
                start_s=start,
                duration_s=self.positive(ot["duration_s"], p + ".duration_s"),
                vehicles=self.system_ids(ot.get("vehicles", []), p + ".vehicles", count),
                links=self.outage_links(ot.get("links", list(OUTAGE_LINKS)), p + ".links"),
            ))
        return Link(
            seed=self.integer(t.get("seed", mission_seed), "link.seed", lo=0,
                              what="must be an integer >= 0"),
            outages=tuple(out), **channels,
        )

    def system_ids(self, v: Any, key: str, count: int) -> tuple[int, ...]:
        """Distinct vehicle system ids 1..count; ``[]`` = every vehicle."""
        allowed = f"a system id in 1..{count} (vehicles.count = {count})"
        if not isinstance(v, list | tuple):
            self.bad(key, v, f"must be a list of system ids 1..{count}, or [] for every vehicle",
                     typed=True)
        out: list[int] = []
        for j, x in enumerate(v):
            i = self.integer(x, f"{key}[{j}]", lo=1, what=f"must be {allowed}")
            if i > count:
                self.bad(f"{key}[{j}]", i, f"must be {allowed}")
            if i in out:
                self.bad(f"{key}[{j}]", i, f"must not repeat {key}[{out.index(i)}]")
            out.append(i)
        return tuple(out)

    def outage_links(self, v: Any, key: str) -> tuple[str, ...]:
        """A non-empty list of distinct names from OUTAGE_LINKS."""
        noun = "a non-empty list of " + ", ".join(json.dumps(a) for a in OUTAGE_LINKS)
        if not isinstance(v, list | tuple):
            self.bad(key, v, f"must be {noun}", typed=True)
        if not v:
            self.bad(key, v, f"must be {noun}")
        out: list[str] = []
        for j, x in enumerate(v):
            name = self.choice(x, f"{key}[{j}]", OUTAGE_LINKS)
            if name in out:
                self.bad(f"{key}[{j}]", name, f"must not repeat {key}[{out.index(name)}]")
            out.append(name)
        return tuple(out)

    def ground(self, data) -> Ground:
        if data is _MISSING:
            return Ground()
        t = self.table(data, "ground", tuple(f.name for f in dataclasses.fields(Ground)))
        b, k = Ground(), "ground."
        damping = self.positive(t.get("contact_damping_ratio", b.contact_damping_ratio),
                                k + "contact_damping_ratio")
        if damping > 2.0:
            self.bad(k + "contact_damping_ratio", damping, "must be in (0, 2] (2: twice critical)")
        freq = self.positive(t.get("contact_frequency_hz", b.contact_frequency_hz),
                             k + "contact_frequency_hz")
        if freq > 60.0:
            self.bad(k + "contact_frequency_hz", freq, "must be at most 60 Hz (stiffer contact makes "
                     "the 1 kHz RK4 step unstable on the payload's corners)")
        return Ground(
            enabled=self.boolean(t.get("enabled", True), k + "enabled"),
            altitude_m=self.number(t.get("altitude_m", b.altitude_m), k + "altitude_m"),
            contact_frequency_hz=freq, contact_damping_ratio=damping,
            friction=self.nonneg(t.get("friction", b.friction), k + "friction"),
            crash_speed_m_s=self.positive(t.get("crash_speed_m_s", b.crash_speed_m_s),
                                          k + "crash_speed_m_s"))

    def operation(self, data) -> Operation:
        if data is _MISSING:
            return Operation()
        t = self.table(data, "operation", tuple(f.name for f in dataclasses.fields(Operation)))
        b, k = Operation(), "operation."
        vals = {}
        for f in dataclasses.fields(Operation):
            if f.name == "enabled":
                vals[f.name] = self.boolean(t.get(f.name, True), k + f.name)
            elif f.name == "setdown_m":
                vals[f.name] = self.vector(t.get(f.name, b.setdown_m), k + f.name, 2)
            elif f.name in ("pickup_slack_m",):
                vals[f.name] = self.nonneg(t.get(f.name, getattr(b, f.name)), k + f.name)
            else:
                vals[f.name] = self.positive(t.get(f.name, getattr(b, f.name)), k + f.name)
        return Operation(**vals)

    def faults(self, data, count: int, duration: float) -> tuple[Fault, ...]:
        if not isinstance(data, list):
            self.bad("faults", data, "must be an array of tables ([[faults]])", typed=True)
        out = []
        for j, e in enumerate(data):
            p = f"faults[{j}]"
            t = self.table(e, p, tuple(f.name for f in dataclasses.fields(Fault)))
            for k in ("t_s", "vehicle", "kind"):
                if k not in t:
                    self.fail(f"{p}.{k}", "missing; every [[faults]] entry needs t_s, vehicle and kind")
            ts = self.nonneg(t["t_s"], p + ".t_s")
            if ts > duration:
                self.bad(p + ".t_s", ts, f"must be within [0, duration_s = {duration:g}]")
            kind = self.choice(t["kind"], p + ".kind", FAULT_KINDS)
            gust = kind == "gust"
            vehicle = self.integer(t["vehicle"], p + ".vehicle", lo=0 if gust else 1, hi=count,
                                   what=(f"must be a body, 0 (the payload) or a vehicle 1..{count}" if gust
                                         else f"must be a vehicle, 1..{count}"))
            motor = self.integer(t.get("motor", 1), p + ".motor", lo=1, hi=4, what="must be a motor, 1..4")
            dur = t.get("duration_s")
            if dur is not None:
                dur = self.positive(dur, p + ".duration_s")
                if kind == "cable_cut":
                    self.fail(p + ".duration_s", "a cut cable stays cut: leave duration_s out")
            force = None
            if gust:
                if dur is None or "force_n" not in t:
                    self.fail(p, "a gust needs force_n (N, [x, y, z]) and duration_s")
                force = self.vector(t["force_n"], p + ".force_n", 3)
            elif "force_n" in t:
                self.fail(p + ".force_n", "only a gust has a force; leave it out")
            out.append(Fault(ts, vehicle, kind, motor, dur, force))
        return tuple(sorted(out, key=lambda f: f.t_s))

    def check_operation(self, m: Mission) -> None:
        """A start on the ground needs a ground and the operation that lifts from it; the
        operation starts from the ground; the payload rests at its resting height."""
        ini, op, gr = m.initial, m.operation, m.ground
        if ini.on_ground and not gr.enabled:
            self.fail("initial.on_ground", "needs a [ground] to rest on")
        if ini.on_ground and not op.enabled:
            self.fail("initial.on_ground", "needs an [operation] that takes off from the ground")
        if op.enabled and not ini.on_ground:
            self.fail("operation", "starts from the ground: set initial.on_ground = true")
        if not ini.on_ground:
            return
        rest = gr.altitude_m + 0.5 * m.payload.size_m[2]
        if abs(ini.payload_position_m[2] - rest) > 1e-3:
            self.fail("initial.payload_position_m", f"z = {ini.payload_position_m[2]:g} m; a payload on "
                      f"the ground rests at z = {rest:g} m (ground.altitude_m + half the box's height)")
        if op.pickup_slack_m >= m.cables.rest_length_m:
            self.fail("operation.pickup_slack_m", f"got {op.pickup_slack_m:g} m; must be below "
                      f"cables.rest_length_m = {m.cables.rest_length_m:g} m")

    def check_above_ground(self, m: Mission) -> None:
        """A body that starts below the ground would be thrown out of it by its contact springs."""
        gr = m.ground
        if not gr.enabled:
            return
        bottom = m.initial.payload_position_m[2] - 0.5 * m.payload.size_m[2]
        if bottom < gr.altitude_m - 1e-9:
            self.fail("initial.payload_position_m", f"the payload's box starts at z = {bottom:g} m, "
                      f"below the ground (ground.altitude_m = {gr.altitude_m:g}); raise it by "
                      f"{gr.altitude_m - bottom:g} m or lower the ground")

    def safety(self, data, duration: float) -> Safety:
        t = self.table(data, "safety", tuple(f.name for f in dataclasses.fields(Safety)))
        b = Safety()
        k = "safety."
        payload_error = self.positive(t.get("payload_error_m", b.payload_error_m), k + "payload_error_m")
        startup_error = self.positive(t.get("startup_error_m", b.startup_error_m), k + "startup_error_m")
        if startup_error < payload_error:
            if "startup_error_m" in t:
                self.bad(k + "startup_error_m", startup_error,
                         f"must be >= safety.payload_error_m = {payload_error:g}")
            self.fail(k + "startup_error_m",
                      f"got {startup_error:g} (the default); must be >= safety.payload_error_m = "
                      f"{payload_error:g}, so set safety.startup_error_m higher too")
        check_from = None
        if "check_from_s" in t:
            check_from = self.nonneg(t["check_from_s"], k + "check_from_s")
            if check_from >= duration:
                self.bad(k + "check_from_s", check_from,
                         f"must be below duration_s = {duration:g} (omit it for the start of the "
                         "first window)")
        return Safety(
            payload_error_m=payload_error,
            startup_error_m=startup_error,
            check_from_s=check_from,
            altitude_floor_m=self.number(t.get("altitude_floor_m", b.altitude_floor_m),
                                         k + "altitude_floor_m"),
            max_cable_angle_deg=self.number(t.get("max_cable_angle_deg", b.max_cable_angle_deg),
                                            k + "max_cable_angle_deg", lo=0.0, hi=180.0, hi_open=True,
                                            what="must be an angle in (0, 180) degrees from the vertical"),
        )

    def rates(self, data) -> Rates:
        t = self.table(data, "rates", ("physics_dt_s", "attitude_hz", "ground_hz"))
        b = Rates()
        dt = self.number(t.get("physics_dt_s", b.physics_dt_s), "rates.physics_dt_s",
                         lo=0.0, hi=0.01, what="must be in (0, 0.01] s")
        out = {}
        for k in ("attitude_hz", "ground_hz"):
            hz = self.positive(t.get(k, getattr(b, k)), "rates." + k)
            steps = 1.0 / (dt * hz)
            if steps < 1.0 - _STEP_TOL or abs(steps - round(steps)) > _STEP_TOL * max(1, steps):
                inv = 1.0 / dt
                examples = ""
                if abs(inv - round(inv)) < 1e-6:
                    f = int(round(inv))
                    divs = [f // s for s in range(1, 11) if f % s == 0][:6]
                    examples = ", e.g. " + ", ".join(f"{x:g}" for x in divs) + " Hz"
                self.fail("rates." + k,
                          f"got {hz:g} Hz, which is 1/(physics_dt_s * {k}) = {steps:.4g} "
                          f"physics steps per tick; must be a whole number of steps >= 1 with "
                          f"physics_dt_s = {dt:g}{examples}")
            out[k] = hz
        return Rates(physics_dt_s=dt, **out)

    # ---- cross-field checks
    def check_formation(self, m: Mission) -> None:
        self.check_directions(m.formation.desired_directions().T, "formation")

    def check_directions(self, D: np.ndarray, key: str) -> None:
        """Desired cable directions (3 x N) that span 3-D and can hold a weight."""
        rank = int(np.linalg.matrix_rank(D, tol=_RANK_TOL))
        if rank < 3:
            self.fail(key, f"desired cable directions do not span 3-D (rank {rank}); "
                      "cables must not all lie in one plane through the payload")
        from scipy.optimize import nnls  # imported here: scipy is slow to import

        f, residual = nnls(D, np.array([0.0, 0.0, 1.0]))
        if residual > _NNLS_TOL:
            self.fail(key, "desired cable directions cannot hold the payload's weight "
                      f"with non-negative tensions (residual {residual:.3g} of a unit load); "
                      "cables must lean so that straight up lies inside the cone they span, "
                      "e.g. each leaning outward from the payload's centre")

    def check_balance(self, m: Mission) -> None:
        """The start is built as a static hover at the initial cable angles and attitude: refuse
        one that cannot hold the payload still (within geometry.BALANCE_TOL of its weight)."""
        from quadlift.geometry import BALANCE_TOL, cable_directions, euler_to_matrix, static_tensions

        f, att = m.formation, m.initial.payload_attitude_rad
        dirs = cable_directions(f.initial_roll_rad, f.initial_pitch_rad, att[2])
        weight = m.payload.mass_kg * m.gravity_m_s2
        t, resid = static_tensions(np.asarray(m.payload.attachments_m, float), dirs, euler_to_matrix(*att),
                                   weight)
        if resid > BALANCE_TOL * weight or (t < 0.0).any():
            self.fail("formation.initial_roll_deg", f"the initial cable angles cannot hold the payload "
                      f"still (balance missed by {resid:.3g} N of its {weight:.3g} N weight, tensions "
                      f"{np.round(t, 2).tolist()} N); the start is a static hover: give angles whose "
                      f"cables balance the payload's force and moment (the defaults do)")

    def hover_tensions(self, m: Mission, mass_kg: float, roll, pitch) -> np.ndarray:
        """The cable tensions (N) the tension distribution asks to hold a payload of ``mass_kg``
        at hover in the formation (roll, pitch): the least-norm ones along its directions."""
        d = cable_direction(roll, pitch).T
        return np.linalg.pinv(d) @ np.array([0.0, 0.0, mass_kg * m.gravity_m_s2])

    def check_cable_load(self, m: Mission) -> None:
        """Every cable carries more than the gusts on its vehicle, in every formation the mission
        asks for and at the lightest payload it carries: a cable whose share of the payload is
        below the force a gust puts on its vehicle cannot stay taut (the vehicle is pushed along
        it harder than the payload pulls back; 16 vehicles on a 0.8 kg payload hold 0.5 N each
        against 2 N gusts), and a flight of them is slack cables snapping taut."""
        if not m.wind.enabled or m.wind.quad_force_n <= 0.0:
            return
        light = min([m.payload.mass_kg] + [e.payload_mass_kg for e in m.events])
        f = m.formation
        for key, roll, pitch in [("formation.desired_roll_deg", f.desired_roll_rad, f.desired_pitch_rad)] + [
                (f"formation.changes[{j}].desired_roll_deg", c.desired_roll_rad, c.desired_pitch_rad)
                for j, c in enumerate(f.changes)]:
            t = self.hover_tensions(m, light, roll, pitch)
            if t.min() <= m.wind.quad_force_n:
                self.fail(key, f"the lightest payload ({light:g} kg) hangs {t.min():.2f} N on its least "
                          f"loaded cable of {m.n} in this formation, not more than the "
                          f"{m.wind.quad_force_n:g} N gusts on its vehicle (wind.quad_force_n): that "
                          f"cable cannot stay taut; carry it with fewer vehicles, or lean the cables less")

    def check_gust_demand(self, m: Mission) -> None:
        """The payload's gusts (each axis within +-wind.payload_force_n) can be held by cables
        within the safety envelope: at the lightest payload, a gust at a corner of that box (up,
        and sideways along a diagonal) leaves the cables to pull (-sqrt(2) G sideways, W - G up),
        which must lean less than safety.max_cable_angle_deg from the vertical (the paper's own
        scenario needs 44 deg after its drop: 10 N on 2.5 kg)."""
        g = m.wind.payload_force_n
        if not m.wind.enabled or g <= 0.0:
            return
        light = min([m.payload.mass_kg] + [e.payload_mass_kg for e in m.events])
        up = light * m.gravity_m_s2 - g
        lean = math.degrees(math.atan2(math.sqrt(2.0) * g, up))
        if lean >= m.safety.max_cable_angle_deg:
            self.fail("wind.payload_force_n", f"got {g:g}: against the lightest payload ({light:g} kg) such "
                      f"gusts need the cables to pull {lean:.0f} deg from the vertical, beyond the "
                      f"{m.safety.max_cable_angle_deg:g} deg the safety envelope allows "
                      f"(safety.max_cable_angle_deg): no formation can hold it")

    def check_hover_thrust(self, m: Mission) -> None:
        v = m.vehicle
        m_p = max([m.payload.mass_kg] + [e.payload_mass_kg for e in m.events])
        need = HOVER_THRUST_MARGIN * (v.mass_kg + m_p / m.n) * m.gravity_m_s2
        have = v.max_thrust_n
        if not need < have:
            w_need = math.sqrt(need / (4.0 * v.thrust_coeff))
            self.fail(
                "vehicles.rotor_speed_max_rad_s",
                f"got {v.rotor_speed_max_rad_s:g}: max thrust 4 c_T w_max^2 = {have:.1f} N per "
                f"vehicle is below {HOVER_THRUST_MARGIN:g} x ({v.mass_kg:g} kg + {m_p:g} kg / "
                f"{m.n}) x {m.gravity_m_s2:g} m/s^2 = {need:.1f} N; must be above "
                f"{w_need:.0f} rad/s (or raise thrust_coeff, or lower the masses)")
        self.check_formation_thrust(m, m_p)

    def check_formation_thrust(self, m: Mission, m_p: float) -> None:
        """The same margin with the cables' lean: a vehicle pulls its cable sideways as well as
        up, so at hover it thrusts |m_Q g + T_i n_i|, more than its share of the weight."""
        v, f = m.vehicle, m.formation
        for key, roll, pitch in [("formation.initial_roll_deg", f.initial_roll_rad, f.initial_pitch_rad),
                                 ("formation.desired_roll_deg", f.desired_roll_rad, f.desired_pitch_rad)] + [
                (f"formation.changes[{j}].desired_roll_deg", c.desired_roll_rad, c.desired_pitch_rad)
                for j, c in enumerate(f.changes)]:
            pull = self.hover_tensions(m, m_p, roll, pitch)[:, None] * cable_direction(roll, pitch)
            pull[:, 2] += v.mass_kg * m.gravity_m_s2
            need = HOVER_THRUST_MARGIN * float(np.linalg.norm(pull, axis=1).max())
            if not need < v.max_thrust_n:
                self.fail(key, f"at hover with the heaviest payload ({m_p:g} kg) the most loaded vehicle of "
                          f"{m.n} would thrust {need / HOVER_THRUST_MARGIN:.1f} N along its leaning cable, "
                          f"{HOVER_THRUST_MARGIN:g} x that is above its {v.max_thrust_n:.1f} N maximum "
                          f"(vehicles.rotor_speed_max_rad_s): carry it with more vehicles, or lean the "
                          f"cables less")

