"""Headless MAVProxy (a real ground station, from the test extra) against the SITL fleet's GCS port.

MAVProxy runs as a subprocess (``python -m MAVProxy.mavproxy --non-interactive``, only its
default console-less modules) on ``udpin`` at the GCS port every vehicle sends to. It must
detect the four vehicles, see vehicle 4's mode and arming state in its heartbeat, and, after
``--cmd "vehicle 4"``, download vehicle 4's parameter table (its FTP attempt gets a NAK,
then it falls back to PARAM_REQUEST_LIST). MAVProxy is in the ``test`` extra, so a missing
MAVProxy fails here instead of skipping.
"""

import importlib.util
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from tests.sitl_proc import ROOT, SitlProc
from tests.test_sitl_vehicle import make_vehicle

TARGET = 4
N_PARAMS = len(make_vehicle(ROOT / "missions" / "hover.toml").params)  # the table the SITL serves


def _reader(stream, q):
    for line in stream:
        q.put(line)
    q.put(None)


def test_mavproxy_lists_four_vehicles(tmp_path):
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.fail("MAVProxy is not installed; it is in the test extra: pip install -e '.[test]'")
    s = SitlProc(30550)
    lines: list[str] = []
    mp = None
    try:
        s.wait_ready()
        mp = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{s.gcs_port}",
             "--non-interactive", "--state-basedir", str(tmp_path), "--cmd", f"vehicle {TARGET}"],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=tmp_path, env=dict(os.environ, MAVLINK20="1"))
        q: queue.Queue = queue.Queue()
        threading.Thread(target=_reader, args=(mp.stdout, q), daemon=True).start()
        seen: set[int] = set()
        got_params = False
        end = time.monotonic() + 12.0
        while time.monotonic() < end and not (seen == {1, 2, 3, 4} and got_params):
            try:
                line = q.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                break
            lines.append(line)
            m = re.search(r"Detected vehicle (\d+):1 on link 0", line)
            if m:
                seen.add(int(m.group(1)))
            got_params |= f"Received {N_PARAMS} parameters" in line
    finally:
        if mp is not None and mp.poll() is None:
            os.kill(mp.pid, signal.SIGINT)  # a fatal signal for MAVProxy in non-interactive mode
            try:
                mp.wait(10)
            except subprocess.TimeoutExpired:
                os.kill(mp.pid, signal.SIGKILL)
                mp.wait()
        s.stop()
    out = "".join(lines)
    assert seen == {1, 2, 3, 4}, out[-2000:]
    assert got_params, out[-2000:]
    # MAVProxy's own words for the target vehicle ("DISARMED" must not count as "ARMED")
    assert re.search(r"(?<!DIS)ARMED", out) and "Mode LOITER" in out, out[-2000:]  # AUTO.LOITER = Hold
    parm = (tmp_path / f"mav_{TARGET}_1.parm").read_text()
    assert re.search(rf"^MAV_SYS_ID\s+{TARGET}$", parm, re.M), parm[:500]
    assert len(parm.strip().splitlines()) == N_PARAMS
