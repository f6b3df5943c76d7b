"""Start/stop a ``quadlift sitl`` subprocess on its own ports for the SITL tests."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


class SitlProc:
    """``base`` shifts every port: GCS 14550 -> base, locals base+100.., API base+200.."""

    def __init__(self, base: int, *args, mission="missions/hover.toml", log_dir=None, n=4, env=None):
        self.base, self.n = base, n
        self.gcs_port = base
        self.gcs_local = base + 100
        self.api_remote = base + 200
        self.api_local = base + 300
        self.log_dir = str(log_dir) if log_dir else None
        cmd = [sys.executable, "-m", "quadlift.sitl_cmd", str(ROOT / mission),
               "--gcs-port", str(self.gcs_port), "--gcs-local-base", str(self.gcs_local),
               "--api-remote-base", str(self.api_remote), "--api-local-base", str(self.api_local),
               "--status", "0"]
        cmd += ["--log-dir", self.log_dir] if self.log_dir else ["--no-tlog"]
        if "--zenoh" not in args:
            cmd += ["--zenoh", "off"]
        cmd += list(args)
        env = dict(os.environ, MAVLINK20="1", PYTHONPATH=str(ROOT), **(env or {}))
        self.p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)

    def wait_ready(self, timeout=60.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            line = self.p.stdout.readline()
            if "quadlift sitl: ready" in line:
                return line
            if self.p.poll() is not None:
                raise RuntimeError(f"sitl exited {self.p.returncode}: {self.p.stderr.read()}")
        raise TimeoutError("sitl did not get ready")

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout=10.0) -> int:
        if self.p.poll() is None:
            os.kill(self.p.pid, signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.p.pid, signal.SIGKILL)
                self.p.wait()
        return self.p.returncode
