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


def summarize(mission, kind: str, log, wall_s: float, finite: bool, counters: dict) -> dict:
    """The run's summary: windows from the per-tick payload error, plus health counters.

    ``max_error_m`` is the largest error magnitude inside the evaluation windows (the
    start-up climb is excluded, as in Table 1). A run that went non-finite reports
    its windows over what it flew before that.
    """
    t, err = log.fast_error()
    windows = []
    max_err = 0.0
    for w in mission.windows:
        windows.append({"name": w.name, "t0": w.t0_s, "t1": w.t1_s,
                        "rms_m": window_rms(t, err, w.t0_s, w.t1_s)})
        sel = (t >= w.t0_s) & (t <= w.t1_s)
        if sel.any():
            max_err = max(max_err, float(np.linalg.norm(err[sel], axis=1).max()))
    flown = float(t[-1] + 1.0 / mission.rates.ground_hz) if t.size else 0.0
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
        "finite": bool(finite),
        **counters,
    }
