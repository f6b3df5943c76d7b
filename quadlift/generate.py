"""Missions drawn at random: the robustness campaign's source (docs/CAMPAIGNS.md, "Drawn missions").

A controller tuned on the paper's mission proves little about the next one. ``draw_mission(seed,
k)`` draws mission ``k`` of the set ``seed`` as a mission file's TOML data, from the same
distributions every time (numpy's generator seeded with ``[seed, k]``): anyone can redraw it
(``quadlift generate --seed S --draw K``), and a campaign can fly hundreds (``[generate]``).

What varies (each bound a named constant below):

* the fleet: 3-16 vehicles (the paper's quadrotors);
* the payload: 2-40 kg, a box whose side grows with the cube root of its mass (the paper's 12 kg
  cube of 1 m is the scale), each side 0.8-1.25x of that, its height 0.5-1x, and an inertia
  0.15-0.6 of a solid box's (the paper's cube has 0.15: a payload's mass sits nearer its centre
  than a solid block's);
* the formation: cables leaning out at a roll / pitch of 15-35 deg (the paper's 25 deg: 34.5 deg
  from the vertical; the default layout of ``vehicles.count``); the
  initial formation the desired one, the paper's (0.4 of it: 10 deg where 25 is desired), or
  drawn between; zero to two formation changes in flight (a new lean, 15-35 deg);
* the route: a hover, a circle (radius 1-5 m, speed 0.3-1.5 m/s), waypoints (2-4 legs of 2-8 m,
  peak speed 0.3-1.5 m/s, stopping at each) or the paper's figure-eight, at 5-20 m (the paper's
  at its own 15 m);
* the start: at rest on the reference's first point, or at rest 1-8 m away from it;
* zero to two payload mass events: a drop to 30-70 % of the mass, or a pickup to 110-150 %;
* payload gusts up to 2x the paper's per kilogram (its 10 N on 12 kg) of the lightest payload
  the mission carries, the paper's on the vehicles, and a gust seed;
* the nominal-mass error, uniform in [-50 %, +50 %] (a campaign adds both extremes by its grid).

Every event and formation change comes at least ``EVENT_GAP_S`` after the start and after the one
before. The RMS windows leave out the ``SETTLE_S`` after a start away from the reference and after
each event or change, as the paper's Table 1 leaves out the 10 s after its drop; those
transients are judged by their largest distance instead (``quadlift.metrics``). A draw that the
mission checks refuse (``quadlift check``: thrust, balance, geometry) is refused whole, with its
one-line reason: the campaign counts it and flies the rest.
"""

from __future__ import annotations

import math

import numpy as np

from quadlift.mission import default_attachments, default_formation

DURATION_S = 60.0
VEHICLES = (3, 16)
PAYLOAD_KG = (2.0, 40.0)
PAPER_CUBE = (12.0, 1.0)  # kg, m: the paper's payload, the scale of a drawn box
INERTIA_FRACTION = (0.15, 0.6)  # of a solid box's
LEAN_DEG = (15.0, 35.0)
PAPER_INITIAL_FRACTION = 0.4  # the paper: 10 deg where 25 deg is desired
ROUTE_KINDS = ("hover", "circle", "waypoints", "paper")
ALTITUDE_M = (5.0, 20.0)
CIRCLE_RADIUS_M = (1.0, 5.0)
SPEED_M_S = (0.3, 1.5)
LEGS = (2, 4)
LEG_M = (2.0, 8.0)
AWAY_M = (1.0, 8.0)
DROP_TO = (0.3, 0.7)
PICKUP_TO = (1.1, 1.5)
GUST_PER_KG = 10.0 / 12.0  # N/kg: the paper's payload gusts
GUST_SCALE = (0.0, 2.0)
MASS_ERROR = (-0.5, 0.5)
EVENT_GAP_S = 12.0
SETTLE_S = 10.0
MAX_EVENTS = 2
MAX_CHANGES = 2


