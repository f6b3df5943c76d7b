"""What a ground controller is to quadlift: the protocol every runner flies (docs/CONTROLLERS.md).

The in-process runner, the MAVLink ground station and the campaigns call the same object:
``Controller(mission, kind)``, then once per ground tick
``update(t, p_p, v_p, q_p, quad_p, quad_v, dt=None) -> targets`` with

- ``t``: the sim time (s) the targets are for;
- ``p_p``, ``v_p`` (3,): the payload's position and velocity (world ENU, m, m/s);
- ``q_p`` (4,): its attitude quaternion (w, x, y, z; body -> world);
- ``quad_p``, ``quad_v`` (N, 3): each vehicle's position and velocity;
- ``dt``: the time since the previous update when it is not one ground tick (a ground
  station that missed ticks), else None;
- ``targets`` (N, 4): each vehicle's roll, pitch, yaw (rad) and collective thrust (N), which
  the vehicles' onboard attitude loops fly.

It reads only what a ground station measures (no tensions, no true parameters) and must
not import ``sim``. :class:`GroundControl` supplies everything else the runners read, so a
new controller subclasses it and writes ``update``: ``tick`` (what the logs and the safety
envelope record: fill at least ``tick.ref`` and ``tick.error``), the nominal masses, the
attachment points, the desired cable directions, gain and bias arrays for the logs (empty
unless the controller adapts), ``accelerations`` for the station's Smith predictor
(default: none known, the states coast), ``engage`` / ``engage_masses`` (what the vehicles
carry when control begins; default: ignored), ``clock_rate`` (the mission clock eases back in
after a hold; default: ignored) and ``link_delay`` (the loop delay the station measures; default:
ignored).
"""

from dataclasses import dataclass

import numpy as np

from quadlift.geometry import cable_directions
from quadlift.reference import reference_state


@dataclass
class GroundTick:
    """What one update decided, for logs and plots (arrays are reused between ticks)."""

    ref: np.ndarray  # (3,) reference the payload loop tracked this tick
    error: np.ndarray  # (3,) payload position error e_P = reference - position
    s: np.ndarray  # (3,) payload sliding variable
    force: np.ndarray  # (3,) u_P, total cable force commanded
    tension_d: np.ndarray  # (N,) desired tensions
    residual: np.ndarray  # (3,) part of u_P the bounded tensions cannot carry
    formation_error: np.ndarray  # (N, 3)
    thrust_vector: np.ndarray  # (N, 3) u_Qi
    limited: np.ndarray  # (N,) tilt/thrust limited this tick
    targets: np.ndarray  # (N, 4) roll, pitch, yaw (rad), thrust (N)

    @classmethod
    def zeros(cls, n: int) -> "GroundTick":
        z3 = np.zeros(3)
        return cls(z3.copy(), z3.copy(), z3.copy(), z3.copy(), np.zeros(n), z3.copy(), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros(n, dtype=np.bool_), np.zeros((n, 4)))


class GroundControl:
    """The base of every ground controller: the protocol's state and defaults."""

    def __init__(self, mission, kind: str):
        self.mission = mission
        self.kind = kind
        n = self.n = mission.vehicle_count
        self.dt = 1.0 / mission.rates.ground_hz
        self.g = float(mission.gravity_m_s2)
        self.m_p_hat = mission.payload.mass_kg * mission.nominal.factor("payload")
        self.m_q_hat = np.full(n, mission.vehicle.mass_kg * mission.nominal.factor("vehicle"))
        self.attach_body = np.asarray(mission.payload.attachments_m, dtype=float)
        f = mission.formation
        self._nd = cable_directions(f.desired_roll_rad, f.desired_pitch_rad).T.copy()
        self.gains_p = np.zeros((2, 3))  # adaptive gains q^, k^ of the payload loop (logs)
        self.gains_f = np.zeros((n, 2, 3))  # of each vehicle's formation loop
        self.bias_p = np.zeros(3)  # adaptive biases (m/s^2)
        self.bias_f = np.zeros((n, 3))
        self.tick = GroundTick.zeros(n)
        # t -> (p, v, a): the path to track instead of the mission's reference, when set (an
        # [operation]'s climb, route, transfer and set-down; quadlift.control.operation)
        self.path = None

    def update(self, t, p_p, v_p, q_p, quad_p, quad_v, dt: float | None = None) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must implement update()")

    def path_at(self, t: float):
        """(p, v, a) of the path the payload is to fly at mission time t: ``path`` when set (an
        operation's), else the mission's reference (where a take-over joins it: control.clock)."""
        return self.path(t) if self.path is not None else reference_state(self.mission.reference, t)

    @property
    def desired_directions(self) -> np.ndarray:
        """(N, 3) the desired cable directions of this tick (world; default: the mission's)."""
        return self._nd

    @property
    def qp_fallbacks(self) -> int:
        """Ticks the tension distribution fell back to its infeasible-request branch."""
        return 0

    def accelerations(self, p_p: np.ndarray, quad_p: np.ndarray) -> np.ndarray:
        """(1 + N, 3) the acceleration the last targets give the payload and each vehicle, for
        the station's Smith predictor (quadlift.control.align); default: none known."""
        return np.zeros((self.n + 1, 3))

    def engage(self, thrust_n: np.ndarray, quad_q: np.ndarray) -> None:
        """Called once before the first update with what the vehicles carry as control begins:
        each one's collective thrust (N, from its rotor speeds) and attitude quaternion (N, 4;
        w, x, y, z, body -> world), so a controller can start from the load already carried
        instead of its nominal masses. Default: nothing."""

    def engage_masses(self, payload_ratio: float, vehicle_ratios: np.ndarray) -> None:
        """Called instead of ``engage`` when the load was measured body by body (an
        [operation]'s pickup, quadlift.control.operation): the payload's and each vehicle's
        true-over-nominal mass ratio. Default: nothing."""

    def clock_rate(self, rate: float, rate_dot: float) -> None:
        """Called every tick by a ground station whose mission clock is easing back to sim speed
        after a hold (quadlift.control.clock): ``rate`` = d(mission time)/d(sim time) and its
        derivative, by which a controller scales its path's velocity (rate) and acceleration
        (rate^2, plus the velocity times rate_dot). Default: nothing."""

    def drop_vehicle(self, i: int) -> bool:
        """Fly on without vehicle i, whose cable was released (quadlift.control.loss); False
        when this controller cannot (the runner then holds the fleet). Default: False."""
        return False

    def set_cable_scale(self, scale: float) -> bool:
        """An operator's new formation in flight (the payload vehicle's QL_CABLE_ANG): every
        desired cable angle (roll and pitch) ``scale`` times the mission's, reached gradually;
        False when this controller cannot change its formation. Default: False."""
        return False

    def link_delay(self, delay_s: float) -> None:
        """Called by a ground station with the loop delay it measures (s of sim time, from a
        state's sample to when the command computed from it acts; median over the last second),
        so a controller can keep its fast loops inside their phase margin. Default: nothing."""
