"""Start/stop a ``quadlift sitl`` subprocess on its own ports for the SITL tests."""

import os
import queue
import signal
import subprocess
import sys
import threading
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


class MavproxySession:
    """MAVProxy as a user runs it: commands typed on its stdin (a pipe) once its output shows
    what they wait for (``expect``), on a fleet's GCS port, with its own HOME and state folder.
    ``close`` ends it by PID (SIGTERM, SIGKILL after 10 s)."""

    def __init__(self, tmp_path, gcs_port, extra=()):
        tmp_path.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{gcs_port}",
             "--state-basedir", str(tmp_path), *extra],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=tmp_path, env=dict(os.environ, MAVLINK20="1", HOME=str(tmp_path)))
        self.text = ""
        self._q: queue.Queue = queue.Queue()

        def read():
            for line in self.proc.stdout:
                self._q.put(line)
            self._q.put(None)

        threading.Thread(target=read, daemon=True).start()

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, wanted: str, seconds: float) -> bool:
        """Read until ``wanted`` appears in what MAVProxy printed since the last expect."""
        start, end = len(self.text), time.monotonic() + seconds
        while wanted not in self.text[start:] and time.monotonic() < end:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                break
            self.text += line
        return wanted in self.text[start:]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def run_mavproxy(tmp_path, gcs_port, cmds, until, seconds=15.0, extra=()) -> str:
    """Headless MAVProxy on a fleet's GCS port with ``cmds`` (its own HOME and state folder,
    ``tmp_path``; ``extra`` flags, e.g. ``--target-system``); its output until ``until(text)``
    is true or ``seconds`` pass, then stopped (SIGINT: fatal for MAVProxy in non-interactive
    mode; SIGKILL after 10 s)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    mp = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{gcs_port}",
         "--non-interactive", "--state-basedir", str(tmp_path), *extra, "--cmd", cmds],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path, env=dict(os.environ, MAVLINK20="1", HOME=str(tmp_path)))
    q: queue.Queue = queue.Queue()

    def read():
        for line in mp.stdout:
            q.put(line)
        q.put(None)

    threading.Thread(target=read, daemon=True).start()
    text, end = "", time.monotonic() + seconds
    try:
        while time.monotonic() < end and not until(text):
            try:
                line = q.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                break
            text += line
    finally:
        if mp.poll() is None:
            os.kill(mp.pid, signal.SIGINT)
            try:
                mp.wait(10)
            except subprocess.TimeoutExpired:
                os.kill(mp.pid, signal.SIGKILL)
                mp.wait()
    return text
