"""Figures 3-12 of the paper from one run folder (``flight.npz`` + ``summary.json``).

Everything here draws with the object-oriented matplotlib API on an Agg canvas
(no pyplot, no global backend switch), and matplotlib is imported only when a
figure is drawn, so importing this module is cheap. The entry points are
:func:`load_run`, :func:`write_figures` and :func:`write_compare`; each ``fig*``
function takes a :class:`Run` and an output path and writes one PNG.

Time plots shade the evaluation windows (``summary["windows"]``) and mark the
payload mass change(s) with a vertical line when the summary lists them under
``"events"`` (a list of ``{"t_s": ...}`` / ``{"t": ...}`` dicts or plain numbers);
without that key no mark is drawn.
"""

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DPI = 110
#: Arrays a flight.npz must hold to be plotted (see quadlift.flightlog).
REQUIRED = ("t", "payload_pos", "payload_err", "payload_euler", "quad_pos", "cable_roll",
            "cable_pitch", "tension", "tension_d", "rotor_mean", "gains_payload",
            "gains_formation", "gains_attitude", "desired_roll", "desired_pitch")
#: Each REQUIRED array's shape after its K rows ("n": one per vehicle); desired_roll and
#: desired_pitch are (N,), without rows.
SHAPES = {"t": (), "payload_pos": (3,), "payload_err": (3,), "payload_euler": (3,), "quad_pos": ("n", 3),
          "cable_roll": ("n",), "cable_pitch": ("n",), "tension": ("n",), "tension_d": ("n",),
          "rotor_mean": ("n",), "gains_payload": (2, 3), "gains_formation": ("n", 2, 3),
          "gains_attitude": ("n", 2, 3)}
AXIS_COLORS = ("tab:red", "tab:green", "tab:blue")  # x y z (and roll pitch yaw)
WINDOW_COLORS = ("tab:olive", "tab:cyan", "tab:purple", "tab:brown")
EVENT_COLOR = "black"
#: Per-row arrays drawn when present: the commanded desired cable angles (the tilting formation).
OPTIONAL = ("cable_roll_d", "cable_pitch_d")
FIGURES = ("fig03_error.png", "fig04_cable_angles.png", "fig05_trajectory3d.png",
           "fig06_payload_attitude.png", "fig07_tensions.png", "fig08_tension_error.png",
           "fig09_rotor_speed.png", "fig10_gains_payload.png", "fig11_gains_formation.png",
           "fig12_gains_attitude.png")


class PlotError(ValueError):
    """A run folder that cannot be plotted (missing or malformed files)."""


@dataclass
class Run:
    """One run folder: its log arrays and its summary (empty dict when absent)."""

    path: Path
    data: dict
    summary: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.data["quad_pos"].shape[1]

    @property
    def t(self) -> np.ndarray:
        return self.data["t"]

    @property
    def label(self) -> str:
        c = self.summary.get("controller")
        return str(c).upper() if c else self.path.name

    @property
    def windows(self) -> list[tuple[str, float, float]]:
        out = []
        for w in self.summary.get("windows") or []:
            try:
                out.append((str(w.get("name", "")), float(w["t0"]), float(w["t1"])))
            except (KeyError, TypeError, ValueError, AttributeError):
                continue
        return out

    @property
    def events(self) -> list[float]:
        out = []
        for e in self.summary.get("events") or []:
            v = e.get("t_s", e.get("t")) if isinstance(e, dict) else e
            try:
                out.append(float(v))
            except (TypeError, ValueError):
                continue
        return out


def load_run(folder) -> Run:
    """Read ``folder/flight.npz`` (required) and ``folder/summary.json`` (optional)."""
    folder = Path(folder)
    npz = log_path(folder)
    data = read_log(npz)
    k = data["t"].shape[0]
    for name in REQUIRED:
        if data[name].dtype.kind == "f":
            data[name] = np.where(np.isfinite(data[name]), data[name], np.nan)  # a diverged tail: gaps
    n = data["quad_pos"].shape[1]
    for name in OPTIONAL:  # per-row arrays of newer logs: used if they fit, else ignored
        if name in data:
            if data[name].shape == (k, n) and data[name].dtype.kind == "f":
                data[name] = np.where(np.isfinite(data[name]), data[name], np.nan)
            else:
                del data[name]
    keep = np.isfinite(data["t"])
    if keep.sum() < 2:
        raise PlotError(f"{npz}: fewer than 2 log rows with a finite time, nothing to plot")
    if not keep.all():
        for name in REQUIRED + tuple(o for o in OPTIONAL if o in data):
            if name not in ("desired_roll", "desired_pitch"):
                data[name] = data[name][keep]
    sj = folder / "summary.json"
    return Run(folder, data, read_summary(sj) if sj.is_file() else {})


