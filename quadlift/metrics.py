"""summary.json: the numbers a run is judged by (Table 1 windows and health counters)."""

import numpy as np

PAPER_TABLE1 = {
    "asm": {"before": (0.042, 0.039, 0.154, 0.16), "after": (0.113, 0.077, 0.059, 0.15)},
    "sm": {"before": (0.455, 0.635, 8.49, 8.53), "after": (0.089, 0.172, 0.309, 0.36)},
    "fl": {"before": (9.37, 6.24, 15.87, 19.46), "after": (10.98, 8.86, 0.84, 14.13)},
}


def window_rms(t: np.ndarray, err: np.ndarray, t0: float, t1: float) -> dict:
    """RMS of each error component and of the error's magnitude over t0 <= t <= t1."""
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not sel.any():
        return {"x": None, "y": None, "z": None, "norm": None, "samples": 0}
    e = err[sel]
    rms = np.sqrt(np.mean(e**2, axis=0))
    norm = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
    return {"x": float(rms[0]), "y": float(rms[1]), "z": float(rms[2]), "norm": norm,
            "samples": int(sel.sum())}


TRANSIENT_S = 10.0  # s after the start, a mass event or a formation change over which its peak is taken


def transients(mission, t: np.ndarray, err: np.ndarray, on_route: bool = True) -> list[dict]:
    """The largest distance from the reference over the ``TRANSIENT_S`` after the start (when it
    began on its route: ``on_route``; a start away from it joins it, and its first seconds are
    that offset), each payload mass event and each formation change: what a start, a drop, a
    pickup or a new formation costs, where a window's RMS would average it away."""
    marks = ([("start", 0.0)] if on_route else []) + [
        (f"event {j}", e.t_s) for j, e in enumerate(mission.events)] + [
        (f"formation change {j}", c.t_s) for j, c in enumerate(mission.formation.changes)]
    out = []
    for what, t0 in sorted(marks, key=lambda m: m[1]):
        sel = (t >= t0 - 1e-9) & (t < t0 + TRANSIENT_S - 1e-9)
        peak = float(np.linalg.norm(err[sel], axis=1).max()) if sel.any() else None
        out.append({"at": what, "t_s": float(t0), "max_error_m": peak if peak is None or np.isfinite(peak)
                    else None})
    return out


def summarize(mission, kind: str, log, wall_s: float, finite: bool, counters: dict) -> dict:
    """The run's summary: windows from the per-tick payload error, plus health counters.

    ``max_error_m`` is the largest error magnitude inside the evaluation windows (the
    start-up climb is excluded, as in Table 1). A run that went non-finite reports
    its windows over what it flew before that.
    """
    t, err = log.fast_error()
    flown = float(t[-1] + 1.0 / mission.rates.ground_hz) if t.size else 0.0
    t = t - log.window_offset  # an operation's windows are on route time
    windows = []
    max_err = 0.0
    for w in mission.windows:
        windows.append({"name": w.name, "t0": w.t0_s, "t1": w.t1_s,
                        "rms_m": window_rms(t, err, w.t0_s, w.t1_s)})
        sel = (t >= w.t0_s) & (t <= w.t1_s)
        if sel.any():
            max_err = max(max_err, float(np.linalg.norm(err[sel], axis=1).max()))
    return {
        "controller": kind,
        "mission": mission.name,
        "mission_source": mission.source,
        "seed": mission.wind.seed,
        "mass_error": mission.nominal.mass_error,
        "duration_s": flown,
        "wall_s": wall_s,
        "realtime_factor": flown / wall_s if wall_s > 0 else None,
        "windows": windows,
        "events": [{"t_s": e.t_s, "payload_mass_kg": e.payload_mass_kg} for e in mission.events],
        "max_error_m": max_err if np.isfinite(max_err) else None,
        "transients": transients(mission, t, err,
                                 (counters.get("take_over") or {}).get("route_time_s") is not None),
        "finite": bool(finite),
        **counters,
    }


def _in(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0 - 1e-9) & (t < t1 - 1e-9)


