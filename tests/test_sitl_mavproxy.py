"""Optional: headless MAVProxy connects to the SITL fleet's GCS port and sees four vehicles.

MAVProxy is not a default dependency (it pulls in ~1 GB of GUI libraries); install it with
``pip install MAVProxy`` to run this test.
"""

import os
import re
import shutil
import signal
import subprocess
import time

import pytest

from tests.sitl_proc import SitlProc

MAVPROXY = shutil.which("mavproxy.py")


NOT_INSTALLED = "mavproxy.py is not installed (optional: pip install MAVProxy, ~1 GB)"


@pytest.mark.skipif(MAVPROXY is None, reason=NOT_INSTALLED)
def test_mavproxy_lists_four_vehicles(tmp_path):
    s = SitlProc(30550)
    try:
        s.wait_ready()
        mp = subprocess.Popen(
            [MAVPROXY, f"--master=udpin:127.0.0.1:{s.gcs_port}", "--non-interactive",
             "--state-basedir", str(tmp_path), "--cmd", "set moddebug 0"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
        time.sleep(12.0)
        os.kill(mp.pid, signal.SIGINT)
        try:
            out, _ = mp.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            mp.kill()
            out, _ = mp.communicate()
    finally:
        s.stop()
    seen = set(int(m) for m in re.findall(r"Detected vehicle (\d+):1", out))
    assert seen == {1, 2, 3, 4}, out[-2000:]