def draw_mission(seed: int, k: int) -> dict:
    """Mission ``k`` of the set ``seed``, as a mission file's TOML data (not yet validated)."""
    rng = np.random.default_rng([int(seed), int(k)])
    n = int(rng.integers(VEHICLES[0], VEHICLES[1], endpoint=True))
    mass = float(rng.uniform(*PAYLOAD_KG))
    size, inertia = _box(rng, mass)
    lean = float(rng.uniform(*LEAN_DEG))
    between = float(rng.uniform(PAPER_INITIAL_FRACTION, 1.0))
    start_lean = [lean, PAPER_INITIAL_FRACTION * lean, between * lean][int(rng.integers(3))]
    roll, pitch = default_formation(n, lean)
    roll0, pitch0 = default_formation(n, start_lean)
    reference, route = _route(rng, str(rng.choice(ROUTE_KINDS)))
    p0 = np.array(route(0.0))
    away = bool(rng.integers(2))
    if away:
        p0 = p0 + _direction(rng) * rng.uniform(*AWAY_M)
    kinds = (["event"] * int(rng.integers(0, MAX_EVENTS, endpoint=True))
             + ["change"] * int(rng.integers(0, MAX_CHANGES, endpoint=True)))
    kinds = [kinds[i] for i in rng.permutation(len(kinds))]
    times = _times(rng, len(kinds))
    kinds = kinds[:len(times)]  # (times too close together are dropped)
    events, changes, m = [], [], mass
    for t, kind in zip(times, kinds, strict=True):
        if kind == "event":
            ratio = float(rng.uniform(*DROP_TO)) if rng.integers(2) else float(rng.uniform(*PICKUP_TO))
            m *= ratio
            events.append({"t_s": t, "payload_mass_kg": m,
                           "payload_inertia_kgm2": [j * m / mass for j in inertia]})
        else:
            r, p = default_formation(n, float(rng.uniform(*LEAN_DEG)))
            changes.append({"t_s": t, "desired_roll_deg": list(r), "desired_pitch_deg": list(p)})
    # per kilogram of the lightest payload the mission carries: drawn on the first one, a drop to
    # 20 % made the gusts up to 4.8x the paper's per kilogram of what hung on the cables
    lightest = min([mass] + [e["payload_mass_kg"] for e in events])
    gust = float(rng.uniform(*GUST_SCALE)) * GUST_PER_KG * lightest
    data = {
        "name": f"drawn-{seed}-{k}",
        "description": f"mission {k} of the drawn set {seed} (quadlift generate --seed {seed} --draw {k})",
        "duration_s": DURATION_S,
        "seed": int(rng.integers(1, 1_000_000)),
        "events": events,
        "vehicles": {"count": n},
        "payload": {"size_m": size, "mass_kg": mass, "inertia_kgm2": inertia,
                    # on the rounded box, toward its centre (rounding must not put one outside)
                    "attachments_m": [[math.trunc(x * 1e4) / 1e4 + 0.0 for x in a]
                                      for a in default_attachments(n, tuple(size))]},
        "formation": {"desired_roll_deg": list(roll), "desired_pitch_deg": list(pitch),
                      "initial_roll_deg": list(roll0), "initial_pitch_deg": list(pitch0)},
        "initial": {"payload_position_m": p0.tolist(), "payload_velocity_m_s": [0.0, 0.0, 0.0]},
        "reference": reference,
        "wind": {"enabled": True, "payload_force_n": gust},
        "nominal": {"mass_error": float(rng.uniform(*MASS_ERROR))},
        "windows": _windows(SETTLE_S if away else 0.0, times),
    }
    if changes:
        data["formation"]["changes"] = changes
    return _rounded(data)