def tension_spread(tensions: np.ndarray) -> np.ndarray:
    """(max - min) / mean of each row of tensions (NaN where the mean is not positive)."""
    mean = tensions.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(mean > 0.0, (tensions.max(axis=1) - tensions.min(axis=1)) / mean, np.nan)


def health(arrays, slack_windows=((20.0, 60.0), (70.0, 100.0)),
           spread_windows=((20.0, 60.0), (70.0, 100.0)), angle_from_s: float = 20.0,
           drop_s: float | None = 60.0) -> dict:
    """The "Health" numbers of docs/DEVIATIONS.md, from one flight.npz (``arrays``: a mapping).

    All from the decimated log (50 Hz by default), each row standing for one log period:

    * ``slack_s`` per window [t0, t1): time with *any* cable at zero simulated tension;
    * ``tension_spread`` per window: median over the rows of (max - min) / mean of the four
      simulated tensions;
    * ``cable_angle_rms_deg`` / ``cable_angle_max_deg`` from ``angle_from_s`` on: per cable and
      row the deviation sqrt(d_roll^2 + d_pitch^2) of the measured cable angles (payload-yaw
      frame) from the *commanded* desired ones (``cable_roll_d``/``cable_pitch_d``, logged per
      row, which a tilting formation changes), or from the static ``desired_roll``/
      ``desired_pitch`` for logs without them; RMS over cables and rows, and the largest
      (``cable_angle_rms_static_deg``: the RMS against the static ones, for comparison);
    * ``payload_q_xy_before_drop``: the payload loop's q^ x, y 0.5 s before ``drop_s`` (the
      log row nearest), and ``payload_q_xy_max_after_drop``: their largest values after it
      (None without a drop).
    """
    t = np.asarray(arrays["t"])
    tension = np.asarray(arrays["tension"])
    period = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    slack = (tension <= 0.0).any(axis=1)
    spread = tension_spread(tension)
    if "cable_roll_d" in arrays:
        roll_d, pitch_d = np.asarray(arrays["cable_roll_d"]), np.asarray(arrays["cable_pitch_d"])
    else:
        roll_d, pitch_d = arrays["desired_roll"][None, :], arrays["desired_pitch"][None, :]
    sel = t >= angle_from_s - 1e-9

    def deviation(rd, pd):
        dev = np.hypot(np.asarray(arrays["cable_roll"]) - rd, np.asarray(arrays["cable_pitch"]) - pd)[sel]
        return dev[np.isfinite(dev).all(axis=1)]

    dev = deviation(roll_d, pitch_d)
    static = deviation(arrays["desired_roll"][None, :], arrays["desired_pitch"][None, :])
    out = {
        "log_period_s": period,
        "slack_s": [{"t0": a, "t1": b, "s": float(slack[_in(t, a, b)].sum() * period)}
                    for a, b in slack_windows],
        "tension_spread": [{"t0": a, "t1": b, "median": float(np.nanmedian(spread[_in(t, a, b)]))
                            if _in(t, a, b).any() else None} for a, b in spread_windows],
        "cable_angle_from_s": angle_from_s,
        "cable_angle_rms_deg": float(np.degrees(np.sqrt(np.mean(dev**2)))) if dev.size else None,
        "cable_angle_max_deg": float(np.degrees(dev.max())) if dev.size else None,
        "commanded_desired_angles": "cable_roll_d" in arrays,
        "payload_q_xy_before_drop": None,
        "payload_q_xy_max_after_drop": None,
        # against the mission's fixed desired angles (the paper's square), whatever was commanded
        "cable_angle_rms_static_deg": float(np.degrees(np.sqrt(np.mean(static**2)))) if static.size else None,
    }
    if drop_s is not None and "gains_payload" in arrays and (t > drop_s).any():
        q = np.asarray(arrays["gains_payload"])[:, 0, :2]
        out["payload_q_xy_before_drop"] = q[int(np.argmin(np.abs(t - (drop_s - 0.5))))].tolist()
        out["payload_q_xy_max_after_drop"] = np.nanmax(q[t > drop_s], axis=0).tolist()
    return out
