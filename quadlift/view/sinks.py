"""Where a view goes: Rerun's native viewer (a window), its web viewer (a page on loopback),
an .rrd file, or several at once. Nothing listens beyond 127.0.0.1 unless ``bind`` says so."""

import shutil
from dataclasses import dataclass

import rerun as rr

APP_ID = "quadlift"


class ViewerError(Exception):
    """The view cannot be shown or recorded as asked; the message says why and what to do."""


@dataclass(frozen=True)
class Output:
    window: bool = True  # spawn (or reuse) Rerun's native viewer
    web: bool = False  # serve the web viewer instead of the window
    record: str | None = None  # .rrd file written as the flight goes
    port: int = 9876  # the native viewer's gRPC port (Rerun's default: a running viewer is reused)
    web_port: int = 9090
    bind: str = "127.0.0.1"


def open_stream(out: Output, name: str) -> rr.RecordingStream:
    """A recording stream with the sinks ``out`` asks for (at least one)."""
    if not (out.window or out.web or out.record):
        raise ViewerError("nothing to show or record: give a window, --web or --record FILE")
    rec = rr.RecordingStream(APP_ID, send_properties=True)
    rec.send_recording_name(name)
    sinks = []
    if out.web:
        sinks.append(rr.RelayServerSink(out.bind, out.port))
    elif out.window:
        if shutil.which("rerun") is None:
            raise ViewerError("the Rerun viewer (the `rerun` command of rerun-sdk) is not on PATH")
        rec.spawn(port=out.port, connect=False, hide_welcome_screen=True)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{out.port}/proxy"))
    if out.record:
        try:
            with open(out.record, "wb"):
                pass
        except OSError as e:
            raise ViewerError(f"--record {out.record}: cannot write ({e.strerror})") from None
        sinks.append(rr.FileSink(out.record))
    rec.set_sinks(*sinks)
    if out.web:
        rr.serve_web_viewer(bind_ip=out.bind, web_port=out.web_port, open_browser=False,
                            connect_to=f"rerun+http://{_host(out.bind)}:{out.port}/proxy")
    return rec


def web_url(out: Output) -> str:
    proxy = f"rerun%2Bhttp%3A%2F%2F{_host(out.bind)}%3A{out.port}%2Fproxy"
    return f"http://{_host(out.bind)}:{out.web_port}/?url={proxy}"


def _host(bind: str) -> str:
    return "127.0.0.1" if bind in ("0.0.0.0", "") else bind


def close_stream(rec: rr.RecordingStream) -> None:
    """Flush what was logged (the file gets its footer) before the process ends."""
    rec.flush(timeout_sec=10.0)
    rec.disconnect()