def _rounded(v):
    """Floats to 4 decimals (0.1 mm, 0.1 g, 1e-4 deg): a mission file that reads, and that is the
    mission (the campaign flies the rounded values, not the draw's)."""
    if isinstance(v, float):
        return round(v, 4) + 0.0
    if isinstance(v, dict):
        return {k: _rounded(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_rounded(x) for x in v]
    return v


def _box(rng, mass: float) -> tuple[list[float], list[float]]:
    side = PAPER_CUBE[1] * (mass / PAPER_CUBE[0]) ** (1.0 / 3.0)
    sx, sy = (round(side * float(rng.uniform(0.8, 1.25)), 4) for _ in range(2))
    sz = round(side * float(rng.uniform(0.5, 1.0)), 4)
    f = float(rng.uniform(*INERTIA_FRACTION)) * mass / 12.0
    return [sx, sy, sz], [f * (sy * sy + sz * sz), f * (sx * sx + sz * sz), f * (sx * sx + sy * sy)]


def _direction(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _route(rng, kind: str):
    """(the [reference] table, t -> its position at t for the start)."""
    z = float(rng.uniform(*ALTITUDE_M))
    centre = [float(rng.uniform(-5.0, 5.0)), float(rng.uniform(-5.0, 5.0)), z]
    if kind == "paper":
        return {"kind": "paper"}, lambda t: (0.0, 4.2, 15.0)
    if kind == "hover":
        return {"kind": "hover", "position_m": centre}, lambda t: centre
    if kind == "circle":
        r = float(rng.uniform(*CIRCLE_RADIUS_M))
        period = 2.0 * math.pi * r / float(rng.uniform(*SPEED_M_S))
        return ({"kind": "circle", "center_m": centre, "radius_m": r, "period_s": period},
                lambda t: (centre[0] + r, centre[1], z))
    points, times = [centre], [0.0]
    for _ in range(int(rng.integers(LEGS[0], LEGS[1], endpoint=True))):
        d = _direction(rng) * np.array([1.0, 1.0, 0.3])
        step = d / np.linalg.norm(d) * rng.uniform(*LEG_M)
        nxt = np.array(points[-1]) + step
        nxt[2] = min(max(nxt[2], ALTITUDE_M[0]), ALTITUDE_M[1])
        # a minimum-jerk leg peaks at 15/8 of its mean speed
        leg = 1.875 * float(np.linalg.norm(nxt - points[-1])) / float(rng.uniform(*SPEED_M_S))
        if times[-1] + leg > DURATION_S:
            break
        points.append(nxt.tolist())
        times.append(times[-1] + leg)
    return {"kind": "waypoints", "points_m": points, "times_s": times}, lambda t: centre


def _times(rng, count: int) -> list[float]:
    """Up to ``count`` times in [EVENT_GAP_S, DURATION_S - SETTLE_S], EVENT_GAP_S apart, sorted."""
    out = []
    for t in sorted(rng.uniform(EVENT_GAP_S, DURATION_S - SETTLE_S, size=count)):
        t = round(float(t), 2)
        if t - (out[-1] if out else 0.0) >= EVENT_GAP_S:
            out.append(t)
    return out


def _windows(settle_start: float, times: list[float]) -> list[dict]:
    """RMS windows between the start and each event or change, each leaving out the settling."""
    marks = [(0.0, settle_start)] + [(t, SETTLE_S) for t in times]
    out = []
    for j, (t, settle) in enumerate(marks):
        end = marks[j + 1][0] if j + 1 < len(marks) else DURATION_S
        if end - (t + settle) >= 1.0:
            out.append({"name": f"w{len(out)}", "t0_s": round(t + settle, 2), "t1_s": round(end, 2)})
    return out


def drawn_name(seed: int, k: int) -> str:
    return f"drawn {seed}:{k}"


def drawn_text(seed: int, k: int) -> str:
    """Mission ``k`` of the set ``seed`` as a mission file's text, checked (a ``MissionError``
    names the draw and the check it fails)."""
    import tomli_w

    from quadlift.mission import parse_mission

    data = draw_mission(seed, k)
    parse_mission(data, drawn_name(seed, k))
    head = (f"# Mission {k} of the drawn set {seed}: `quadlift generate --seed {seed} --draw {k}` "
            f"(quadlift/generate.py).\n# Every key not written here is the paper's value.\n\n")
    return head + tomli_w.dumps(data)
