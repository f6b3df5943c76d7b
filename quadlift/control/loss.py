"""A vehicle that stops flying its setpoints, and whether the others can carry on without it.

Ours, beyond the paper. A vehicle is lost when its position leaves its formation slot (the
formation loop's error, ``GroundTick.formation_error``) by more than ``LOSS_DISTANCE_M`` for
``LOSS_HOLD_S``: flying its setpoints, a vehicle stays within 0.03 m (+50 %) to 0.09 m
(-50 %) of its slot under the paper's gusts; with a motor off it is 1.3 m away 0.5 s later
(missions/paper.toml and hexa.toml, in process), and its cable reaches the envelope's 60 deg
0.5 s after the failure. A vehicle is watched once it has been in its slot (the start-up's
are not), from ``safety.check_from_s`` on, and lost only while every other vehicle still
flying is in its slot: a formation thrown off as a whole (a gust, a fall) has lost no vehicle.

The others carry on when the remaining cables, at their desired directions, hold the
payload still: force and moment balanced within ``geometry.BALANCE_TOL`` of its weight by
tensions that are non-negative and within the cables' bound, the balance ``quadlift check``
asks of a mission's start. Pure: no I/O.
"""

from dataclasses import dataclass

import numpy as np

from quadlift.geometry import BALANCE_TOL, static_tensions

LOSS_DISTANCE_M = 0.5
LOSS_HOLD_S = 0.05
#: a ground station judges only the vehicles it has heard within this long (sim s): an older
#: state is its own extrapolation, whose drift is no sign of the vehicle's (the station's stale
#: check holds the fleet after stale_s of silence)
HEARD_WITHIN_S = 0.2


class LossWatch:
    """``update(t, formation_error, heard) -> [indices newly lost]``; ``lost`` holds every one so
    far. ``heard`` (optional, one bool per vehicle): only those are judged.
    Called every ground tick of both runners: plain Python over the few vehicles (numpy's
    per-call cost was 7 us a tick, a sixth of the in-process loop)."""

    _FAR2 = LOSS_DISTANCE_M * LOSS_DISTANCE_M

    def __init__(self, n: int, check_from_s: float):
        self.check_from_s = float(check_from_s)
        self.lost: list[int] = []
        self._since: list[float | None] = [None] * n  # when each vehicle left its slot (None: in it)
        self._was_in = [False] * n  # has it been in its slot since the watch began?
        self.standing_down = False  # (stand_down)

    def rearm(self) -> None:
        """Watch each vehicle again only once it is back in its slot: after the station held the
        fleet (an outage) or asked vehicles back into OFFBOARD, they return from where Hold left
        them, and one still on its way is not lost (measured: vehicle 3 called lost 1 s after a
        frozen simulator resumed)."""
        self._was_in = [False] * len(self._was_in)
        self._since = [None] * len(self._since)

    def stand_down(self) -> None:
        """Judge no vehicle from now on: the payload is being set down on cables that cannot
        hold it still, which pull every vehicle left off its slot, and releasing them would drop
        it (measured, a loaded CI run: after a first loss, the three others were released one
        after another within 1.1 s, down to no cable at all)."""
        self.standing_down = True

    def update(self, t: float, formation_error: np.ndarray, heard=None) -> list[int]:
        if t < self.check_from_s or self.standing_down:
            return []
        out = []
        for i, (x, y, z) in enumerate(formation_error.tolist()):
            if heard is not None and not heard[i]:
                continue
            if x * x + y * y + z * z <= self._FAR2:
                self._was_in[i], self._since[i] = True, None
            else:
                if self._since[i] is None:
                    self._since[i] = t
                if i not in self.lost:
                    out.append(i)
        if len(out) != 1:  # none, or the formation as a whole
            return []
        i = out[0]
        if not self._was_in[i] or t - self._since[i] < LOSS_HOLD_S:
            return []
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
