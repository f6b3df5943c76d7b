"""The in-process closed loop: plant + onboard firmware + ground controller, no sockets.

Fast and deterministic, for Table 1 and Monte Carlo. The ground controller is the
same object the MAVLink ground station drives; here it reads the plant state directly.
"""

import math
import time

import numpy as np

from quadlift.control.clock import EASE_S, MissionClock, take_over, take_over_summary
from quadlift.control.loss import LossWatch, respond, tilt_errors
from quadlift.control.registry import make_controller, onboard_kind
from quadlift.envelope import Envelope
from quadlift.flightlog import FlightLog
from quadlift.metrics import summarize
from quadlift.mission import LINK_FAULTS
from quadlift.progress import show as show_progress
from quadlift.sim.faults import DEFAULT_MOTOR_EFF, INJECTION, FaultSchedule, motor_scale
from quadlift.sim.fleet import Onboard
from quadlift.sim.layout import POS, QUAT, ROTORS, VEL, quad_offset
from quadlift.sim.model import PlantModel
from quadlift.sim.simulator import Plant
from quadlift.sim.state import initial_state
from quadlift.sim.wind import gusts_for


class InProcessError(ValueError):
    """A mission the in-process runner cannot fly as written (one line)."""

    @classmethod
    def check(cls, mission) -> None:
        for j, f in enumerate(mission.faults):
            if f.kind in LINK_FAULTS:
                raise cls(f"{mission.source}: faults[{j}].kind: {f.kind} is a fault of a vehicle's "
                          f"MAVLink telemetry or link, which the in-process run does not have: fly it "
                          f"with quadlift fly")


