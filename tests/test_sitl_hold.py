"""No ground station: the fleet in onboard Hold keeps the payload within 0.5 m for 20 s, gusts on."""

import time

import numpy as np
import pytest
import quadlift.mavlink_bridge  # noqa: F401
from quadlift.mavlink_bridge import payload_wire
from quadlift.sim.sitl.fleet_process import FleetProcess, SitlConfig

from quadlift.mission import load_mission
from tests.sitl_proc import SitlProc

HOLD = (4 << 16) | (3 << 24)  # PX4 AUTO.LOITER


class _Probe(FleetProcess):
    """The real fleet process, recording the payload's worst excursion every tick."""

    def tick(self):
        super().tick()
        d = float(np.linalg.norm(self.plant.x[:3] - self.p0))
        self.worst = max(self.worst, d)


def _hold_20s(mission):
    cfg = SitlConfig(gcs_port=27550, gcs_local_base=27650, api_remote_base=27750,
                     api_local_base=27850, speedup=0.0, duration_s=20.0, zenoh_endpoint=None,
                     status_s=0.0)
    p = _Probe(mission, cfg)
    p.p0, p.worst = p.plant.x[:3].copy(), 0.0
    p.run()
    assert p.t >= 20.0
    assert all(v.mode == HOLD and v.armed for v in p.vehicles)
    return p.worst


def test_hold_in_process_20s_with_gusts(repo_root):
    mission = load_mission(repo_root / "missions" / "hover.toml")
    assert mission.wind.enabled
    worst = _hold_20s(mission)
    assert worst < 0.5, worst


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_hold_from_the_papers_start(repo_root, seed):
    """The paper's start (cables at 10 deg, a soft pendulum): three different gust sequences."""
    mission = load_mission(repo_root / "missions" / "paper.toml").with_seed(seed)
    assert mission.wind.enabled and mission.wind.seed == seed and mission.wind.payload_force_n > 0
    worst = _hold_20s(mission)
    assert worst <= 0.5, worst


def test_hold_over_zenoh_subprocess():
    """The same claim seen by a Zenoh subscriber of the payload topic (sim at 10x real time)."""
    import zenoh
    from quadlift.mavlink_bridge.payload_wire import peer_config

    endpoint = "tcp/127.0.0.1:27447"
    s = SitlProc(28550, "--speedup", "10", "--duration", "20", "--zenoh", endpoint, "--fleet", "t1")
    samples = []
    try:
        s.wait_ready()
        session = None
        for _ in range(50):
            try:
                session = zenoh.open(zenoh.Config.from_json5(peer_config(connect=[endpoint])))
                break
            except Exception:  # noqa: BLE001
                time.sleep(0.1)
        sub = session.declare_subscriber(payload_wire.payload_key("t1"),
                                         lambda smp: samples.append(payload_wire.decode(bytes(smp.payload))))
        s.p.wait(30)
        time.sleep(0.2)
        sub.undeclare()
        session.close()
    finally:
        s.stop()
    assert len(samples) > 1000
    t = np.array([x.t for x in samples])
    # samples flow to the end; the subscriber may join late on a loaded host (at 10x sim speed,
    # 0.5 s of wall time to open a Zenoh session is 5 s of sim: seen at 5.005 s)
    assert t[-1] >= 19.9 and t[0] < 10.0
    pos = np.array([x.position for x in samples])
    dev = np.linalg.norm(pos - np.array([0.0, 0.0, 5.0]), axis=1)  # hover.toml start
    assert dev.max() < 0.5, dev.max()
    assert all(x.tensions.size == 4 and (x.tensions > 0).all() for x in samples[::50])
    assert np.all(np.diff([x.seq for x in samples]) >= 1)
