"""quadlift view: recordings read back with Rerun's own library, the station's Zenoh rows,
replays, bad input, and the live viewer under a virtual screen (docs/VIEW.md)."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun as rr
from quadlift.mavlink_bridge import station_wire

from quadlift.commands.run import mission_for
from quadlift.view.scene import SLACK_RGB, hover_tension, tension_rgb
from tests.sitl_proc import ROOT, SitlProc
from tests.test_gcs import ENV, fly
from tests.test_gcs_operation import short_lift
from tests.test_plot import write_run


def chunks_of(path):
    """{entity path: [non-static chunks]} of an .rrd file, read with Rerun's reader."""
    out = {}
    for ch in rr.chunk.RrdReader(str(path)).stream().to_chunks():
        out.setdefault(ch.entity_path, []).append(ch)
    return out


def column(chunks, name):
    """(sim times in s, the column's per-row values), over the entity's non-static chunks."""
    t, v = [], []
    for ch in chunks:
        if ch.is_static:
            continue
        rb = ch.to_record_batch()
        t += [x.total_seconds() for x in rb.column("sim").to_pylist()]
        v += rb.column(name).to_pylist()
    order = np.argsort(t, kind="stable")
    return np.asarray(t)[order], [v[k] for k in order]


def rgb(packed: int) -> tuple:
    """Rerun's colours are packed 0xRRGGBBAA."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def test_a_station_row_survives_the_wire_and_bad_records_are_refused():
    n = 4
    row = {name: np.random.default_rng(1).normal(size=tuple(n if d == "n" else d for d in shape))
           for name, shape in station_wire.COLUMNS if name != "active"}
    row["t"], row["ref_t"] = 12.34, 10.0
    data = station_wire.encode_row(row, "route", [1.0, 0.0, 1.0, 1.0])
    got, phase = station_wire.decode_row(data)
    assert phase == "route" and list(got["active"]) == [1.0, 0.0, 1.0, 1.0]
    for name, _ in station_wire.COLUMNS:
        if name != "active":
            np.testing.assert_array_equal(got[name], row[name])
    assert station_wire.decode_row(data[:-8]) is None  # short
    assert station_wire.decode_row(b"\x02\x00" + data[2:]) is None  # another version
    assert station_wire.decode_row(data[:4] + b"\x63\x00" + data[6:]) is None  # no such phase
    assert station_wire.decode_row(b"") is None


def test_tension_colours_are_grey_when_slack_and_run_low_to_high():
    top = 90.0
    c = tension_rgb(np.array([0.0, -1.0, np.nan, 1e-3, top / 3, top, 5 * top]), top)
    assert [tuple(x) for x in c[:3]] == [SLACK_RGB] * 3
    assert tuple(c[3]) == (40, 90, 220) and tuple(c[4]) == (40, 190, 90)
    assert tuple(c[5]) == tuple(c[6]) == (220, 40, 40)
    # the paper's payload, 12 kg on four cables 25 deg x 25 deg off the vertical
    assert hover_tension(mission_for(None)) == pytest.approx(12 * 9.81 / 4 / 0.8214, rel=0.01)


def test_a_recorded_lift_reads_back_frame_for_frame(tmp_path):
    """`quadlift fly --lockstep --record`: every row the station logged is a frame of the
    recording at its sim time, or counted as missed by the view (a viewer that falls behind
    loses rows rather than hold the flight back), with every entity; the cables are grey while
    they lie slack on the ground before the pickup and coloured by the logged tension."""
    rec = tmp_path / "lift.rrd"
    r = fly(short_lift(tmp_path), tmp_path / "fly", "--lockstep", "--record", str(rec), offset=2000)
    assert r.returncode == 0, r.stderr[-3000:]
    view_out = (tmp_path / "fly" / "view.out").read_text()
    ended = view_out.split("view ended (stopped): ")[1].split()
    frames, missed = int(ended[0]), int(ended[2])
    with np.load(tmp_path / "fly" / "flight.npz") as f:
        t_log, tension = f["t"], f["tension"]
    got = chunks_of(rec)
    for e in ("/world/payload", "/world/cables", "/world/ghosts", "/world/trail", "/world/gusts",
              "/world/reference", "/world/ground", "/plots/error", "/plots/tension", "/plots/gains",
              "/status", *(f"/world/vehicles/{i}" for i in range(1, 5))):
        assert e in got, e
    t_pay, _ = column(got["/world/payload"], "Transform3D:translation")
    assert len(t_pay) == frames
    # every row the station logged, at its time (a frame or two before it engaged come from the
    # simulator's stream)
    t_cab, colours = column(got["/world/cables"], "LineStrips3D:colors")
    # (a frame from the simulator's stream, without the vehicles, draws no cable)
    shown = {round(t_cab[k], 3): [rgb(c) for c in colours[k]] for k in range(len(t_cab)) if colours[k]}
    logged = set(np.round(t_log, 3))
    assert set(shown) <= logged and len(shown) + missed == len(logged), (len(shown), missed, len(logged))
    assert missed <= 0.05 * len(logged) and frames <= len(shown) + 10
    top = 3.0 * hover_tension(mission_for(str(tmp_path / "lift.toml")))
    slack_rows = np.flatnonzero((tension == 0.0).all(axis=1))
    assert slack_rows.size and t_log[slack_rows[0]] < 1.0  # on the ground, before the pickup
    for k in range(len(t_log)):
        if round(t_log[k], 3) in shown:
            assert shown[round(t_log[k], 3)] == [tuple(c) for c in tension_rgb(tension[k], top)], t_log[k]
    assert all(c == SLACK_RGB for c in shown[round(t_log[slack_rows[0]], 3)])
    assert len({c for cs in shown.values() for c in cs}) > 20  # the map is used, not one colour


def test_a_replay_draws_every_logged_row_of_the_mission_flown(tmp_path):
    """`quadlift view RUN_DIR` replays a flight.npz; `quadlift run --record` drew the same frames
    as it flew."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "run", "missions/hover.toml", "--out",
                        str(out), "--quiet", "--record", str(tmp_path / "run.rrd")], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("status: completed")
    rec = tmp_path / "replay.rrd"
    r = subprocess.run([sys.executable, "-m", "quadlift.cli", "view", str(out), "--no-window", "--record",
                        str(rec)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"replayed 1500 frames of {out} (hover, status completed)")
    t, strips = column(chunks_of(rec)["/world/cables"], "LineStrips3D:strips")
    assert len(t) == 1500 and np.allclose(np.diff(t), 0.02)
    with np.load(out / "flight.npz") as f:
        quad_pos = f["quad_pos"]
    np.testing.assert_allclose(np.array(strips[100])[:, 1], quad_pos[100], atol=1e-5)  # ends at the vehicles
    t_run, strips_run = column(chunks_of(tmp_path / "run.rrd")["/world/cables"], "LineStrips3D:strips")
    np.testing.assert_array_equal(t_run, t)
    np.testing.assert_allclose(np.array(strips_run, float), np.array(strips, float), atol=1e-6)


def test_bad_view_input_is_one_line(tmp_path):
    def view(*args):
        return subprocess.run([sys.executable, "-m", "quadlift.cli", "view", *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)

    # (bad run folders: tests/test_cli_bad_input.py, as for `quadlift plot`)
    write_run(tmp_path / "old")  # a log `quadlift plot` draws, without the columns a view needs
    r = view(str(tmp_path / "old"), "--no-window", "--record", str(tmp_path / "x.rrd"))
    assert r.returncode == 2 and r.stderr == (f"error: {tmp_path / 'old' / 'flight.npz'}: missing arrays "
                                              "payload_quat, desired_dir (a log older than quadlift view?)\n")
    r = view(str(tmp_path / "old"), "--no-window")
    assert r.returncode == 2 and r.stderr == ("error: nothing to show or record: give a window, --web or "
                                              "--record FILE\n")
    r = view("--until-silent", "-1")
    assert r.returncode == 2
    assert r.stderr == "error: --until-silent: got -1.0; must be >= 0 seconds (0: until Ctrl-C)\n"
    r = view("--no-window", "--record", str(tmp_path / "no" / "such" / "dir.rrd"))
    assert r.returncode == 2 and r.stderr == (f"error: --record {tmp_path / 'no' / 'such' / 'dir.rrd'}: "
                                              "cannot write (No such file or directory)\n")
    r = view(str(tmp_path / "missing.rrd"))
    assert r.returncode == 2 and r.stderr == f"error: {tmp_path / 'missing.rrd'}: no such recording\n"


def test_a_simulator_alone_is_viewed_from_its_payload_stream_and_the_vehicles_mavlink(tmp_path):
    """`quadlift sitl --record`: no station, so each frame is the payload stream's sample with
    the vehicles where their GCS links (LOCAL_POSITION_NED) put them: hovering above it."""
    rec = tmp_path / "sitl.rrd"
    sim = SitlProc(36100, "--speedup", "2", "--record", str(rec), "--zenoh", "tcp/127.0.0.1:36447",
                   log_dir=tmp_path)
    try:
        sim.wait_ready()
        time.sleep(4.0)
    finally:
        sim.stop()
    got = chunks_of(rec)
    t, pos = column(got["/world/vehicles/2"], "Transform3D:translation")
    tp, ppos = column(got["/world/payload"], "Transform3D:translation")
    assert len(t) > 50 and len(tp) >= len(t)
    above = np.reshape(pos[-1], 3) - np.reshape(ppos[-1], 3)
    assert 1.5 < above[2] < 2.6, above  # a 2.5 m cable, 25 deg off the vertical
    assert "simulator stream + vehicle MAVLink" in str(column(got["/status"], "TextDocument:text")[1])


def _free_display() -> int:
    for d in range(90, 120):
        if not os.path.exists(f"/tmp/.X11-unix/X{d}") and not os.path.exists(f"/tmp/.X{d}-lock"):
            return d
    raise RuntimeError("no free X display number")


def _connect(port: int, timeout_s: float = 60.0):
    """The viewer at ``port``, once it listens (it starts in 1-5 s, longer on a loaded machine)."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                return rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        except (OSError, ConnectionError):
            if time.monotonic() > end:
                raise
            time.sleep(0.5)


def _pids_of(arg: str) -> list[int]:
    """Processes of a Rerun viewer whose command line holds ``arg``."""
    pids = []
    for d in os.listdir("/proc"):
        try:
            cmd = open(f"/proc/{d}/cmdline", "rb").read().split(b"\0")
        except (OSError, ValueError):
            continue
        if d.isdigit() and arg.encode() in cmd and any(c.endswith(b"rerun") for c in cmd[:1]):
            pids.append(int(d))
    return pids


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(shutil.which("Xvfb") is None or not os.path.exists("/usr/share/vulkan/icd.d"),
                    reason="needs a virtual screen and a software Vulkan driver (Debian: xvfb, "
                           "mesa-vulkan-drivers; .ci/run installs them)")
def test_the_viewer_shows_a_live_lockstep_flight(tmp_path):
    """`quadlift fly --lockstep --view` on Xvfb opens Rerun's native viewer and feeds it:
    mid-flight, the viewer's own screenshot shows the payload box and the vehicles."""
    display, port = _free_display(), _free_port()
    env = dict(ENV, DISPLAY=f":{display}", XDG_RUNTIME_DIR=str(tmp_path))
    procs = [subprocess.Popen(["Xvfb", f":{display}", "-screen", "0", "1600x900x24"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.0)
        cmd = [sys.executable, "-m", "quadlift.cli", "fly", "missions/paper.toml", "--lockstep", "--quiet",
               "--out", str(tmp_path / "fly"), "--port-offset", "2100", "--view", "--viewer-port", str(port)]
        procs.append(subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True))
        view_out = tmp_path / "fly" / "view.out"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (view_out.is_file() and "viewing" in view_out.read_text()):
            time.sleep(0.5)
        viewer = _connect(port)  # the window the view opened (as for a user: none was open)
        time.sleep(20.0)  # the station flies from a few seconds on: well into the figure-eight
        shot = tmp_path / "live.png"
        viewer.save_screenshot(str(shot))
        out, err = procs[-1].communicate(timeout=240)
        assert procs[-1].returncode == 0, err[-3000:]
        assert out.startswith("status: completed")
        assert "view ended (stopped)" in view_out.read_text()
    finally:
        for pid in _pids_of(f"--port={port}"):  # the viewer window outlives the flight, by design
            os.kill(pid, signal.SIGTERM)
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    h, w, _ = img.shape
    scene = img[: int(0.8 * h), : int(0.6 * w)]  # the 3-D view: left, above the status panel

    def pixels(colour, tol=40):
        return int((np.abs(scene - np.array(colour)).sum(axis=2) < tol).sum())

    assert pixels((205, 133, 63), 60) > 200  # the payload box (lit: its faces vary)
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    # the vehicles' bodies: blue, lit from a side (their shade varies with the camera's distance,
    # which follows the path drawn so far: one exact colour matched 5 pixels in a later shot)
    assert ((b > r + 60) & (b > g + 40)).sum() > 200
    if os.environ.get("QUADLIFT_VIEW_PNG"):  # how docs/img/view.png was made
        shutil.copy(shot, os.environ["QUADLIFT_VIEW_PNG"])

