"""A vehicle that stops flying its setpoints, and whether the others can carry on without it.

Ours, beyond the paper. A vehicle is lost on its own evidence: the attitude it flies against
the one it was sent (``tilt_errors``: the angle between its thrust axis and the commanded one,
the target in force when its attitude was sampled). A vehicle flying its setpoints tracks
its thrust axis within a few degrees; one with a motor off tumbles alone: past 60 deg 0.14 s
after the failure and for 0.19 s on end, while the five others stayed within 12 deg
(missions/hexa.toml, in process). When the formation is thrown about (a drop to a sixth of the
payload under gusts of 0.8 of its weight) several vehicles miss their targets by 60 deg and more
at once; one with a motor degraded to half its thrust flies on 20-42 deg off its target (the
mission completes). So a vehicle is lost once its tilt error has been beyond ``LOSS_TILT_RAD`` for
``LOSS_TILT_HOLD_S`` while no other is beyond ``ASIDE_TILT_RAD``, or beyond ``OFF_SLOT_TILT_RAD``
while it alone is more than ``LOSS_DISTANCE_M`` from its formation slot for ``LOSS_HOLD_S``:
the slot alone is no evidence (a formation loosened by a delayed link, or by a drop, moved a
flying vehicle 0.5 m off its slot, and the watch used to end the flight for it; issue 28). A
vehicle is watched from ``safety.check_from_s`` on (sim time); for the slot test, once it has
been in its slot and only while every other vehicle is in its own (a formation thrown off as a
whole has lost no vehicle).

The others carry on when the remaining cables, at their desired directions, hold the
payload still: force and moment balanced within ``geometry.BALANCE_TOL`` of its weight by
tensions that are non-negative and within the cables' bound, the balance ``quadlift check``
asks of a mission's start. Pure: no I/O.
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from quadlift.geometry import BALANCE_TOL, static_tensions

LOSS_TILT_RAD = math.radians(60.0)
LOSS_TILT_HOLD_S = 0.05
ASIDE_TILT_RAD = math.radians(30.0)  # another vehicle this far off its target: the formation is thrown about
OFF_SLOT_TILT_RAD = math.radians(45.0)  # this far off its target and off its slot: lost
LOSS_DISTANCE_M = 0.5
LOSS_HOLD_S = 0.05
#: a ground station judges only the vehicles it has heard within this long (sim s): an older
#: state is its own extrapolation, whose drift is no sign of the vehicle's (the station's stale
#: check holds the fleet after stale_s of silence)
HEARD_WITHIN_S = 0.2


@njit(cache=True)
def tilt_errors(quats, targets, out):
    """``out[i]``: the angle (rad) between vehicle i's thrust axis (body z of its (w, x, y, z)
    attitude ``quats[i]``) and the one its target (roll, pitch, yaw, thrust) ``targets[i]`` asks."""
    for i in range(quats.shape[0]):
        w, x, y, z = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        n = w * w + x * x + y * y + z * z
        bx, by, bz = 2.0 * (x * z + w * y) / n, 2.0 * (y * z - w * x) / n, 1.0 - 2.0 * (x * x + y * y) / n
        cr, sr = math.cos(targets[i, 0]), math.sin(targets[i, 0])
        cp, sp = math.cos(targets[i, 1]), math.sin(targets[i, 1])
        cy, sy = math.cos(targets[i, 2]), math.sin(targets[i, 2])
        c = bx * (cy * sp * cr + sy * sr) + by * (sy * sp * cr - cy * sr) + bz * cp * cr
        out[i] = math.acos(min(max(c, -1.0), 1.0))


class TargetHistory:
    """The attitude targets a ground station sent, by the sim time each acts from, so that a
    vehicle's attitude sampled at time t is judged against the target it was flying then (over a
    delayed link, not the one just computed)."""

    def __init__(self, n: int, size: int = 64):
        self._t = np.full(size, -np.inf)
        self._targets = np.zeros((size, n, 4))
        self._k = 0
        self._out = np.zeros((n, 4))

    def add(self, t_act: float, targets: np.ndarray) -> None:
        j = self._k % self._t.size
        self._t[j], self._targets[j] = t_act, targets
        self._k += 1

    def in_force(self, times) -> np.ndarray:
        """(N, 4): for each vehicle the newest target acting at or before its ``times[i]`` (the
        oldest kept, if none)."""
        for i, tq in enumerate(times):
            ok = self._t <= tq
            j = int(np.argmax(np.where(ok, self._t, -np.inf))) if ok.any() else int(np.argmin(self._t))
            self._out[i] = self._targets[j, i]
        return self._out


class LossWatch:
    """``update(t, formation_error, tilt_error, heard) -> [indices newly lost]``; ``lost`` holds
    every one so far. ``heard`` (optional, one bool per vehicle): only those are judged.
    Called every ground tick of both runners: plain Python over the few vehicles (numpy's
    per-call cost was 7 us a tick, a sixth of the in-process loop)."""

    _FAR2 = LOSS_DISTANCE_M * LOSS_DISTANCE_M

    def __init__(self, n: int, check_from_s: float):
        self.check_from_s = float(check_from_s)
        self.lost: list[int] = []
        self._since: list[float | None] = [None] * n  # since when each vehicle is off its slot and tilted
        self._tumbling: list[float | None] = [None] * n  # since when it is beyond LOSS_TILT_RAD
        self._was_in = [False] * n  # has it been in its slot since the watch began?
        self.standing_down = False  # (stand_down)

    def rearm(self) -> None:
        """Watch each vehicle again only once it is back in its slot: after the station held the
        fleet (an outage) or asked vehicles back into OFFBOARD, they return from where Hold left
        them, and one still on its way is not lost (measured: vehicle 3 called lost 1 s after a
        frozen simulator resumed)."""
        n = len(self._was_in)
        self._was_in, self._since, self._tumbling = [False] * n, [None] * n, [None] * n

    def stand_down(self) -> None:
        """Judge no vehicle from now on: the payload is being set down on cables that cannot
        hold it still, which pull every vehicle left off its slot, and releasing them would drop
        it (measured, a loaded CI run: after a first loss, the three others were released one
        after another within 1.1 s, down to no cable at all)."""
        self.standing_down = True

    def update(self, t: float, formation_error: np.ndarray, tilt_error: np.ndarray, heard=None) -> list[int]:
        if t < self.check_from_s or self.standing_down:
            return []
        tilts = tilt_error.tolist()
        off = []  # judged vehicles off their slots
        for i, (x, y, z) in enumerate(formation_error.tolist()):
            if heard is not None and not heard[i]:
                continue
            tilt, since = tilts[i], self._tumbling[i]
            self._tumbling[i] = (t if since is None else since) if tilt > LOSS_TILT_RAD else None
            if x * x + y * y + z * z <= self._FAR2:
                self._was_in[i], self._since[i] = True, None
            else:
                off.append(i)
                since = self._since[i]
                self._since[i] = (t if since is None else since) if tilt > OFF_SLOT_TILT_RAD else None
        tilted = [i for i, tilt in enumerate(tilts) if tilt > ASIDE_TILT_RAD and i not in self.lost
                  and (heard is None or heard[i])]
        for i, since in enumerate(self._tumbling):
            if since is not None and t - since >= LOSS_TILT_HOLD_S and i not in self.lost and tilted == [i]:
                return self._lose(i)  # (others tilted too: the formation thrown about, no vehicle's failure)
        if len(off) == 1:  # (more than one: the formation thrown off as a whole)
            i, since = off[0], self._since[off[0]]
            if since is not None and t - since >= LOSS_HOLD_S and self._was_in[i] and i not in self.lost:
                return self._lose(i)
        return []

    def _lose(self, i: int) -> list[int]:
        self.lost.append(i)
        return [i]


def carry_on_without(mission, lost) -> tuple[bool, str]:
    """Can the cables of the vehicles not in ``lost`` hold the payload still? (yes/no, why)"""
    keep = [i for i in range(mission.vehicle_count) if i not in set(lost)]
    if len(keep) < 3:
        return False, f"{len(keep)} cable(s) left; at least 3 are needed"
    dirs = np.asarray(mission.formation.desired_directions(), float)[keep].T
    attach = np.asarray(mission.payload.attachments_m, float)[keep]
    weight = mission.payload.mass_kg * mission.nominal.factor("payload") * mission.gravity_m_s2
    t, resid = static_tensions(attach, dirs, np.eye(3), weight)
    if resid > BALANCE_TOL * weight or (t < 0.0).any():
        return False, (f"the {len(keep)} cables left cannot hold the payload still (balance missed "
                       f"by {resid:.3g} N of its {weight:.3g} N weight)")
    if t.max() > mission.cables.tension_max_n:
        return False, (f"the {len(keep)} cables left would need {t.max():.0f} N, above the "
                       f"{mission.cables.tension_max_n:g} N bound")
    return True, f"the {len(keep)} cables left hold the payload ({t.min():.0f}-{t.max():.0f} N at hover)"


@dataclass
class Response:
    """What a runner does about a lost vehicle (``respond``)."""

    released: bool  # let its cable go (and the vehicle fall): the others fly on or set the payload down
    carry_on: bool  # the others can fly the mission on without it
    what: str  # "vehicle i stopped flying its setpoints at t = ... s"
    why: str  # carry_on_without's reason
    reason: str | None  # why the flight is a loss (None: it is not)

    @property
    def event(self) -> dict:
        """summary.json's ``lost_vehicles`` row (``t_s`` and ``vehicle`` added by the runner)."""
        return {"released": self.released, "why": self.why}


def respond(mission, watch: LossWatch, i: int, t: float, ctrl, op, p_p, v_p) -> Response:
    """Vehicle i was lost at t (``watch.lost``: every one so far): the others fly on without it
    when they can carry the payload; otherwise, in an [operation] over a ground, they set it
    down where it is (``Operation.set_down_now``) and the watch stands down; otherwise the
    flight ends. ``ctrl`` drops the vehicle's cable (``GroundControl.drop_vehicle``) whenever it
    is released. The same for every runner; what releasing means (a plant's cut, a gripper
    command) is the runner's."""
    ok, why = carry_on_without(mission, watch.lost)
    down = not ok and mission.ground.enabled and op is not None and op.set_down_now(t, p_p, v_p)
    if not ok:
        watch.stand_down()
    released = (ok or down) and ctrl.drop_vehicle(i)
    what = f"vehicle {i + 1} stopped flying its setpoints at t = {t:.2f} s"
    reason = None if ok else f"{what}; {why}" + ("; the payload set down where it was" if released else "")
    return Response(released, ok, what, why, reason)