def run_mission(mission, kind: str | None = None, log_hz: float = 50.0, progress: bool = False,
                on_row=None):
    """Fly the mission in process; returns (summary dict, FlightLog).

    ``on_row(row, phase)``, if given, is called with every full log row (``FlightLog.row``) and
    the operation's phase (None without one): a live view's feed.

    The mission's [safety] envelope is checked every tick as the ground station checks it: the
    first breach makes the status ``diverged`` with the station's one-line reason. Unlike the
    station, which holds a real fleet there, the in-process flight flies on to the end (nothing
    is at stake, and Table 1 compares whole flights: the paper's SM and FL rows are far off), and so
    it does after a vehicle is lost that the others cannot fly on without (the station holds its
    fleet there): the status stays the first failure."""
    kind = kind or mission.controller.kind
    InProcessError.check(mission)
    model = PlantModel.from_mission(mission)
    x0, w0, _ = initial_state(mission, model)
    plant = Plant(model, x0, mission.rates.physics_dt_s, gusts=gusts_for(mission), wcmd=w0)
    ctrl = make_controller(mission, kind)
    thrust0 = 4.0 * model.quads[:, 5] * w0[:, 0] ** 2
    onboard = Onboard(mission, onboard_kind(kind), x0, thrust0)
    n = mission.vehicle_count
    ctrl.engage(thrust0, np.array([x0[quad_offset(i) + QUAT:quad_offset(i) + QUAT + 4] for i in range(n)]))
    steps = mission.rates.ground_steps
    n_ticks = int(round(mission.duration_s * mission.rates.ground_hz))
    log = FlightLog(mission, n_ticks, mission.rates.ground_hz, log_hz)
    qo = np.array([quad_offset(i) for i in range(n)])
    pos_idx, vel_idx = qo[:, None] + POS + np.arange(3), qo[:, None] + VEL + np.arange(3)
    rotor_idx = qo[:, None] + ROTORS + np.arange(4)
    quat_idx = qo[:, None] + QUAT + np.arange(4)
    x = plant.x
    p_p, v_p, q_p = x[POS:POS + 3], x[VEL:VEL + 3], x[QUAT:QUAT + 4]  # views: the plant steps x in place
    finite = True
    transient_s = min(w.t0_s for w in mission.windows) if mission.windows else 0.0
    slack_mark = None
    limited_ticks = 0
    envelope = Envelope(mission, ctrl.attach_body)
    op = ctrl if mission.operation.enabled else None  # the phase machine (control.operation)
    if on_row is not None:
        log.on_row = lambda r: on_row(log.row(r), op.phase if op is not None else None)
    reason = None
    ground = mission.ground.enabled  # (without one, the envelope's altitude floor says a fall)
    crashes = []
    schedule, faults = FaultSchedule(mission.faults), []
    losses = LossWatch(n, mission.safety.check_time(mission) or 0.0)  # (control.loss)
    tilt_err = np.zeros(n)
    lost_events, dropped = [], []  # (dropped: the vehicles released, left to fall)
    lost_reason = None
    clock = MissionClock(EASE_S)  # the mission's time: eased in from rest if the start joins the route there
    joined = None if op is not None else take_over(clock, ctrl.path_at, p_p, 0.0)
    wall0 = time.perf_counter()
    for tick in range(n_ticks):
        t = plant.t
        quad_p = x[pos_idx]
        quad_v = x[vel_idx]
        t_m, rate, rate_dot = clock.at(t)
        if op is None:
            ctrl.clock_rate(rate, rate_dot)
            log.ref_shift = t - t_m
        targets = ctrl.update(t_m, p_p, v_p, q_p, quad_p, quad_v)
        tilt_errors(x[quat_idx], onboard.targets, tilt_err)  # (the targets flown since the last tick)
        watched = (losses.update(t, ctrl.tick.formation_error, tilt_err) if op is None or op.flying_payload
                   else [])
        for i in watched:  # a vehicle stopped flying its setpoints (control.loss)
            r = respond(mission, losses, i, t, ctrl, op, p_p, v_p)
            lost_events.append({"t_s": t, "vehicle": i + 1, **r.event})
            if r.released:  # its cable released (the plant's cut), left to fall
                plant.cut_cable(i)
                envelope.drop(i)
                dropped.append(i)
            if r.reason is not None:  # the flight is lost; in process it flies on (as after a breach)
                lost_reason = lost_reason or r.reason
        if op is not None:
            op.observe_tensions(t, plant.tension)
            if op.route_start_s is not None:  # (route time goes on from later after a detour's rejoin)
                log.ref_shift, log.window_offset = op.route_zero_s, op.route_start_s
            if op.failed or op.finished:
                reason = reason or (f"operation {op.failed}" if op.failed else None)
                break
        if reason is None:  # the first breach is the flight's status; it flies on (see run_mission)
            e = ctrl.tick.error
            reason = envelope.breach(t, t, math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), p_p, q_p,
                                     quad_p, op is None or op.flying_payload)
        onboard.targets[:] = targets
        for i in dropped:
            onboard.targets[i, 3] = 0.0
        if log.wants(tick):
            _record(log, tick, t, x, plant, ctrl, onboard, quad_p, rotor_idx, quat_idx)
        else:
            log.record_fast(tick, t, p_p)
        if slack_mark is None and t >= transient_s:
            slack_mark = int(plant.slack_events.sum())
        onboard.fly(plant, steps)
        for start, f in schedule.due(int(round(plant.t * 1e6))):  # motors and cables (no link here)
            if f.kind == "cable_cut":
                plant.cut_cable(f.vehicle - 1)
            elif f.kind != "gust":  # (a gust is in the plant's gust field: sim/wind.py)
                onboard.motor_scale[f.vehicle - 1, f.motor - 1] = motor_scale(
                    INJECTION[f.kind][1] if start else 0, DEFAULT_MOTOR_EFF)
            faults.append({"t_s": plant.t, "vehicle": f.vehicle, "kind": f.kind, "start": start})
        if ground:
            for c in plant.new_crashes(mission.safety.altitude_floor_m):
                crashes.append(c)
                if c["released"]:  # a vehicle let go (control.loss): its fall is not the flight's
                    continue
                reason = reason or (f"{c['body']} hit the ground at {c['speed_m_s']:.2f} m/s at t = "
                                    f"{c['t_s']:.2f} s (crash speed {mission.ground.crash_speed_m_s:g} m/s)")
        limited_ticks += int(ctrl.tick.limited.any())
        if not math.isfinite(p_p[0] + p_p[1] + p_p[2]):
            finite = False
            break
        if progress and tick % 2000 == 0:
            show_progress(t, mission.duration_s)
    wall = time.perf_counter() - wall0
    if progress:
        show_progress(mission.duration_s, mission.duration_s, end="\n")
    dt = plant.dt
    slack_total = int(plant.slack_events.sum())
    counters = {
        "slack_events": slack_total,
        "slack_events_after_transient": slack_total - (slack_total if slack_mark is None
                                                        else slack_mark),
        "slack_s": float(plant.slack_steps.sum() * dt),
        "qp_fallbacks": ctrl.qp_fallbacks,
        "saturation_s": float(onboard.sat_steps.max() * dt),
        "saturation_s_per_vehicle": (onboard.sat_steps * dt).tolist(),
        "tilt_or_thrust_limited_s": limited_ticks / mission.rates.ground_hz,
        "crashes": crashes,
        "faults": faults,
        "lost_vehicles": lost_events,
        "take_over": take_over_summary(joined, ctrl),
        "final_gains": {
            "payload": ctrl.gains_p.tolist(),
            "formation": ctrl.gains_f.tolist(),
            "attitude": onboard.gains.tolist(),
            "payload_bias_m_s2": ctrl.bias_p.tolist(),
            "formation_bias_m_s2": ctrl.bias_f.tolist(),
        },
    }
    finite = finite and bool(np.isfinite(x).all())
    if op is not None:
        counters["operation"] = op.summary()
        if not op.finished and reason is None:
            reason = f"operation: still in phase {op.phase} at the end of the mission's duration_s"
    summary = summarize(mission, kind, log, wall, finite, counters)
    summary["status"] = "lost" if lost_reason else "diverged" if reason or not finite else "completed"
    summary["reason"] = lost_reason or (reason if reason or finite else "the state went non-finite")
    return summary, log


def _record(log, tick, t, x, plant, ctrl, onboard, quad_p, rotor_idx, quat_idx):
    """Hand the log what a ground station would measure, plus the simulated tensions."""
    log.record(tick, t, x[POS:POS + 3], x[QUAT:QUAT + 4], quad_p, x[quat_idx], plant.tension,
               x[rotor_idx].mean(axis=1), ctrl, onboard.gains)
