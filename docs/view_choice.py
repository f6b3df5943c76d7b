"""How docs/VIEW.md's Rerun-vs-Foxglove cost figures were measured: the Python-side cost of
one scene frame of the formation (payload box, 4 vehicles, 4 cables, 4 ghosts, a trail
segment, 3 plots), written to a file, median of 5 runs of 2000 frames.

Rerun: quadlift's own Scene (batches of 100 frames as columns, as a live view sends them).
Foxglove: the same content as one SceneUpdate per frame (its SDK has no columnar call) and
three plot messages, to an MCAP file. Run each part in an environment with its package:

    python docs/view_choice.py rerun       # pip install 'quadlift[view]'
    python docs/view_choice.py foxglove    # pip install foxglove-sdk (not a quadlift dependency)
"""

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FRAMES, RUNS, N = 2000, 5, 4


def _rows(k0: int, count: int) -> list:
    rng = np.random.default_rng(k0)
    rows = []
    for k in range(k0, k0 + count):
        rows.append(({"t": 0.02 * k, "payload_pos": rng.normal(size=3),
                      "payload_quat": np.array([1.0, 0, 0, 0]), "payload_ref": rng.normal(size=3),
                      "quad_pos": rng.normal(size=(N, 3)) + (0, 0, 2),
                      "quad_quat": np.tile([1.0, 0, 0, 0], (N, 1)), "tension": 30 + rng.normal(size=N),
                      "desired_dir": np.tile([0.0, 0, 1], (N, 1)), "gains_payload": rng.normal(size=(2, 3))},
                     "flying", None, None))
    return rows


def rerun_us_per_frame(tmp: Path) -> float:
    import rerun as rr

    from quadlift.mission import load_mission
    from quadlift.view.scene import Scene

    rec = rr.RecordingStream("view_choice")
    rec.save(str(tmp / "r.rrd"))
    scene = Scene(rec, load_mission(None))
    scene.static()
    rows = _rows(0, FRAMES)
    t0 = time.perf_counter()
    for k in range(0, FRAMES, 100):
        scene.frames(rows[k:k + 100])
    rec.flush()
    return (time.perf_counter() - t0) / FRAMES * 1e6


def foxglove_us_per_frame(tmp: Path) -> float:
    import foxglove
    from foxglove.messages import (
        CubePrimitive,
        LinePrimitive,
        Point3,
        Pose,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        SpherePrimitive,
        Vector3,
    )

    writer = foxglove.open_mcap(str(tmp / "f.mcap"), allow_overwrite=True)
    rows = _rows(0, FRAMES)

    def cube(name, p, size):
        return SceneEntity(id=name, frame_id="world",
                           cubes=[CubePrimitive(pose=pose(p), size=Vector3(x=size[0], y=size[1], z=size[2]))])

    def point(p):
        return Point3(x=p[0], y=p[1], z=p[2])

    def pose(p):
        return Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=0, y=0, z=0, w=1))

    t0 = time.perf_counter()
    for row, *_ in rows:
        p, quads = row["payload_pos"], row["quad_pos"]
        ents = [cube("payload", p, (1, 1, 1))]
        ents += [cube(f"v{i}", q, (0.24, 0.24, 0.1)) for i, q in enumerate(quads)]
        ents.append(SceneEntity(id="cables", frame_id="world", lines=[
            LinePrimitive(points=[point(p), point(q)]) for q in quads]))
        ents.append(SceneEntity(id="ghosts", frame_id="world", spheres=[
            SpherePrimitive(pose=pose(q), size=Vector3(x=0.4, y=0.4, z=0.4)) for q in quads]))
        foxglove.log("/scene", SceneUpdate(entities=ents))
        foxglove.log("/tension", {"t": row["t"], "tension": row["tension"].tolist()})
        foxglove.log("/error", {"t": row["t"], "error": float(np.linalg.norm(row["payload_ref"] - p))})
        foxglove.log("/gains", {"t": row["t"], "gains": row["gains_payload"].ravel().tolist()})
    writer.close()
    return (time.perf_counter() - t0) / FRAMES * 1e6


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "rerun"
    measure = {"rerun": rerun_us_per_frame, "foxglove": foxglove_us_per_frame}[which]
    with tempfile.TemporaryDirectory() as d:
        runs = [measure(Path(d)) for _ in range(RUNS)]
    print(f"{which}: {statistics.median(runs):.0f} us per frame (median of {RUNS} x {FRAMES} frames; "
          f"runs {', '.join(f'{r:.0f}' for r in runs)})")
