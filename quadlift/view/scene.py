"""The 3-D scene and the time plots of one flight, logged to a Rerun recording stream.

One frame per flight-log row (``quadlift.flightlog`` columns, as the in-process run, a
station's Zenoh rows and a finished flight's flight.npz all give them; ``Scene.frames`` takes
them in batches): the payload box and
each vehicle as transforms of static shapes (so a frame sends poses, not meshes), every cable
coloured by its tension (grey when slack), the formation's desired vehicle positions as
ghosts, the reference now and the payload's trail, the mission's gusts as arrows, and plots of
the tracking error, its running RMS, the tensions and the payload loop's adaptive gains. The
entity paths and the colour law are the recording's format: tests read them back.
"""

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadlift.geometry import quat_to_matrix
from quadlift.reference import reference_track

#: the recording's timeline: sim time
TIMELINE = "sim"
#: colour of a slack cable (tension 0: a cable cannot push)
SLACK_RGB = (150, 150, 150)
#: tension colour map stops, low -> high (blue, green, yellow, red)
_STOPS = np.array([[40, 90, 220], [40, 190, 90], [240, 210, 40], [220, 40, 40]], float)
#: the tension at the top of the colour map, in hover tensions
TOP_HOVER = 3.0
#: seconds of payload trail drawn (the trail's visible time range)
TRAIL_S = 10.0
#: gust arrows: metres drawn per newton
GUST_M_PER_N = 0.05
TRAIL_RGB, GHOST_RGBA, GUST_RGB = (255, 140, 0), (90, 140, 255, 110), (0, 200, 220)
#: phases the running RMS is taken over: where the payload flies its reference
RMS_PHASES = ("flying", "route")
_G = 9.81


def tension_rgb(tension: np.ndarray, top_n: float) -> np.ndarray:
    """(N, 3) uint8 colours: grey where slack (tension <= 0), else the map at tension / top_n."""
    tension = np.asarray(tension, float)
    x = np.clip(np.nan_to_num(tension) / top_n, 0.0, 1.0) * (len(_STOPS) - 1)
    k = np.minimum(x.astype(int), len(_STOPS) - 2)
    f = (x - k)[:, None]
    rgb = _STOPS[k] * (1 - f) + _STOPS[k + 1] * f
    rgb[~(tension > 0.0)] = SLACK_RGB
    return rgb.round().astype(np.uint8)


def hover_tension(mission) -> float:
    """Each cable's share of the payload's weight in the desired formation, N."""
    d = mission.formation.desired_directions()
    return float(mission.payload.mass_kg * _G / max(d[:, 2].sum(), 1e-9))


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="formation", overrides={
                "world/trail": rrb.VisibleTimeRanges(rrb.VisibleTimeRange(
                    TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
                    end=rrb.TimeRangeBoundary.cursor_relative()))}),
                         rrb.TextDocumentView(origin="status", name="status"), row_shares=[5, 1]),
            rrb.Vertical(rrb.TimeSeriesView(origin="plots/error", name="payload error (m)"),
                         rrb.TimeSeriesView(origin="plots/tension", name="cable tensions (N)"),
                         rrb.TimeSeriesView(origin="plots/gains", name="payload loop gains")),
            column_shares=[3, 2]),
        collapse_panels=True)


