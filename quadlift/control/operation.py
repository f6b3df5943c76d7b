"""The operation around the paper's flight: from the ground, through the route, and back down.

:class:`Operation` wraps the mission's payload controller (``GroundControl``) in a phase
machine that every runner drives the same way (``update(t, states) -> targets``; pure, no
I/O). Phases, in order (docs/OPERATION.md has each one's entry, exit and timeout):

``takeoff``  every vehicle climbs from its landing spot to its pickup point: above the
             payload's cable attachment along the formation's desired direction, the cable
             ``pickup_slack_m`` short of taut (the cables stay slack).
``pickup``   the pickup ramp: each vehicle rises at ``pickup_speed_m_s`` until its cable is
             taut (by geometry), then holds its place and adds a pull along its cable that
             grows at ``pickup_tension_rate_n_s``, until the payload is ``liftoff_height_m``
             off the ground: the tension rises at a set rate, whatever the payload weighs.
``climb``    the payload controller takes over, told what the vehicles carry (their commanded
             thrusts, through its take-over hook ``GroundControl.engage``); a minimum-jerk path
             takes the payload from where it lifted off to the route's start.
``route``    the mission's reference, on route time (t minus the route's start).
``transfer`` a minimum-jerk path from where the route ended to above the set-down point.
``goto``     (an operator's, ``go_to``) a minimum-jerk path from where the payload is to a
             point, then a hold there until the next order.
``return``   (an operator's return to launch, ``return_home``) level, to above where the payload
             lifted off; then the transfer down to the set-down height, and the set-down there.
``rejoin``   (``rejoin``, after a go-to or a return) back to where the operation was left: the
             route's point at the route time it was left at, arriving with the route's velocity
             and acceleration; then the route goes on (a climb left goes on to the route's start,
             a transfer left is planned again from where the payload is).
``setdown``  the payload descends at ``setdown_speed_m_s`` until it rests on the ground.
``slacken``  the vehicles, on their own position loops again, descend until every cable is
             slack by geometry (vehicle to attachment point shorter than the rest length).
``land``     each vehicle moves ``land_offset_m`` outward and descends to the ground.
``done``     every vehicle has landed: thrust 0 (through MAVLink the station then commands
             AUTO.LAND, and the vehicles disarm themselves).

In the phases without the payload controller (takeoff, pickup, slacken, land) each vehicle
flies a position loop of the station's own (PX4's outer loop, in the station): a PD with
feed-forward on the nominal mass and an integral on the vertical error that learns the
weight the nominal mass gets wrong (and, in the pickup, the load), held while landed.
"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from quadlift.control.loops import thrust_attitude
from quadlift.geometry import quat_to_matrix, static_tensions
from quadlift.reference import eased_start, quintic_path, quintic_state, reference_state
from quadlift.route import MIN_PHASE_S, leg_time

_OMEGA = 3.0  # rad/s, the vehicles' position loop (critically damped; softer wanders 0.2 m in the gusts)
_KI = 4.0  # 1/s^3: the vertical integral's rate (a PID is stable for ki < kp kd = 2 omega^3 = 54;
#   a vehicle whose nominal mass is half its true one sees every gain halved: 2 < 13.5)
APPROACH_M = 0.1  # m of slack left below which a pickup climb slows (to a tenth at taut)
TAKEOVER_WATCH_S = 10.0  # s after lift-off over which the take-over's excursion is measured
HOVER_DWELL_S = 1.0  # s the vehicles hover at their pickup points, weighed, before the pickup
UNLOAD_M = 0.005  # m the payload has risen from rest when its weight is taken as carried
SETDOWN_EASE_S = 1.0  # s over which the set-down descent reaches its speed
RISE_WINDOW_S = 0.02  # s over which the payload's acceleration at that moment is measured
LIFTOFF_WATCH_S = 3.0  # s after lift-off that still count toward its peak tension
FLOWN_PHASES = ("climb", "route", "transfer")  # the planned phases in which the payload flies a path
DETOUR_PHASES = ("goto", "return", "rejoin")  # an operator's (go_to, return_home, rejoin)
PAYLOAD_PHASES = FLOWN_PHASES + DETOUR_PHASES + ("setdown",)  # the payload controller flies these


@dataclass
class PhaseRecord:
    name: str
    start_s: float
    end_s: float | None = None
    # then "completed", "timed out", "aborted" (set_down_now) or "interrupted" (an operator's
    # go-to or return: the operation may rejoin it)
    outcome: str = "running"

    def as_dict(self) -> dict:
        return {"phase": self.name, "start_s": self.start_s, "end_s": self.end_s,
                "outcome": self.outcome}


class Operation:
    """The phase machine around ``inner`` (the payload controller, a ``GroundControl``), with
    the same protocol: what the runners read of a controller (gains, biases, ``tick``, the
    nominal masses) is the payload controller's. ``failed`` holds the one-line reason once a
    phase timed out; ``finished`` is true once every vehicle has landed."""

    def __init__(self, mission, inner):
        self.mission, self.inner = mission, inner
        self.op = mission.operation
        n = self.n = inner.n
        self.m_q = inner.m_q_hat  # the payload controller's array: re-based on the weighed ones at lift-off
        self.max_tilt = math.radians(mission.controller.max_tilt_deg)
        self.max_thrust = mission.vehicle.max_thrust_n
        self.yaw = float(mission.controller.yaw_rad)
        # the integral may carry whatever the thrust can: the weight the nominal mass gets
        # wrong and the vehicle's share of the payload (m/s^2 on the nominal mass)
        self._i_max = self.max_thrust / self.m_q - inner.g
        self.attach = np.asarray(inner.attach_body, float)
        self.rest = float(mission.cables.rest_length_m)
        self.dirs = np.asarray(mission.formation.desired_directions(), float)  # (N, 3)
        self.ground_z = float(mission.ground.altitude_m)
        self.gear = float(mission.vehicle.gear_height_m)
        self.rest_z = self.ground_z + 0.5 * float(mission.payload.size_m[2])  # payload centre at rest
        self.targets = np.zeros((n, 4))
        self._integral = np.zeros(n)
        self._pull = np.zeros(n)  # N along each cable: the pickup ramp (then the payload controller's)
        self._taut = np.zeros(n, bool)
        self._sp = np.zeros((n, 3))  # position set-points of the position phases
        self._sp_v = np.zeros((n, 3))
        self.phase = "takeoff"
        self.timeline = [PhaseRecord("takeoff", 0.0)]
        self.failed: str | None = None
        self.route_start_s: float | None = None  # when the route was first entered (its windows' zero)
        self._route_t0 = 0.0  # sim time of route time 0 (later than route_start_s after a rejoin)
        self._left: tuple[str, float] | None = None  # (phase, route time) an operator's detour left
        self._path = None  # (t0, duration, coefficients) of a quintic payload path
        self._descent = None  # (t0, z0) of the set-down descent
        self._start = None  # phase start positions
        self._landed = np.zeros(n, bool)
        self._dropped = np.zeros(n, bool)  # vehicles lost and released (drop_vehicle)
        self._setdown_xy = tuple(self.op.setdown_m)  # where the payload is set down
        self._planned_xy = self._setdown_xy  # the plan's (a return's detour sets it to the launch point)
        self._limits = (1.0, 0.5)  # m/s, m/s^2 of the last detour (its transfer home is timed by them)
        self.touchdown = {"payload_m_s": None, "vehicles_m_s": [None] * n}
        self._payload_down = False
        weight = mission.payload.mass_kg * mission.gravity_m_s2
        self.hover_tension_n = float(static_tensions(self.attach, self.dirs.T, np.eye(3), weight)[0].max())
        self.peak_liftoff_n = 0.0
        self.takeover_max_m = 0.0  # the payload's largest distance from its path after lift-off
        self._liftoff_s: float | None = None
        # true-over-nominal mass ratios measured in the pickup (``vehicle_ratio``, ``_carried_ratio``)
        self.vehicle_ratio = np.ones(n)
        self._weighed = self.m_q.copy()  # kg: the nominal masses until weighed
        self._nominal_payload_kg = float(inner.m_p_hat)
        self._rise: deque = deque(maxlen=64)  # (t, payload v_z) in the pickup
        self._dwell = None  # (start, vertical velocities then, thrust impulses since): the weighing
        self.payload_ratio: float | None = None
        inner.path = self.path_state  # the payload controller tracks the phase's path

    # ------------------------------------------------------------------ protocol
    @property
    def finished(self) -> bool:
        return self.phase == "done"

    @property
    def route_zero_s(self) -> float:
        """Sim time at route time 0: the route's start, or later after a detour rejoined it."""
        return self._route_t0

    @property
    def flying_payload(self) -> bool:
        """Is the payload controller in charge (its error is the payload's from its path)?"""
        return self.phase in PAYLOAD_PHASES

    def engage(self, thrust_n, quad_q) -> None:
        """The start is on the ground: the payload controller is engaged at lift-off instead."""

    def accelerations(self, p_p, quad_p):
        return self.inner.accelerations(p_p, quad_p) if self.flying_payload else np.zeros((self.n + 1, 3))

    def drop_vehicle(self, i: int) -> bool:
        """Vehicle i was lost and its cable released: the payload controller flies on without it
        and the later phases wait for it no more."""
        if not self.inner.drop_vehicle(i):
            return False
        self._dropped[i] = True
        return True

    def set_down_now(self, t: float, p_p, v_p) -> bool:
        """A vehicle was lost and the others cannot fly the route without it, or an operator asked
        for a landing (the payload vehicle's Land, docs/QGC.md): set the payload down below where
        it is now (a transfer from its state to above that point, then the
        set-down, slackening and landing as planned; the interrupted phase's outcome says
        ``aborted``). False outside the phases the payload controller flies."""
        if self.phase == "setdown":
            return True
        if self.phase not in FLOWN_PHASES + DETOUR_PHASES:
            return False
        self._setdown_xy = (float(p_p[0]), float(p_p[1]))
        self._left = None
        self._enter(t, "transfer")
        self.timeline[-2].outcome = "aborted"
        self._transfer(t, p_p, v_p, np.zeros(3), self.op.transfer_s)
        return True

    def go_to(self, t: float, p_p, v_p, goal, speed: float, accel: float) -> bool:
        """An operator's go-to (the payload vehicle's DO_REPOSITION, docs/QGC.md): the payload
        flies from its state to rest at ``goal`` (m), on the quintic law within ``speed`` (m/s)
        and ``accel`` (m/s^2), and holds there until the next order (another go-to, ``rejoin``,
        ``return_home``, ``set_down_now``). False outside the phases the payload flies a path in."""
        return self._detour(t, "goto", p_p, v_p, np.asarray(goal, float), speed, accel)

    def return_home(self, t: float, p_p, v_p, speed: float, accel: float) -> bool:
        """An operator's return to launch: level at the payload's height to above where it lifted
        off, then down to the set-down height and the set-down there, the legs within ``speed``
        and ``accel``. False outside the phases the payload flies a path in."""
        home = self._payload_rest()
        goal = np.array([home[0], home[1], float(p_p[2])])
        if not self._detour(t, "return", p_p, v_p, goal, speed, accel):
            return False
        self._setdown_xy = (float(home[0]), float(home[1]))
        return True

    def rejoin(self, t: float, p_p, v_p, speed: float, accel: float) -> bool:
        """Back from a go-to or a return (which is then given up) to the operation it left (see the
        ``rejoin`` phase), the leg within ``speed`` and ``accel``. False in any other phase."""
        if self.phase not in ("goto", "return") or self._left is None:
            return False
        left, tau = self._left
        self._setdown_xy = self._planned_xy
        if left == "transfer":
            self._left = None
            self._enter(t, "transfer")
            self._transfer(t, p_p, v_p, np.zeros(3), None)
            return True
        goal, v_goal, a_goal = reference_state(self.mission.reference, tau)
        dur = self._leg(p_p, goal, speed, accel)
        self._enter(t, "rejoin")
        self._path = (t, dur, quintic_path(np.asarray(p_p, float), np.asarray(v_p, float), np.zeros(3),
                                           goal, dur, v_goal, a_goal))
        return True

    def _detour(self, t: float, name: str, p_p, v_p, goal, speed: float, accel: float) -> bool:
        if self.phase not in FLOWN_PHASES + DETOUR_PHASES:
            return False
        if self.phase in FLOWN_PHASES:  # where to rejoin: a route at the route time it is left at
            self._left = (self.phase, t - self._route_t0 if self.phase == "route" else 0.0)
        self._setdown_xy = self._planned_xy
        self._limits = (speed, accel)
        dur = self._leg(p_p, goal, speed, accel)
        self._enter(t, name)
        self.timeline[-2].outcome = "interrupted"
        self._path = (t, dur, quintic_path(np.asarray(p_p, float), np.asarray(v_p, float), np.zeros(3),
                                           goal, dur))
        return True

    def _leg(self, p0, p1, speed: float, accel: float) -> float:
        """The quintic law's time (quadlift.route) from p0 to p1 within speed and accel."""
        distance = float(np.linalg.norm(np.asarray(p1) - np.asarray(p0)))
        return max(leg_time(distance, speed, accel), MIN_PHASE_S)

    def _transfer(self, t: float, p, v, a, duration: float | None) -> None:
        """The transfer's path: from (p, v, a) to rest above the set-down point, over ``duration``
        (None: the last detour's speed and acceleration limits' time)."""
        goal = np.array([*self._setdown_xy, self.rest_z + self.op.setdown_height_m])
        if duration is None:
            duration = self._leg(p, goal, *self._limits)
        self._path = (t, duration, quintic_path(np.asarray(p, float), np.asarray(v, float),
                                                np.asarray(a, float), goal, duration))

    def __getattr__(self, name):  # tick, gains, biases, masses, link_delay...: the payload controller's
        if name in ("inner", "__setstate__"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    # ------------------------------------------------------------------ the tick
    def update(self, t, p_p, v_p, q_p, quad_p, quad_v, dt: float | None = None) -> np.ndarray:
        dt = self.inner.dt if dt is None else dt
        if self._start is None:
            self._begin_positions(quad_p)
        self._watch_touchdowns(p_p, v_p, quad_p, quad_v)
        self._advance(t, p_p, v_p, q_p, quad_p, quad_v, dt)
        ph = self.phase
        if ph == "climb" and t - self._liftoff_s <= TAKEOVER_WATCH_S:  # how bumpless the take-over is
            off = float(np.linalg.norm(np.asarray(p_p) - self.path_state(t)[0]))
            self.takeover_max_m = max(self.takeover_max_m, off)
        if ph in PAYLOAD_PHASES:
            out = self.inner.update(t, p_p, v_p, q_p, quad_p, quad_v, dt=dt)
            self.targets[:] = out
            return self.targets
        if ph == "done":
            self.targets[:] = 0.0
            self.targets[:, 2] = self.yaw
            return self.targets
        self._move_setpoints(ph, dt, quad_p)
        if ph == "pickup":
            self._ramp(quad_p, p_p, q_p, dt)
        self._position_loop(quad_p, quad_v, dt, integrate=~self._landed | (ph in ("takeoff", "pickup")))
        self.inner.tick.ref[:] = p_p
        self.inner.tick.error[:] = 0.0
        return self.targets

    # ------------------------------------------------------------------ phases
    def _enter(self, t: float, name: str) -> None:
        rec = self.timeline[-1]
        rec.end_s, rec.outcome = t, "completed"
        self.phase = name
        self.timeline.append(PhaseRecord(name, t))
        if name == "done":
            self.timeline[-1].end_s, self.timeline[-1].outcome = t, "completed"

    def _fail(self, t: float, why: str) -> None:
        self.failed = f"{self.phase}: {why} (t = {t:.2f} s)"
        rec = self.timeline[-1]
        rec.end_s, rec.outcome = t, "timed out"

    def _begin_positions(self, quad_p) -> None:
        self._start = np.array(quad_p, float)
        self._sp[:] = quad_p
        self._sp_v[:] = 0.0

    def _pickup_points(self, p_p) -> np.ndarray:
        """Above each attachment point, along the desired direction, ``pickup_slack_m`` short of taut."""
        anchor = p_p + self.attach  # the payload rests level
        return anchor + self.dirs * (self.rest - self.op.pickup_slack_m)

    def _advance(self, t, p_p, v_p, q_p, quad_p, quad_v, dt: float) -> None:
        """Phase exits: conditions on what the station measures, and every phase's timeout."""
        if self.failed is not None or self.phase == "done":
            return
        op = self.op
        ph = self.phase
        since = t - self.timeline[-1].start_s
        if ph not in FLOWN_PHASES + DETOUR_PHASES and since > op.phase_timeout_s:  # (timed phases end)
            self._fail(t, f"not done after {op.phase_timeout_s:g} s")
            return
        if ph == "takeoff":
            goal = self._pickup_points(p_p)
            # arrived (within 0.15 m, slower than 0.1 m/s), the vehicles are weighed over the next
            # HOVER_DWELL_S on their slack cables: the mean of each one's vertical thrust is its
            # weight plus its mass times its mean acceleration, which is exactly the change of
            # its vertical velocity over the dwell, m (g + dv/T): exact however it moves (its
            # integral is still learning what the nominal mass gets wrong; the gusts push it)
            if self._dwell is None and (np.linalg.norm(quad_p - goal, axis=1).max() < 0.15
                                        and np.linalg.norm(quad_v, axis=1).max() < 0.1):
                self._dwell = (t, quad_v[:, 2].copy(), np.zeros(self.n))
            if self._dwell is not None:
                t0, v0, impulse = self._dwell
                impulse += self._lift() * dt  # (from t0's: the rotors realise a command a tick or two late)
                span = t - t0
                if span >= HOVER_DWELL_S:
                    weight = impulse / span - self.m_q * (quad_v[:, 2] - v0) / span
                    self.vehicle_ratio = np.clip(weight / (self.m_q * self.inner.g), 0.1, 10.0)
                    self._weighed = self.vehicle_ratio * self.m_q  # kg (m_q is re-based at lift-off)
                    self._enter(t, "pickup")
        elif ph == "pickup":
            self._rise.append((t, float(v_p[2])))
            if self.payload_ratio is None and p_p[2] > self.rest_z + UNLOAD_M:
                self.payload_ratio = self._carried_ratio()
            if p_p[2] > self.rest_z + op.liftoff_height_m:
                self._enter(t, "climb")
                self._liftoff_s = t
                self.inner.engage_masses(self.payload_ratio, self.vehicle_ratio)
                # from the payload's state as it lifts off (it is already rising: the ramp's
                # tension passes its weight), so the take-over sees no step in velocity
                start = np.asarray(reference_state(self.mission.reference, 0.0)[0])
                self._path = (t, op.climb_s, quintic_path(p_p, v_p, np.zeros(3), start, op.climb_s))
        elif ph == "climb":
            if since >= op.climb_s:
                self._enter_route(t, 0.0)
        elif ph == "route":
            if t - self._route_t0 >= op.route_s:
                self._enter(t, "transfer")
                self._transfer(t, *reference_state(self.mission.reference, op.route_s), op.transfer_s)
        elif ph == "return":
            if since >= self._path[1]:
                self._enter(t, "transfer")
                self._transfer(t, *quintic_state(self._path[2], self._path[1], self._path[1]), None)
        elif ph == "rejoin":
            if since >= self._path[1]:
                self._enter_route(t, self._left[1])
                self._left = None
        elif ph == "transfer":
            if since >= self._path[1]:
                self._enter(t, "setdown")
                _, dur, coeffs = self._path
                self._descent = (t, float(quintic_state(coeffs, dur, dur)[0][2]))
        elif ph == "setdown":
            if self._payload_down and abs(v_p[2]) < 0.05:
                self._enter(t, "slacken")
                self._sp[:] = quad_p
                self._sp_v[:] = 0.0
                # the payload rests: each vehicle carries its own weight, weighed before the pickup
                self._integral[:] = self.inner.g * (self._weighed / self.m_q - 1.0)
                self._pull[:] = 0.0
        elif ph == "slacken":
            if (self._cable_lengths(p_p, q_p, quad_p) < self.rest - 0.05)[~self._dropped].all():
                self._enter(t, "land")
                self._start = np.array(quad_p, float)
        elif ph == "land":
            if (self._landed | self._dropped).all():
                self._enter(t, "done")

    def _enter_route(self, t: float, tau: float) -> None:
        """The route from its time ``tau`` on (0: its start; a rejoin's: where it was left)."""
        self._enter(t, "route")
        self._route_t0 = t - tau
        if self.route_start_s is None:
            self.route_start_s = t

    def path_state(self, t: float):
        """(p, v, a) of the payload's path in the current phase."""
        ph = self.phase
        if ph == "route":
            return reference_state(self.mission.reference, t - self._route_t0)
        if ph in ("climb", "transfer") + DETOUR_PHASES:
            t0, dur, coeffs = self._path
            return quintic_state(coeffs, dur, t - t0)
        if ph == "setdown":
            t0, z0 = self._descent
            x, y = self._setdown_xy
            # from rest: a speed step makes the payload lag, then overshoot the speed as it
            # catches up (0.41 m/s at touchdown for 0.3 m/s asked)
            sp = self.op.setdown_speed_m_s
            fallen, speed, accel = (sp * x for x in eased_start(t - t0, SETDOWN_EASE_S))
            z = z0 - fallen
            if z <= self.rest_z - 0.05:  # aims a little below rest: presses down
                return np.array([x, y, self.rest_z - 0.05]), np.zeros(3), np.zeros(3)
            return np.array([x, y, z]), np.array([0.0, 0.0, -speed]), np.array([0.0, 0.0, -accel])
        return np.zeros(3), np.zeros(3), np.zeros(3)

    # ------------------------------------------------------------------ the vehicles' own loops
    def _move_setpoints(self, ph: str, dt: float, quad_p) -> None:
        op = self.op
        if ph == "takeoff":
            self._toward(self._pickup_points(self._payload_rest()), op.takeoff_speed_m_s, dt)
        elif ph == "slacken":
            self._sp_v[:] = (0.0, 0.0, -op.slacken_speed_m_s)
            self._sp += self._sp_v * dt
        elif ph == "land":
            out = self._start - np.array([*self._setdown_xy, 0.0])
            out[:, 2] = 0.0
            out /= np.maximum(np.linalg.norm(out, axis=1), 1e-9)[:, None]
            goal = self._start + out * op.land_offset_m
            if np.linalg.norm(self._sp[:, :2] - goal[:, :2], axis=1).max() > 0.05:
                goal[:, 2] = self._start[:, 2]  # out first, then down
                self._toward(goal, op.land_speed_m_s, dt)
            else:
                goal[:, 2] = self.ground_z + self.gear - 0.3  # below the ground: presses down
                self._toward(goal, op.land_speed_m_s, dt)

    def _ramp(self, quad_p, p_p, q_p, dt: float) -> None:
        """The pickup: a slack cable's vehicle climbs; a taut one's holds and pulls harder."""
        length = self._cable_lengths(p_p, q_p, quad_p)
        self._taut |= length >= self.rest
        climbing = ~self._taut
        # the last APPROACH_M of slack at a crawl: a stiff cable snapping taut under a vehicle
        # climbing at v pulls v sqrt(k m) (63 N at 0.1 m/s on the paper's cable), 1.8x the hover
        # tension, where the ramp wants none
        speed = self.op.pickup_speed_m_s * np.clip((self.rest - length) / APPROACH_M, 0.1, 1.0)
        self._sp_v[:] = 0.0
        self._sp_v[climbing, 2] = speed[climbing]
        self._sp += self._sp_v * dt
        self._pull += np.where(self._taut, self.op.pickup_tension_rate_n_s * dt, 0.0)

    def _payload_rest(self) -> np.ndarray:
        x, y = self.mission.initial.payload_position_m[:2]
        return np.array([x, y, self.rest_z])

    def _toward(self, goal, speed: float, dt: float) -> None:
        """Move each set-point toward ``goal`` at most ``speed`` m/s."""
        d = goal - self._sp
        dist = np.linalg.norm(d, axis=1)
        step = np.minimum(dist, speed * dt)
        unit = d / np.maximum(dist, 1e-9)[:, None]
        self._sp += unit * step[:, None]
        self._sp_v[:] = unit * np.where(dist > speed * dt, speed, 0.0)[:, None]

    def _position_loop(self, quad_p, quad_v, dt: float, integrate) -> None:
        """PD with nominal-mass feed-forward, integral on z (held for a landed vehicle)."""
        w = _OMEGA
        e = self._sp - quad_p
        ev = self._sp_v - quad_v
        self._integral += np.where(integrate, _KI * e[:, 2] * dt, 0.0)
        np.clip(self._integral, -self.inner.g, self._i_max, out=self._integral)
        acc = w * w * e + 2.0 * w * ev
        acc[:, 2] += self.inner.g + self._integral
        for i in range(self.n):
            u = self.m_q[i] * acc[i] + self._pull[i] * self.dirs[i]
            roll, pitch, thrust, _ = thrust_attitude(u[0], u[1], max(u[2], 0.0), self.yaw,
                                                     self.max_tilt)
            self.targets[i] = (roll, pitch, self.yaw, min(thrust, self.max_thrust))

    def _lift(self) -> np.ndarray:
        """(N,) the vertical part of each vehicle's last commanded thrust (N)."""
        roll, pitch, _, thrust = self.targets.T
        return thrust * np.cos(roll) * np.cos(pitch)

    def _carried_ratio(self) -> float:
        """The payload's true-over-nominal mass as it leaves the ground: the vertical thrust
        the vehicles were last commanded beyond their own weights (``vehicle_ratio``) carries
        its weight and its acceleration, m (g + a) (the ramp has passed the weight by the time
        the payload has risen ``UNLOAD_M``: 3-5 % of it on the paper's payload, which the loop
        would otherwise start with as a 0.3 m/s^2 climb), a from its vertical velocity over
        the last ``RISE_WINDOW_S``."""
        carried = float(np.sum(self._lift() - self.vehicle_ratio * self.m_q * self.inner.g))
        t1, v1 = self._rise[-1]
        t0, v0 = next(((tk, vk) for tk, vk in reversed(self._rise) if t1 - tk >= RISE_WINDOW_S),
                      self._rise[0])
        accel = (v1 - v0) / (t1 - t0) if t1 > t0 else 0.0
        return min(max(carried / (self.inner.m_p_hat * (self.inner.g + accel)), 0.1), 10.0)

    def _cable_lengths(self, p_p, q_p, quad_p) -> np.ndarray:
        r = quat_to_matrix(np.asarray(q_p, float))
        return np.linalg.norm(quad_p - (p_p + self.attach @ r.T), axis=1)

    def _watch_touchdowns(self, p_p, v_p, quad_p, quad_v) -> None:
        """First contact of the payload (set-down) and of each vehicle (landing): its speed."""
        if self.phase == "setdown" and not self._payload_down and p_p[2] <= self.rest_z + 0.01:
            self._payload_down = True
            self.touchdown["payload_m_s"] = float(np.linalg.norm(v_p))
        if self.phase == "land":
            low = quad_p[:, 2] <= self.ground_z + self.gear + 0.02
            for i in np.flatnonzero(low & ~self._landed):
                self.touchdown["vehicles_m_s"][i] = float(np.linalg.norm(quad_v[i]))
            slow = np.linalg.norm(quad_v, axis=1) < 0.1
            self._landed |= low & slow

    def observe_tensions(self, t: float, tensions) -> None:
        """The cable tensions measured (the payload record's): the peak from the pickup until
        ``LIFTOFF_WATCH_S`` after lift-off is the lift-off's (for the summary, not the control)."""
        if self.phase == "pickup" or (self._liftoff_s is not None and t - self._liftoff_s <= LIFTOFF_WATCH_S):
            self.peak_liftoff_n = max(self.peak_liftoff_n, float(np.max(tensions)))

    def summary(self) -> dict:
        return {"phases": [r.as_dict() for r in self.timeline], "failed": self.failed,
                "route_start_s": self.route_start_s,
                "liftoff": {"peak_tension_n": self.peak_liftoff_n, "hover_tension_n": self.hover_tension_n,
                            "ratio": self.peak_liftoff_n / self.hover_tension_n,
                            "max_error_10s_m": self.takeover_max_m},
                "touchdown": self.touchdown,
                "weighed": {"vehicles_kg": self._weighed.tolist(),
                            "payload_kg": None if self.payload_ratio is None
                            else self.payload_ratio * self._nominal_payload_kg}}
