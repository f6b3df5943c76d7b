"""A non-blocking UDP MAVLink endpoint with a robust per-datagram parser.

``UdpLink`` binds a local port and sends to a remote address. Whom it answers (a vehicle's
links, ``follow_peer``): the configured remote until a ground station speaks; a new address
becomes the peer only with a HEARTBEAT whose type is MAV_TYPE_GCS (what QGroundControl,
MAVProxy, MAVSDK and ``quadlift gcs`` send), and only once the current peer has been silent
for ``PEER_HOLD_S``. A valid frame of any other kind from elsewhere (a stray vehicle's
telemetry, a replayed command) is acted on as the vehicle's rules say but never moves the
link, so it cannot cut a live ground station off (counted: ``other_peer``).

Every datagram is parsed on its own (UDP frames never span datagrams): garbage, bad
CRC, truncated and unknown-id frames are counted in ``stats`` and dropped; nothing a
peer sends can raise out of :meth:`UdpLink.receive`. With signing on
(:meth:`UdpLink.enable_signing`, mavlink_bridge.signing) every frame sent is signed, and a
frame received must be signed with the key and newer than its stream's last: the rest is
counted (``unsigned_refused``; ``bad_signature`` for a wrong signature or a replay) and
dropped, so only a signed HEARTBEAT can move the link.
"""

import errno
import socket
import time
from collections import Counter

from pymavlink.dialects.v20 import common as mavlink
from quadlift.mavlink_bridge import hotcodec, signing

MAX_DATAGRAM = 1400  # bytes of frames per datagram: fits an Ethernet MTU with IP/UDP headers
PEER_HOLD_S = 1.0  # wall seconds a peer must be silent before another address takes the link


class _Sink:
    """File-like object pymavlink writes encoded frames into."""

    def __init__(self, link):
        self.link = link

    def write(self, buf):
        self.link._emit(bytes(buf))


def is_gcs_heartbeat(msg) -> bool:
    """A ground station's HEARTBEAT (MAV_TYPE_GCS): what may take a vehicle's link."""
    return msg.get_type() == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS


def classify_bad(reason: str) -> str:
    r = reason.lower()
    if "crc" in r:
        return "bad_crc"
    if "prefix" in r:
        return "garbage"
    if "length" in r or "unpack" in r:
        return "bad_length"
    if "signature" in r:
        return "bad_signature"
    return "bad_frame"