class Scene:
    """Logs batches of rows as columns (one ``send_columns`` per entity and batch: a row-by-row
    ``log`` costs ~0.2 ms a call in Rerun's Python layer, 3 ms a frame here)."""

    def __init__(self, rec: rr.RecordingStream, mission, gusts=None):
        """``gusts``: the mission's gust field (sim.wind.GustField) to draw, or None."""
        self.rec = rec
        self.mission = mission
        self.n = mission.vehicle_count
        self.attach = mission.payload.attachments()
        self.length = mission.cables.rest_length_m
        self.top_n = TOP_HOVER * hover_tension(mission)
        self.gusts = gusts
        self._sq, self._rms_rows = 0.0, 0
        self._prev = None  # the last frame's payload position (the trail's segments)
        self._status = None

    def static(self) -> None:
        """What does not move: axes, shapes, the ground, the mission's reference path, names."""
        log = self.rec.log
        m = self.mission
        self.rec.send_blueprint(blueprint())
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log("world/payload/box", rr.Boxes3D(half_sizes=[np.asarray(m.payload.size_m) / 2],
                                            colors=[(205, 133, 63)], fill_mode="solid"), static=True)
        arm = m.vehicle.arm_length_m
        cross = [[(-arm, 0, 0), (arm, 0, 0)], [(0, -arm, 0), (0, arm, 0)]]
        for i in range(self.n):
            log(f"world/vehicles/{i + 1}/frame", rr.LineStrips3D(cross, colors=[(30, 30, 30)], radii=0.03),
                static=True)
            log(f"world/vehicles/{i + 1}/body", rr.Boxes3D(half_sizes=[(0.12, 0.12, 0.05)],
                                                           colors=[(60, 60, 200)], fill_mode="solid"),
                static=True)
        if m.ground.enabled:
            log("world/ground", rr.Boxes3D(centers=[(0, 0, m.ground.altitude_m - 0.01)],
                                           half_sizes=[(60, 60, 0.01)], colors=[(120, 160, 110, 120)],
                                           fill_mode="solid"), static=True)
        t = np.arange(0.0, m.duration_s, 0.1)
        log("world/reference", rr.LineStrips3D([reference_track(m.reference, t)[0]], colors=[(255, 255, 255)],
                                               radii=0.015), static=True)
        names = [f"cable {i + 1}" for i in range(self.n)]
        log("plots/tension", rr.SeriesLines(names=names), static=True)
        log("plots/error", rr.SeriesLines(names=["|reference - payload|", "running RMS"]),
            static=True)
        log("plots/gains", rr.SeriesLines(names=[f"{g}{a}" for g in ("q^", "k^") for a in "xyz"]),
            static=True)

    def frames(self, batch: list) -> None:
        """Rows ``(row, phase, active, link)``, oldest first: ``active`` says which vehicles still
        carry a cable (all if None), ``link`` what the view hears (shown with the phase)."""
        if not batch:
            return
        n, send = self.n, self.rec.send_columns
        rows = [b[0] for b in batch]
        t = np.array([float(r["t"]) for r in rows])
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        p = np.array([r["payload_pos"] for r in rows], float)
        q = np.array([r["payload_quat"] for r in rows], float)
        send("world/payload", times, rr.Transform3D.columns(translation=p, quaternion=_xyzw(q)))
        quad_p = np.array([r["quad_pos"] for r in rows], float)  # (B, n, 3)
        quad_q = np.array([r.get("quad_quat", np.full((n, 4), np.nan)) for r in rows], float)
        known = np.isfinite(quad_p).all(axis=2)
        for i in range(n):
            k = known[:, i]
            if k.any():
                send(f"world/vehicles/{i + 1}", [rr.TimeColumn(TIMELINE, duration=t[k])],
                     rr.Transform3D.columns(translation=quad_p[k, i], quaternion=_xyzw(quad_q[k, i])))
        carried = known & np.array([np.ones(n, bool) if b[2] is None else np.asarray(b[2], float) > 0.5
                                    for b in batch])
        ends = p[:, None, :] + np.einsum("bij,nj->bni", quat_to_matrix(q), self.attach)
        tension = np.array([r["tension"] for r in rows], float)
        strips = np.stack([ends, quad_p], axis=2)[carried]  # (cables shown, 2, 3)
        send("world/cables", times, rr.LineStrips3D.columns(
            strips=strips, colors=tension_rgb(tension[carried], self.top_n),
            radii=np.full(len(strips), 0.025)).partition(carried.sum(axis=1)))
        d = np.array([r["desired_dir"] for r in rows], float)
        ghost = carried & np.isfinite(d).all(axis=2)
        k = int(ghost.sum())
        send("world/ghosts", times, rr.Points3D.columns(
            positions=(ends + self.length * d)[ghost], radii=np.full(k, 0.2),
            colors=np.tile(GHOST_RGBA, (k, 1))).partition(ghost.sum(axis=1)))
        ref = np.array([r["payload_ref"] for r in rows], float)
        has = np.isfinite(ref).all(axis=1)
        if has.any():
            send("world/reference_now", [rr.TimeColumn(TIMELINE, duration=t[has])], rr.Points3D.columns(
                positions=ref[has], radii=np.full(int(has.sum()), 0.12)))
        self._error_plot(t, p, ref, [b[1] for b in batch])
        prev = np.vstack([p[:1] if self._prev is None else self._prev[None], p[:-1]])
        self._prev = p[-1].copy()
        send("world/trail", times, rr.LineStrips3D.columns(
            strips=np.stack([prev, p], axis=1), colors=np.tile(TRAIL_RGB, (len(t), 1)),
            radii=np.full(len(t), 0.02)))
        if self.gusts is not None:
            f = self.gusts.sample(t).reshape(len(t), -1, 6)[:, :, :3]  # force xyz of payload, then vehicles
            at = np.concatenate([p[:, None, :], quad_p], axis=1)
            on = np.isfinite(at).all(axis=2) & (np.abs(f).sum(axis=2) > 0)
            send("world/gusts", times, rr.Arrows3D.columns(
                origins=at[on], vectors=f[on] * GUST_M_PER_N,
                colors=np.tile(GUST_RGB, (int(on.sum()), 1))).partition(on.sum(axis=1)))
        send("plots/tension", times,
             rr.Scalars.columns(scalars=np.nan_to_num(tension).ravel()).partition([n] * len(t)))
        gains = np.array([np.ravel(r["gains_payload"]) for r in rows], float)
        if np.isfinite(gains).all():
            send("plots/gains", times, rr.Scalars.columns(scalars=gains.ravel()).partition([6] * len(t)))
        for (_, phase, _, link), tk in zip(batch, t, strict=True):
            text = f"**phase** {phase or 'flying'}" + (f"  \n**link** {link}" if link else "")
            if text != self._status:
                self.rec.set_time(TIMELINE, duration=tk)
                self._show_status(text)

    def _error_plot(self, t, p, ref, phases) -> None:
        """|reference - payload| and its running RMS over the rows flown on the reference
        (RMS_PHASES), where the station sent a reference."""
        has = np.isfinite(ref).all(axis=1)
        if not has.any():
            return
        err = np.linalg.norm(ref - p, axis=1)
        rms = np.full(len(t), np.nan)
        for k in np.flatnonzero(has):
            if (phases[k] or "flying") in RMS_PHASES:
                self._sq += err[k] * err[k]
                self._rms_rows += 1
            if self._rms_rows:
                rms[k] = np.sqrt(self._sq / self._rms_rows)
        vals = np.stack([err, rms], axis=1)[has]
        self.rec.send_columns("plots/error", [rr.TimeColumn(TIMELINE, duration=t[has])],
                              rr.Scalars.columns(scalars=vals.ravel()).partition([2] * int(has.sum())))

    def say(self, line: str) -> None:
        """A line under the current status (``nothing heard for 3 s``), at the last frame's time."""
        self._show_status((self._status or "").split("  \n**note**")[0] + f"  \n**note** {line}")

    def _show_status(self, text: str) -> None:
        if text != self._status:
            self._status = text
            self.rec.log("status", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))


def _xyzw(q: np.ndarray) -> np.ndarray:
    """(B, 4) x, y, z, w of (B, 4) w, x, y, z quaternions (Rerun's order); identity where unknown."""
    out = np.asarray(q, float)[:, [1, 2, 3, 0]].copy()
    out[~np.isfinite(out).all(axis=1)] = (0.0, 0.0, 0.0, 1.0)
    return out
