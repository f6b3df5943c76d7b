"""What a mission's payload gusts demand of the cables, computed with exact knowledge.

A controller can only be asked for what the physics allows. Here the payload sits
exactly on its reference and the exact cable force it needs at every instant is

    F(t) = m_P(t) (r_Pd''(t) - g) - w_P(t)

(true mass with the mission's events applied, the true gust force w_P on the payload,
quasi-static: no swing, no payload moments). That force is handed to the project's own
tension distribution (``TensionAllocator``, the mission's bounds) for two formations:

* the paper's fixed square (the mission's desired cable angles, heading 0), and
* the tilting formation of docs/DEVIATIONS.md, Deviation 14, turned toward F itself (its tilt bounded
  by ``formation_tilt_max_deg``) as a tilt told the exact gust would turn it.

Reported per window: the median tension spread (max - min) / mean, the time during which
F lies outside the cone of the cable directions (no set of non-negative tensions makes it:
some cable *must* go slack, whatever the controller), the time outside the tension bounds
(the allocator's fallbacks), the tilt F needs, and the acceleration of the vehicles
relative to the payload that turning the formation with F takes, against the horizontal
acceleration g tan(max_tilt) that the vehicles' tilt limit allows. The last is a
kinematic lower bound (second differences of the tilted layout), not a flight.
Pure math: no plant, no sockets; the gust field is the simulator's, by the same seed.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from quadlift.control.allocation import TensionAllocator
from quadlift.control.loops import tilt_angles
from quadlift.geometry import cable_directions, rot_x, rot_y
from quadlift.metrics import tension_spread
from quadlift.reference import reference_track

_CONE_TOL = 1e-9  # relative residual of the non-negative fit above which F is outside the cone


def outside_cone(directions: np.ndarray, force: np.ndarray) -> bool:
    """True if no non-negative tensions along ``directions`` (3 x N) make ``force``."""
    _, residual = nnls(directions, force)
    return residual > _CONE_TOL * max(1.0, float(np.linalg.norm(force)))


def tilt_rotation(force: np.ndarray, max_tilt: float) -> np.ndarray:
    """R_T = Ry(theta_T) Rx(phi_T) of the tilting formation turned toward ``force`` (bounded)."""
    ok, phi, theta = tilt_angles(force[0], force[1], force[2], max_tilt)
    return rot_y(theta) @ rot_x(phi) if ok else np.eye(3)


def cable_demand(forces: np.ndarray, directions: np.ndarray, layout: np.ndarray, max_tilt: float,
                 t_min: float, t_max: float, dt: float) -> dict:
    """Per-sample demand of the exact cable ``forces`` (K, 3), sampled every ``dt`` s.

    ``directions`` (3 x N): the untilted desired cable directions; ``layout`` (N, 3): the
    vehicles' positions relative to the payload's centre in the untilted level formation.
    Returns ``tensions_fixed`` / ``tensions_tilted`` (K, N) and arrays of length K:
    ``spread_fixed``, ``spread_tilted``, ``slack_fixed``,
    ``slack_tilted`` (outside the cone), ``bounds_fixed``, ``bounds_tilted`` (the
    allocator fell back), ``tilt_deg`` (the tilt F needs, unbounded) and ``rel_acc``
    (largest vehicle acceleration relative to the payload that turning the bounded tilted
    layout with F takes, m/s^2; second differences, zero at the ends).
    """
    k, n = forces.shape[0], directions.shape[1]
    fixed_alloc = TensionAllocator(n, t_max, t_min)
    tilted_alloc = TensionAllocator(n, t_max, t_min)
    t_fixed, t_tilted = np.empty((k, n)), np.empty((k, n))
    slack_fixed, slack_tilted = np.empty(k, bool), np.empty(k, bool)
    bounds_fixed, bounds_tilted = np.empty(k, bool), np.empty(k, bool)
    positions = np.empty((k, n, 3))
    for j, f in enumerate(forces):
        rot = tilt_rotation(f, max_tilt)
        local = rot.T @ f  # R_T D T = F  iff  D T = R_T^T F
        before = fixed_alloc.fallbacks, tilted_alloc.fallbacks
        t_fixed[j] = fixed_alloc.solve(directions, f)
        t_tilted[j] = tilted_alloc.solve(directions, local)
        bounds_fixed[j] = fixed_alloc.fallbacks != before[0]
        bounds_tilted[j] = tilted_alloc.fallbacks != before[1]
        slack_fixed[j] = outside_cone(directions, f)
        slack_tilted[j] = outside_cone(directions, local)
        positions[j] = layout @ rot.T
    rel_acc = np.zeros(k)
    if k >= 3:
        acc = (positions[2:] - 2.0 * positions[1:-1] + positions[:-2]) / dt**2
        rel_acc[1:-1] = np.linalg.norm(acc, axis=2).max(axis=1)
    tilt = np.degrees(np.arctan2(np.hypot(forces[:, 0], forces[:, 1]), forces[:, 2]))
    return {"tensions_fixed": t_fixed, "tensions_tilted": t_tilted,
            "spread_fixed": tension_spread(t_fixed), "spread_tilted": tension_spread(t_tilted),
            "slack_fixed": slack_fixed, "slack_tilted": slack_tilted,
            "bounds_fixed": bounds_fixed, "bounds_tilted": bounds_tilted,
            "tilt_deg": tilt, "rel_acc": rel_acc}


def demand_series(mission, gusts, rate_hz: float | None = None) -> dict:
    """The per-sample cable demand of ``mission`` under the gust field ``gusts``.

    ``gusts``: the simulator's field for the mission (``quadlift.sim.wind.gusts_for``; the caller
    builds it, so this module never imports the simulator). Sampled at the ground loop's
    rate unless ``rate_hz`` is given. The arrays of :func:`cable_demand` plus ``t``,
    ``dt``, ``forces`` and the limits; the two samples around a mission event (the drop,
    a step in F) get no acceleration (NaN): no finite acceleration follows a step.
    """
    rate = float(rate_hz or mission.rates.ground_hz)
    dt = 1.0 / rate
    t = np.arange(int(round(mission.duration_s * rate))) * dt
    _, _, ref_a = reference_track(mission.reference, t)
    mass = np.array([mission.payload_at(x)[0] for x in t])
    gust = gusts.sample(t)[:, 0:3]  # the payload's force channels (world)
    forces = mass[:, None] * (ref_a - mission.gravity[None, :]) - gust
    f = mission.formation
    directions = cable_directions(f.desired_roll_rad, f.desired_pitch_rad)
    attach = np.asarray(mission.payload.attachments_m, dtype=float)
    layout = attach + mission.cables.rest_length_m * directions.T
    ctl, cab = mission.controller, mission.cables
    max_tilt = np.radians(ctl.formation_tilt_max_deg)
    d = cable_demand(forces, directions, layout, max_tilt, cab.tension_min_n, cab.tension_max_n, dt)
    for ev in mission.events:
        i = int(np.searchsorted(t, ev.t_s))
        d["rel_acc"][max(i - 1, 0):i + 1] = np.nan
    d.update(t=t, dt=dt, forces=forces, tension_bounds_n=(cab.tension_min_n, cab.tension_max_n),
             tilt_max_deg=float(ctl.formation_tilt_max_deg),
             acc_limit=float(mission.gravity_m_s2 * np.tan(np.radians(ctl.max_tilt_deg))))
    return d


def summarize_demand(mission, d: dict) -> dict:
    """Per RMS window of ``mission``, the statistics of the series ``d`` (:func:`demand_series`)."""
    t, dt = d["t"], d["dt"]
    windows = []
    for w in mission.windows:
        sel = (t >= w.t0_s) & (t < w.t1_s)
        if not sel.any():
            continue
        windows.append({
            "name": w.name, "t0": w.t0_s, "t1": w.t1_s,
            "spread_median": {"fixed": float(np.nanmedian(d["spread_fixed"][sel])),
                              "tilted": float(np.nanmedian(d["spread_tilted"][sel]))},
            "forced_slack_s": {"fixed": float(d["slack_fixed"][sel].sum() * dt),
                               "tilted": float(d["slack_tilted"][sel].sum() * dt)},
            "outside_bounds_s": {"fixed": float(d["bounds_fixed"][sel].sum() * dt),
                                 "tilted": float(d["bounds_tilted"][sel].sum() * dt)},
            "tilt_deg": {"p50": float(np.percentile(d["tilt_deg"][sel], 50)),
                         "p95": float(np.percentile(d["tilt_deg"][sel], 95)),
                         "max": float(d["tilt_deg"][sel].max())},
            "rel_acc_p95_m_s2": float(np.nanpercentile(d["rel_acc"][sel], 95)),
            "rel_acc_over_limit_s": float((d["rel_acc"][sel] > d["acc_limit"]).sum() * dt),
        })
    return {"mission": mission.name, "seed": mission.wind.seed, "rate_hz": 1.0 / dt,
            "tension_bounds_n": list(d["tension_bounds_n"]), "tilt_max_deg": d["tilt_max_deg"],
            "vehicle_acc_limit_m_s2": d["acc_limit"], "windows": windows}
