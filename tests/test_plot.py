"""`quadlift plot`: figures 3-12 from a synthetic run folder, --compare, clear errors."""

import json

import numpy as np
import pytest

from quadlift.cli import main
from quadlift.plots import FIGURES

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_run(folder, controller="asm", k=300, n=4, seed=0, summary=True):
    """A small flight.npz with every schema array (see quadlift.flightlog) + summary.json."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 100.0, k)
    ref = np.stack([1.2 * np.sin(0.2 * np.pi * t), 4.2 * np.cos(0.1 * np.pi * t),
                    np.full(k, 15.0)], axis=1)
    decay = np.exp(-t / 8.0)[:, None]
    err = decay * np.array([1.0, -2.0, 10.0]) + 0.05 * rng.standard_normal((k, 3))
    pos = ref - err
    ang = np.radians(25.0)
    d_roll = np.array([ang, ang, -ang, -ang])[:n]
    d_pitch = np.array([ang, -ang, -ang, ang])[:n]
    offs = np.stack([np.sin(d_pitch), -np.sin(d_roll), np.full(n, 0.9)], axis=1) * 3.0
    quad = pos[:, None, :] + offs[None] + 0.02 * rng.standard_normal((k, n, 3))
    wiggle = 0.1 * np.sin(t)[:, None] * decay
    tension = np.where(t[:, None] < 60.0, 35.0, 8.0) + rng.standard_normal((k, n))
    gains = np.cumsum(np.abs(rng.standard_normal((k, 2, 3))), axis=0) * 0.01 + 0.1
    arrays = {
        "t": t,
        "payload_pos": pos,
        "payload_ref": ref,
        "payload_err": err,
        "payload_euler": np.radians(2.0) * rng.standard_normal((k, 3)),
        "quad_pos": quad,
        "cable_roll": d_roll[None] + wiggle,
        "cable_pitch": d_pitch[None] - wiggle,
        "tension": tension,
        "tension_d": tension + rng.standard_normal((k, n)),
        "rotor_mean": 400.0 + 10.0 * rng.standard_normal((k, n)),
        "force_cmd": rng.standard_normal((k, 3)),
        "gains_payload": gains,
        "gains_formation": np.repeat(gains[:, None], n, axis=1) * (1 + np.arange(n))[None, :, None, None],
        "gains_attitude": np.repeat(gains[:, None], n, axis=1) * 0.5,
        "fast_t": t,
        "fast_payload_pos": pos,
        "desired_roll": d_roll,
        "desired_pitch": d_pitch,
        "schema_version": np.array(1),
    }
    folder.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(folder / "flight.npz", **arrays)
    if summary:
        s = {"controller": controller, "mission": "paper", "duration_s": 100.0, "finite": True,
             "windows": [{"name": "before", "t0": 10.0, "t1": 60.0,
                          "rms_m": {"x": 0.1, "y": 0.1, "z": 0.2, "norm": 0.25, "samples": 10}},
                         {"name": "after", "t0": 70.0, "t1": 100.0,
                          "rms_m": {"x": 0.1, "y": 0.1, "z": 0.1, "norm": 0.17, "samples": 10}}],
             "events": [{"t_s": 60.0, "payload_mass_kg": 3.0}]}
        (folder / "summary.json").write_text(json.dumps(s))
    return folder


def assert_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), path
    assert len(data) > 10_000, (path, len(data))


def test_plot_writes_every_figure(tmp_path, capsys):
    run = write_run(tmp_path / "run")
    assert main(["plot", str(run)]) == 0
    out = capsys.readouterr().out.split()
    assert len(FIGURES) == 10
    for name in FIGURES:
        assert_png(run / "figures" / name)
        assert str(run / "figures" / name) in out


def test_the_figures_draw_the_logged_quantities(tmp_path, monkeypatch):
    """What is drawn, not only that a file exists: fig. 3's magnitude line and its window RMS
    marks, fig. 7's tension of every cable, from the run's own arrays."""
    import quadlift.plots as plots

    drawn = {}
    save = plots._save
    monkeypatch.setattr(plots, "_save",
                        lambda fig, path: drawn.setdefault(path.name, fig) and save(fig, path))
    run = write_run(tmp_path / "run")
    assert main(["plot", str(run)]) == 0
    d = np.load(run / "flight.npz")
    t, mag = d["t"], np.linalg.norm(d["payload_err"], axis=1)
    ax_mag = drawn["fig03_error.png"].axes[3]
    (line,) = [ln for ln in ax_mag.get_lines() if ln.get_label() == "$|e|$"]
    np.testing.assert_allclose(line.get_ydata(), mag)
    sel = (t >= 10.0) & (t <= 60.0)
    rms = float(np.sqrt(np.mean(mag[sel] ** 2)))
    assert any(a.get_text() == f"before RMS {rms:.3g} m" for a in ax_mag.texts)
    lo, hi = ax_mag.get_ylim()
    assert lo <= 0.0 < mag[t >= 10.0].max() <= hi  # the windows' errors are in view
    ax_t = drawn["fig07_tensions.png"].axes[0]
    lines = [ln for ln in ax_t.get_lines() if ln.get_label().startswith("cable")]
    assert [ln.get_label() for ln in lines] == ["cable 1", "cable 2", "cable 3", "cable 4"]
    for i, ln in enumerate(lines):
        np.testing.assert_allclose(ln.get_ydata(), d["tension"][:, i])


def test_plot_out_and_compare(tmp_path, capsys):
    a = write_run(tmp_path / "asm", "asm")
    b = write_run(tmp_path / "sm", "sm", seed=1)
    c = write_run(tmp_path / "fl", "fl", seed=2, summary=False)  # no summary: still plots
    figs = tmp_path / "figs"
    assert main(["plot", str(a), "--out", str(figs), "--compare", str(b), str(c)]) == 0
    for name in (*FIGURES, "fig03_compare.png"):
        assert_png(figs / name)
    assert "no summary.json" not in capsys.readouterr().err  # only DIR's summary is reported


def test_plot_missing_dir(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["plot", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert str(missing) in err


@pytest.mark.parametrize("where", ["dir", "compare"])
def test_plot_missing_flight_log(tmp_path, capsys, where):
    empty = tmp_path / "empty"
    empty.mkdir()
    good = write_run(tmp_path / "good")
    argv = ["plot", str(empty)] if where == "dir" else ["plot", str(good), "--compare", str(empty)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(empty / "flight.npz") in err
    assert not (good / "figures").exists()  # validated before drawing anything


def test_plot_rejects_a_foreign_npz(tmp_path, capsys):
    folder = tmp_path / "foreign"
    folder.mkdir()
    np.savez(folder / "flight.npz", t=np.arange(5.0))
    assert main(["plot", str(folder)]) == 2
    assert "missing arrays" in capsys.readouterr().err


def test_plot_diverged_tail(tmp_path):
    """A run that went non-finite: inf/NaN samples become gaps, rows without a time are dropped."""
    run = write_run(tmp_path / "diverged", "fl")
    d = dict(np.load(run / "flight.npz"))
    for v in d.values():
        if v.ndim and v.shape[0] == 300 and v.dtype.kind == "f":
            v[240:] = np.nan
            v[239] = np.inf
    d["t"][240:] = np.linspace(80.0, 100.0, 60)  # finite times with non-finite data ...
    d["t"][-1] = np.nan  # ... and one row without a time
    np.savez(run / "flight.npz", **d)
    assert main(["plot", str(run)]) == 0
    for name in FIGURES:
        assert_png(run / "figures" / name)