class UdpLink:
    """One MAVLink UDP endpoint.

    ``on_frame(raw_bytes, outgoing: bool)`` (optional) sees every valid frame, for .tlogs.
    """

    def __init__(self, bind_host: str, local_port: int, remote_host: str, remote_port: int,
                 src_system: int, src_component: int = 1, name: str = "", on_frame=None,
                 follow_peer: bool = True):
        self.name = name or f"udp:{local_port}"
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((bind_host, local_port))
        self.sock.setblocking(False)
        self.remote = (remote_host, remote_port)
        self.follow_peer = follow_peer
        self.on_frame = on_frame
        self.mav = mavlink.MAVLink(_Sink(self), srcSystem=src_system, srcComponent=src_component)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.stats: Counter = Counter()
        self._batch: list | None = None
        # ``out_hook(link, datagram, frames)``, when set, takes every outgoing datagram instead
        # of the socket (the simulator's link impairments); it sends with ``send_datagram``
        self.out_hook = None
        self._peer_wall = None  # monotonic time of the current peer's last valid frame
        self.muted = False  # nothing leaves the socket (an injected link failure), counted
        self.signed = False  # signing on (enable_signing): every frame through pymavlink
        self._badsig_seen = 0  # the parser's bad-signature count already classified

    def enable_signing(self, passphrase: str, link_id: int = 0) -> None:
        """Sign every frame sent and accept signed frames only (mavlink_bridge.signing)."""
        signing.setup(self.mav, self._parser, passphrase, link_id)
        self.signed = True

    # ---- sending
    def begin_batch(self) -> None:
        """Collect the frames sent from now on; ``end_batch`` sends them in as few datagrams as fit.

        Several MAVLink frames per UDP datagram is what PX4 does too; every MAVLink parser
        reads them. Fewer datagrams means fewer syscalls and wake-ups on both sides.
        """
        self._batch = []

    def end_batch(self) -> None:
        frames, self._batch = self._batch, None
        if not frames:
            return
        chunk, n = b"", 0
        for f in frames:
            if n and len(chunk) + len(f) > MAX_DATAGRAM:
                self._sendto(chunk, n)
                chunk, n = b"", 0
            chunk += f
            n += 1
        self._sendto(chunk, n)
        if self.on_frame is not None:
            for f in frames:
                self.on_frame(f, True)

    def _emit(self, buf: bytes) -> None:
        """Send (or batch) one frame; the .tlog sees it after it left: logging is off the
        path a lockstep peer waits on."""
        if self._batch is not None:
            self._batch.append(buf)
            return
        self._sendto(buf)
        if self.on_frame is not None:
            self.on_frame(buf, True)

    def _sendto(self, buf: bytes, frames: int = 1) -> None:
        if self.out_hook is not None:
            self.out_hook(self, buf, frames)
            return
        self.send_datagram(buf, frames)

    def send_datagram(self, buf: bytes, frames: int = 1) -> None:
        """One datagram on the socket; ``stats`` counts frames (tx) and datagrams (tx_datagrams)."""
        if self.muted:
            self.stats["tx_muted"] += frames
            return
        try:
            self.sock.sendto(buf, self.remote)
            self.stats["tx"] += frames
            self.stats["tx_datagrams"] += 1
        except OSError as e:  # nobody listening (ECONNREFUSED), buffer full: drop
            self.stats["tx_error" if e.errno != errno.ECONNREFUSED else "tx_refused"] += frames

    def send(self, msg) -> None:
        """Encode and send a pymavlink message object (sequence numbers per link).

        The per-tick messages go through :mod:`mavlink_bridge.hotcodec` (same bytes, a
        fraction of the time); the link's one sequence counter numbers both kinds."""
        mav = self.mav
        codec = hotcodec.HOT.get(msg.id)
        if codec is None:
            mav.send(msg)
            return
        self._emit(codec.pack(msg, mav.seq, mav.srcSystem, mav.srcComponent,
                              mav.signing if mav.signing.sign_outgoing else None))
        mav.seq = (mav.seq + 1) % 256

    def send_direct(self, msg) -> None:
        """Encode and send at once, past ``out_hook`` and any batch (the lockstep clock marker)."""
        mav = self.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        self.send_datagram(buf)
        if self.on_frame is not None:
            self.on_frame(buf, True)

    # ---- receiving
    def receive(self, max_datagrams: int = 256) -> list:
        """Valid messages from up to ``max_datagrams`` waiting datagrams (never blocks, never raises).

        A caller that polls with ``select`` reads one per ready socket (``receive(1)``): select is
        level-triggered, so a second datagram makes the next call return at once, and draining
        to EAGAIN costs a failing ``recvfrom`` (an exception) per link and lockstep tick."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats["rx_error"] += 1
                continue
            self.stats["rx_datagrams"] += 1
            msgs = self.parse_datagram(data)
            if msgs and self.follow_peer:
                self._follow(addr, msgs)
            out.extend(msgs)
        return out

    def _follow(self, addr, msgs) -> None:
        now = time.monotonic()
        if addr != self.remote:
            held = self._peer_wall is not None and now - self._peer_wall < PEER_HOLD_S
            if held or not any(is_gcs_heartbeat(m) for m in msgs):
                self.stats["other_peer"] += 1
                return
            self.remote = addr
            self.stats["peer_changes"] += 1
        self._peer_wall = now

    def parse_datagram(self, data: bytes) -> list:
        """The valid messages of one datagram: leading per-tick frames by the hot codec, the
        rest (anything else, malformed or not) by pymavlink, which classifies what is bad."""
        msgs, pos = [], 0
        verify = self._parser.check_signature if self.signed else None
        while True:
            m, pos = hotcodec.parse_hot(data, pos, verify)
            if m is None:
                break
            msgs.append(m)
        if pos < len(data):
            msgs.extend(self._parse_slow(data[pos:] if pos else data))
        good = []
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                kind = classify_bad(getattr(m, "reason", ""))
                if kind == "bad_signature":
                    kind = self._signature_fault()
                self.stats[kind] += 1
                continue
            if t.startswith("UNKNOWN_"):
                self.stats["unknown_msgid"] += 1
                continue
            self.stats["rx"] += 1
            if self.on_frame is not None:
                try:
                    self.on_frame(bytes(m.get_msgbuf()), False)
                except Exception:  # noqa: BLE001
                    pass
            good.append(m)
        return good

    def _signature_fault(self) -> str:
        """A frame refused by signing: signed wrongly (or replayed), or not signed at all."""
        if self._parser.signing.badsig_count > self._badsig_seen:
            self._badsig_seen += 1
            return "bad_signature"
        return "unsigned_refused"

    def _parse_slow(self, data: bytes) -> list:
        p = self._parser
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # noqa: BLE001  pymavlink may raise on pathological input
            self.stats["parser_error"] += 1
            msgs = []
        if p.buf_len() > 0:
            self.stats["truncated"] += 1
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        return msgs

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