def log_path(folder: Path) -> Path:
    """``folder/flight.npz``, or a PlotError saying which of the two is missing."""
    if not folder.exists():
        raise PlotError(f"run folder not found: {folder}")
    if not folder.is_dir():
        raise PlotError(f"not a run folder (not a directory): {folder}")
    npz = folder / "flight.npz"
    if not npz.is_file():
        raise PlotError(f"no flight log in the run folder: {npz} not found "
                        "(write one with `quadlift run --out DIR`)")
    return npz


def read_log(npz: Path) -> dict:
    """The arrays of a flight.npz, as written: every REQUIRED one there, numeric, of its schema's
    shape (quadlift.flightlog), at least 2 rows. A file that is not such a log is a PlotError
    naming the file and the array, not a failure deep in a figure."""
    if not zipfile.is_zipfile(npz):
        raise PlotError(f"{npz}: not a .npz flight log (not a zip archive; write one with "
                        "`quadlift run --out DIR`)")
    try:
        with np.load(npz, allow_pickle=False) as z:
            data = {k: np.asarray(z[k]) for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError ...
        raise PlotError(f"cannot read {npz}: {e}") from e
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise PlotError(f"{npz}: missing arrays {', '.join(missing)} (not a quadlift flight log?)")
    t, quad = data["t"], data["quad_pos"]
    k = t.shape[0] if t.ndim == 1 else "K"
    n = quad.shape[1] if quad.ndim == 3 else "N"
    for name in REQUIRED:
        a = data[name]
        want = (n,) if name in ("desired_roll", "desired_pitch") else (
            k, *(n if d == "n" else d for d in SHAPES[name]))
        if a.dtype.kind not in "fiu" or a.shape != want:
            shape = str(want).replace("'", "")  # (300, N, 3): K and N when t or quad_pos is wrong
            raise PlotError(f"{npz}: {name}: got a {a.dtype} array of shape {a.shape}; must be numbers "
                            f"of shape {shape} (not a quadlift flight log?)")
    if k < 2:
        raise PlotError(f"{npz}: only {k} log row(s), nothing to plot")
    return data


def read_summary(sj: Path) -> dict:
    """A run's summary.json: a JSON object whose ``windows`` and ``events``, if given, are lists."""
    try:
        summary = json.loads(sj.read_text())
    except (OSError, ValueError) as e:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise PlotError(f"cannot read {sj}: {e}") from e
    if not isinstance(summary, dict):
        raise PlotError(f"{sj}: expected a JSON object")
    for key in ("windows", "events"):
        if not isinstance(summary.get(key, []), list):
            raise PlotError(f"{sj}: {key}: got {json.dumps(summary[key])}; must be a list")
    return summary


# --------------------------------------------------------------------------------------
# drawing helpers


def _new_figure(size):
    """An empty figure on its own Agg canvas (no pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _figure(nrows=1, ncols=1, size=(9.0, 6.0), sharex=True, **kw):
    fig = _new_figure(size)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False, **kw)
    return fig, axes


def _fig_legend(fig, axes, ncols=None) -> None:
    """One legend below the panels with every distinct label of ``axes``."""
    seen = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", fontsize=8,
                   ncols=ncols or min(len(seen), 7), frameon=False)


def _vehicle_color(i: int) -> str:
    return f"C{i % 10}"


def _decorate(run: Run, ax, windows=True, events=True, legend_marks=False) -> None:
    """Grid, shaded evaluation windows and event lines on a time axis."""
    _time_axis(ax, run.t, run.windows if windows else (), run.events if events else (), legend_marks)


def _time_axis(ax, t, windows, events, legend_marks=False) -> None:
    """Grid, ``windows`` ((name, t0, t1) shaded) and ``events`` (times, dotted) over ``t``."""
    ax.grid(True, alpha=0.35)
    for j, (name, t0, t1) in enumerate(windows):
        ax.axvspan(t0, t1, color=WINDOW_COLORS[j % len(WINDOW_COLORS)], alpha=0.10, lw=0,
                   label=f"window '{name}' {t0:g}-{t1:g} s" if legend_marks else None)
    for j, te in enumerate(events):
        ax.axvline(te, color=EVENT_COLOR, ls=":", lw=1.2,
                   label=(f"payload mass change t = {te:g} s" if j == 0 else None)
                   if legend_marks else None)
    ax.set_xlim(t[0], t[-1])


def _title(run: Run, what: str) -> str:
    return f"{what} ({run.label}, {run.path.name})"


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _robust_limits(ax, values, t, t_from, extra=(), pad=0.15, ratio=3.0) -> bool:
    """Clip the y range to the rows at ``t >= t_from`` (plus ``extra`` values) when the
    whole range is over ``ratio`` times wider, so a start-up spike does not flatten the
    rest; notes the clipping on the axes. ``values`` is (K,) or (K, N). True if clipped."""
    values = np.asarray(values)
    every = np.concatenate([values.ravel(), np.ravel(extra)])
    late = np.concatenate([values[t >= t_from].ravel(), np.ravel(extra)])
    every, late = every[np.isfinite(every)], late[np.isfinite(late)]
    if late.size == 0 or t_from <= t[0]:
        return False
    lo, hi = float(late.min()), float(late.max())
    span = hi - lo or max(abs(hi), 1e-3)
    if float(every.max() - every.min()) <= ratio * span:
        return False
    ax.set_ylim(lo - pad * span, hi + pad * span)
    ax.text(0.005, 0.02, f"y range from t >= {t_from:g} s (start-up clipped)", transform=ax.transAxes,
            fontsize=7, color="0.35", ha="left", va="bottom")
    return True


# --------------------------------------------------------------------------------------
# figures


def fig03_error(run: Run, path: Path) -> Path:
    """Payload tracking error x, y, z and magnitude, windows shaded."""
    t, e = run.t, run.data["payload_err"]
    mag = np.linalg.norm(e, axis=1)
    start = run.windows[0][1] if run.windows else t[0]
    fig, axes = _figure(4, 1, size=(9.0, 8.0))
    labels = ("x", "y", "z")
    for j in range(3):
        ax = axes[j, 0]
        ax.plot(t, e[:, j], color=AXIS_COLORS[j], lw=1.0, label=f"$e_{labels[j]}$")
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.set_ylabel(f"$e_{labels[j]}$ (m)")
        _decorate(run, ax, legend_marks=(j == 0))
        _robust_limits(ax, e[:, j], t, start)
    ax = axes[3, 0]
    ax.plot(t, mag, color="k", lw=1.0, label="$|e|$")
    for name, t0, t1 in run.windows:
        sel = (t >= t0) & (t <= t1)
        if sel.any():
            rms = float(np.sqrt(np.mean(mag[sel] ** 2)))
            ax.hlines(rms, t0, t1, color="tab:orange", lw=1.8, ls="--")
            ax.annotate(f"{name} RMS {rms:.3g} m", (0.5 * (t0 + t1), rms), textcoords="offset points",
                        xytext=(0, 4), ha="center", fontsize=8, color="tab:orange")
    ax.set_ylabel("$|e|$ (m)")
    ax.set_xlabel("time (s)")
    _decorate(run, ax)
    _robust_limits(ax, mag, t, start, extra=[0.0])
    _fig_legend(fig, axes)
    fig.suptitle(_title(run, "Payload tracking error (reference minus position)"))
    return _save(fig, path)


def fig04_cable_angles(run: Run, path: Path) -> Path:
    """Measured cable roll and pitch of each cable (solid) vs desired (dashed).

    Desired: the angles commanded each row (``cable_roll_d``/``cable_pitch_d``: the tilting
    formation turns them) when the log has them, else the mission's static ones.
    """
    t = run.t
    fig, axes = _figure(2, 1, size=(9.0, 6.5))
    for row, (key, dkey, name) in enumerate((("cable_roll", "desired_roll", r"roll $\phi_C$"),
                                             ("cable_pitch", "desired_pitch", r"pitch $\theta_C$"))):
        ax = axes[row, 0]
        meas = np.degrees(run.data[key])
        commanded = key + "_d" in run.data  # per row (a tilting formation), else the static angles
        des = np.degrees(run.data[key + "_d"] if commanded
                         else np.broadcast_to(run.data[dkey], (run.n,)))
        for i in range(run.n):
            c = _vehicle_color(i)
            ax.plot(t, meas[:, i], color=c, lw=1.0, label=f"cable {i + 1}")
            if commanded:
                ax.plot(t, des[:, i], color=c, ls="--", lw=1.2)
            else:
                ax.axhline(des[i], color=c, ls="--", lw=1.2)
        ax.plot([], [], color="0.3", ls="--", lw=1.2, label="desired (cable's color)")
        ax.set_ylabel(f"cable {name} (deg)")
        _decorate(run, ax)
        start = run.windows[0][1] if run.windows else t[0]
        _robust_limits(ax, meas, t, start, extra=des)
    axes[-1, 0].set_xlabel("time (s)")
    _fig_legend(fig, axes)
    fig.suptitle(_title(run, "Cable angles, measured (solid) vs desired (dashed)"))
    return _save(fig, path)


def _snapshot_rows(t: np.ndarray, every_s: float = 10.0) -> list[int]:
    rows = []
    for ts in np.arange(np.ceil(t[0] / every_s) * every_s, t[-1] + 1e-9, every_s):
        rows.append(int(np.argmin(np.abs(t - ts))))
    if not rows or rows[-1] != len(t) - 1:
        rows.append(len(t) - 1)
    return sorted(set(rows))


def fig05_trajectory3d(run: Run, path: Path) -> Path:
    """3-D payload trajectory vs reference, formation drawn every 10 s; top view beside it."""
    p = run.data["payload_pos"]
    ref = p + run.data["payload_err"]
    q = run.data["quad_pos"]
    snaps = [k for k in _snapshot_rows(run.t) if np.isfinite(p[k]).all() and np.isfinite(q[k]).all()]
    fig = _new_figure((13.0, 6.8))
    gs = fig.add_gridspec(1, 3, width_ratios=(1.15, 0.06, 1.0))  # a gap for the z label
    ax = fig.add_subplot(gs[0, 0], projection="3d")
    top = fig.add_subplot(gs[0, 2])
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="tab:orange", ls="--", lw=1.4, label="reference")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="k", lw=1.0, label="payload")
    top.plot(ref[:, 0], ref[:, 1], color="tab:orange", ls="--", lw=1.4, label="reference")
    top.plot(p[:, 0], p[:, 1], color="k", lw=0.8, label="payload")
    for n_k, k in enumerate(snaps):
        for i in range(run.n):
            c = _vehicle_color(i)
            lab = f"quadrotor {i + 1}" if n_k == 0 else None
            ax.plot(*zip(p[k], q[k, i], strict=True), color=c, lw=0.8, alpha=0.8)
            ax.scatter(*q[k, i], color=c, s=14, depthshade=False, label=lab)
            top.plot(*zip(p[k, :2], q[k, i, :2], strict=True), color=c, lw=0.7, alpha=0.7)
            top.scatter(*q[k, i, :2], color=c, s=14, label=lab, zorder=3)
        ring = np.vstack([q[k], q[k, :1]])
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="0.6", lw=0.6)
        top.plot(ring[:, 0], ring[:, 1], color="0.6", lw=0.6)
        ax.scatter(*p[k], color="k", marker="s", s=16, depthshade=False)
        top.scatter(*p[k, :2], color="k", marker="s", s=14, zorder=3)
        ax.text(*(q[k].max(axis=0) + [0, 0, 0.3]), f"{run.t[k]:.0f} s", fontsize=7, color="0.3")
    pts = np.vstack([p, q.reshape(-1, 3), ref])
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        mid, half = 0.5 * (lo + hi), 0.5 * max(hi[0] - lo[0], hi[1] - lo[1], 1e-3) * 1.05
        ax.set_xlim(mid[0] - half, mid[0] + half)  # x and y to one scale; z to its own
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(min(lo[2], 0.0), hi[2] + 0.02 * (hi[2] - lo[2]))
        ax.set_box_aspect((1.0, 1.0, 0.9))
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)", labelpad=6)
    ax.set_title("3-D view (formation every 10 s, grey: quadrotor ring)", fontsize=10)
    top.set_aspect("equal", adjustable="datalim")
    top.grid(True, alpha=0.35)
    top.set_xlabel("x east (m)")
    top.set_ylabel("y north (m)")
    top.set_title("top view", fontsize=10)
    top.legend(loc="upper left", fontsize=8, bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(_title(run, "Payload trajectory vs reference, with the formation"))
    return _save(fig, path)


def fig06_payload_attitude(run: Run, path: Path) -> Path:
    """Payload roll, pitch, yaw in degrees."""
    t = run.t
    eul = np.degrees(run.data["payload_euler"])
    fig, axes = _figure(3, 1, size=(9.0, 7.0))
    for j, name in enumerate(("roll", "pitch", "yaw")):
        ax = axes[j, 0]
        ax.plot(t, eul[:, j], color=AXIS_COLORS[j], lw=1.0, label=name)
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.set_ylabel(f"{name} (deg)")
        _decorate(run, ax, legend_marks=(j == 0))
    axes[-1, 0].set_xlabel("time (s)")
    _fig_legend(fig, axes)
    fig.suptitle(_title(run, "Payload attitude"))
    return _save(fig, path)


def _per_vehicle(run: Run, path: Path, values, ylabel: str, title: str, what: str,
                 zero_line=False) -> Path:
    t = run.t
    fig, axes = _figure(1, 1, size=(9.0, 4.8))
    ax = axes[0, 0]
    for i in range(run.n):
        ax.plot(t, values[:, i], color=_vehicle_color(i), lw=1.0, label=f"{what} {i + 1}")
    if zero_line:
        ax.axhline(0.0, color="0.4", lw=0.6)
    _decorate(run, ax, legend_marks=True)
    start = run.windows[0][1] if run.windows else t[0]
    _robust_limits(ax, values, t, start)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    _fig_legend(fig, axes)
    ax.set_title(_title(run, title))
    return _save(fig, path)


def fig07_tensions(run: Run, path: Path) -> Path:
    return _per_vehicle(run, path, run.data["tension"], "tension (N)", "Cable tensions", "cable")


def fig08_tension_error(run: Run, path: Path) -> Path:
    return _per_vehicle(run, path, run.data["tension_d"] - run.data["tension"],
                        r"$T_d - T$ (N)", "Tension error, desired minus actual", "cable",
                        zero_line=True)


def fig09_rotor_speed(run: Run, path: Path) -> Path:
    return _per_vehicle(run, path, run.data["rotor_mean"], "mean rotor speed (rad/s)",
                        "Mean rotor speed of each quadrotor", "quadrotor")


def fig10_gains_payload(run: Run, path: Path) -> Path:
    """Payload-loop adaptive gains q^ and k^ per axis."""
    t, g = run.t, run.data["gains_payload"]
    fig, axes = _figure(2, 1, size=(9.0, 6.0))
    for row, name in enumerate((r"$\hat q$", r"$\hat k$")):
        ax = axes[row, 0]
        for j, a in enumerate("xyz"):
            ax.plot(t, g[:, row, j], color=AXIS_COLORS[j], lw=1.2, label=f"{a}")
        ax.set_ylabel(f"{name} (payload loop)")
        _decorate(run, ax, legend_marks=(row == 0))
    axes[-1, 0].set_xlabel("time (s)")
    _fig_legend(fig, axes)
    fig.suptitle(_title(run, "Adaptive gains of the payload position loop"))
    return _save(fig, path)


def _gains_grid(run: Run, path: Path, key: str, axis_names, loop: str) -> Path:
    t, g = run.t, run.data[key]
    fig, axes = _figure(2, 3, size=(12.0, 6.5))
    for row, name in enumerate((r"$\hat q$", r"$\hat k$")):
        for j, a in enumerate(axis_names):
            ax = axes[row, j]
            for i in range(run.n):
                ax.plot(t, g[:, i, row, j], color=_vehicle_color(i), lw=1.1,
                        label=f"quadrotor {i + 1}")
            ax.set_title(f"{name}, {a}", fontsize=10)
            _decorate(run, ax, legend_marks=(row == 0 and j == 0))
            if j == 0:
                ax.set_ylabel(name)
            if row == 1:
                ax.set_xlabel("time (s)")
    _fig_legend(fig, axes)
    fig.suptitle(_title(run, f"Adaptive gains of the {loop} loop, one line per quadrotor"))
    return _save(fig, path)


def fig11_gains_formation(run: Run, path: Path) -> Path:
    return _gains_grid(run, path, "gains_formation", ("x", "y", "z"), "formation")


def fig12_gains_attitude(run: Run, path: Path) -> Path:
    return _gains_grid(run, path, "gains_attitude", ("roll", "pitch", "yaw"), "attitude")


DRAW = {
    "fig03_error.png": fig03_error,
    "fig04_cable_angles.png": fig04_cable_angles,
    "fig05_trajectory3d.png": fig05_trajectory3d,
    "fig06_payload_attitude.png": fig06_payload_attitude,
    "fig07_tensions.png": fig07_tensions,
    "fig08_tension_error.png": fig08_tension_error,
    "fig09_rotor_speed.png": fig09_rotor_speed,
    "fig10_gains_payload.png": fig10_gains_payload,
    "fig11_gains_formation.png": fig11_gains_formation,
    "fig12_gains_attitude.png": fig12_gains_attitude,
}


def write_figures(run: Run, out) -> list[Path]:
    """Figures 3-12 of one run into folder ``out`` (created); returns the written paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return [DRAW[name](run, out / name) for name in FIGURES]


def write_compare(runs: list[Run], out) -> Path:
    """fig03_compare.png: payload error magnitude of several runs on one log-scale axis."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    labels = [r.label for r in runs]
    fig, axes = _figure(1, 1, size=(9.0, 5.0))
    ax = axes[0, 0]
    lo = np.inf
    for i, r in enumerate(runs):
        label = labels[i] if labels.count(labels[i]) == 1 else f"{labels[i]} ({r.path.name})"
        mag = np.linalg.norm(r.data["payload_err"], axis=1)
        pos = mag[np.isfinite(mag) & (mag > 0)]
        if pos.size:
            lo = min(lo, float(pos.min()))
        rms = [w["rms_m"]["norm"] for w in r.summary.get("windows") or []
               if isinstance(w, dict) and isinstance(w.get("rms_m"), dict)
               and isinstance(w["rms_m"].get("norm"), int | float)]
        if rms:
            label += " (window RMS " + ", ".join(f"{v:.3g}" for v in rms) + " m)"
        ax.plot(r.t, np.where(mag > 0, mag, np.nan), color=f"C{i % 10}", lw=1.0, label=label)
    ax.set_yscale("log")
    if np.isfinite(lo):
        ax.set_ylim(bottom=max(lo, 1e-4))
    _decorate(runs[0], ax, legend_marks=True)
    ax.set_xlim(min(r.t[0] for r in runs), max(r.t[-1] for r in runs))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("$|e|$ payload error magnitude (m, log scale)")
    _fig_legend(fig, axes, ncols=2)
    ax.set_title("Payload tracking error: " + " vs ".join(labels))
    return _save(fig, out / "fig03_compare.png")


def write_demand_figure(d: dict, title: str, windows, events, path) -> Path:
    """``quadlift demand --plot``: the exact-knowledge tensions, the tilt and the vehicles'
    acceleration that the gusts demand (``d`` from ``quadlift.feasibility.demand_series``;
    ``windows`` as (name, t0, t1), ``events`` as times)."""
    t = d["t"]
    fig, axes = _figure(3, 1, size=(10.0, 8.5))
    ax = axes[0, 0]
    for i in range(d["tensions_fixed"].shape[1]):
        ax.plot(t, d["tensions_fixed"][:, i], lw=0.8, color=_vehicle_color(i),
                label=f"cable {i + 1}, fixed square")
    ax.plot(t, d["tensions_tilted"].mean(axis=1), lw=1.2, color="black", ls="--",
            label="tilting formation (mean of the four)")
    slack = d["slack_fixed"]
    if slack.any():
        ax.fill_between(t, 0, 1, where=slack, transform=ax.get_xaxis_transform(), color="tab:red",
                        alpha=0.25, lw=0, label="a cable must be slack (fixed square)")
    ax.axhline(d["tension_bounds_n"][0], color="grey", lw=0.8, ls=":", label="tension floor")
    ax.set_ylabel("exact-knowledge tension (N)")
    ax.set_title(title)
    ax = axes[1, 0]
    ax.plot(t, d["tilt_deg"], lw=0.9, color="tab:blue", label="tilt of the needed cable force")
    ax.axhline(d["tilt_max_deg"], color="tab:orange", lw=1.0, ls="--", label="formation tilt bound")
    ax.set_ylabel("tilt (deg)")
    ax = axes[2, 0]
    acc = d["rel_acc"]
    ax.plot(t, acc, lw=0.8, color="tab:purple", label="vehicle acceleration relative to the payload")
    ax.axhline(d["acc_limit"], color="tab:red", lw=1.0, ls="--", label="g tan(max tilt)")
    finite = acc[np.isfinite(acc)]
    if finite.size:
        ax.set_ylim(0.0, max(1.5 * d["acc_limit"], 1.2 * float(np.percentile(finite, 99.5))))
    ax.set_ylabel("turning with the force (m/s$^2$)")
    ax.set_xlabel("time (s)")
    for a in axes[:, 0]:
        _time_axis(a, t, windows, events, legend_marks=a is axes[0, 0])
    _fig_legend(fig, axes, ncols=4)
    return _save(fig, Path(path))
