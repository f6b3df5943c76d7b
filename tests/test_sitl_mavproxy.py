"""Headless MAVProxy (a real ground station, from the test extra) against the SITL fleet's GCS port.

MAVProxy runs as a subprocess (``python -m MAVProxy.mavproxy --non-interactive``, only its
default console-less modules) on ``udpin`` at the GCS port every vehicle sends to. It must
detect the four vehicles, see vehicle 4's mode and arming state in its heartbeat, and, after
``--cmd "vehicle 4"``, download vehicle 4's parameter table (its FTP attempt gets a NAK,
then it falls back to PARAM_REQUEST_LIST). MAVProxy is in the ``test`` extra, so a missing
MAVProxy fails here instead of skipping.
"""

import importlib.util
import re

import pytest

from tests.sitl_proc import ROOT, SitlProc, run_mavproxy
from tests.test_sitl_vehicle import make_vehicle

TARGET = 4
N_PARAMS = len(make_vehicle(ROOT / "missions" / "hover.toml").params)  # the table the SITL serves


def test_mavproxy_lists_four_vehicles(tmp_path):
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.fail("MAVProxy is not installed; it is in the test extra: pip install -e '.[test]'")
    s = SitlProc(30550)

    def seen(text: str) -> set[int]:
        return {int(k) for k in re.findall(r"Detected vehicle (\d+):1 on link 0", text)}

    got = f"Received {N_PARAMS} parameters"
    try:
        s.wait_ready()
        out = run_mavproxy(tmp_path, s.gcs_port, f"vehicle {TARGET}",
                           lambda t: seen(t) == {1, 2, 3, 4} and got in t, seconds=12.0)
    finally:
        s.stop()
    assert seen(out) == {1, 2, 3, 4}, out[-2000:]
    assert got in out, out[-2000:]
    # MAVProxy's own words for the target vehicle ("DISARMED" must not count as "ARMED")
    assert re.search(r"(?<!DIS)ARMED", out) and "Mode LOITER" in out, out[-2000:]  # AUTO.LOITER = Hold
    parm = (tmp_path / f"mav_{TARGET}_1.parm").read_text()
    assert re.search(rf"^MAV_SYS_ID\s+{TARGET}$", parm, re.M), parm[:500]
    assert len(parm.strip().splitlines()) == N_PARAMS
