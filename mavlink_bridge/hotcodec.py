"""MAVLink 2 framing of the messages every lockstep tick carries, without pymavlink's parser.

Each tick the simulator sends four LOCAL_POSITION_NED and reads four SET_ATTITUDE_TARGET,
the ground station the reverse (plus, at the log rate, the rotor speeds and onboard gains
of ACTUATOR_OUTPUT_STATUS and DEBUG_FLOAT_ARRAY). pymavlink packs a frame through a generic header object
and parses it byte-state by byte-state; in situ, with caches gone cold between ticks, that
was ~35-45 us a frame (docs/GCS.md). Here a frame is one ``struct`` call and one CRC each
way. The layouts (wire field order, struct format, CRC extra) are read from pymavlink's own
message classes, so the bytes are identical to pymavlink's (tests check both directions).

Signed frames (a link with signing on) are packed and checked here too: the signature
block as pymavlink's ``sign_packet`` makes it, checked by the link's verifier
(mavlink_bridge.signing). Anything these codecs do not handle exactly like pymavlink
(MAVLink 1, longer payloads from newer dialects, a bad CRC, a bad or missing signature) is
left to pymavlink, which counts it.
"""

import hashlib
import struct

from fastcrc import crc16
from pymavlink.dialects.v20 import common as M

MAGIC_V2 = 0xFD
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid lo, hi
HEADER_LEN = _HEADER.size  # 10
_CRC = struct.Struct("<H")
_SIGN_HEAD = struct.Struct("<BQ")  # link id, timestamp (the first 7 bytes of it are sent)
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
SIGNATURE_LEN = 13
_mcrf4xx = crc16.mcrf4xx
SCALAR, ARRAY, TEXT = range(3)


class HotMessage:
    """A decoded frame with pymavlink's message interface as far as this project uses it."""

    __slots__ = ("_src", "_buf")
    msgname = ""
    msgid = -1

    def get_type(self) -> str:
        return self.msgname

    def get_msgId(self) -> int:  # noqa: N802  pymavlink's spelling
        return self.msgid

    def get_srcSystem(self) -> int:  # noqa: N802  pymavlink's spelling
        return self._src[0]

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src[1]

    def get_seq(self) -> int:
        return self._src[2]

    def get_msgbuf(self) -> bytes:
        return self._buf


class Codec:
    """Pack and parse one message type (a pymavlink message class) in MAVLink 2."""

    def __init__(self, cls):
        self.cls = cls
        self.msgid = cls.id
        self.wire = cls.unpacker  # struct of the full payload in wire order
        self.size = cls.unpacker.size
        self.extra = bytes([cls.crc_extra])
        # (name, kind, array length) in wire order; kind: SCALAR, ARRAY or TEXT (char[n], one
        # struct item: pymavlink packs the raw bytes and shows the text up to the first NUL)
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        self.fields = [(name, TEXT if types[name] == "char" and n else ARRAY if n else SCALAR, n)
                       for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)]
        self.message = type(f"Hot{cls.msgname.title().replace('_', '')}", (HotMessage,),
                            {"__slots__": tuple(cls.fieldnames), "msgname": cls.msgname, "msgid": cls.id})

    def pack(self, msg, seq: int, sysid: int, compid: int, signing=None) -> bytes:
        """The frame of a pymavlink message object, byte for byte as ``msg.pack`` makes it;
        signed when ``signing`` (a pymavlink MAVLinkSigning) is given, which advances its clock."""
        values = []
        for name, kind, _ in self.fields:
            if kind == SCALAR:
                values.append(getattr(msg, name))
            elif kind == ARRAY:
                values.extend(getattr(msg, name))
            else:
                values.append(getattr(msg, f"_{name}_raw"))
        payload = self.wire.pack(*values).rstrip(b"\0") or b"\0"  # MAVLink 2 trims trailing zeros
        head = _HEADER.pack(MAGIC_V2, len(payload), 0 if signing is None else SIGNED, 0, seq, sysid, compid,
                            self.msgid & 0xFFFF, self.msgid >> 16)
        body = head + payload
        frame = body + _CRC.pack(_mcrf4xx(body[1:] + self.extra, 0xFFFF))
        if signing is None:
            return frame
        frame += _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
        signing.timestamp += 1
        return frame + hashlib.sha256(signing.secret_key + frame).digest()[:6]

    def parse(self, body: memoryview | bytes, mlen: int, src: tuple, frame: bytes) -> HotMessage:
        """The message of a checked frame's payload (``body`` = the ``mlen`` payload bytes)."""
        payload = bytes(body)
        if mlen < self.size:
            payload += bytes(self.size - mlen)  # MAVLink 2: trimmed trailing zeros
        values = self.wire.unpack(payload)
        m = self.message()
        m._src, m._buf = src, frame
        i = 0
        for name, kind, n in self.fields:
            if kind == SCALAR:
                setattr(m, name, values[i])
                i += 1
            elif kind == ARRAY:
                setattr(m, name, list(values[i:i + n]))
                i += n
            else:
                setattr(m, name, values[i].split(b"\0", 1)[0].decode("ascii", errors="replace"))
                i += 1
        return m


HOT = {c.id: Codec(c) for c in (
    M.MAVLink_local_position_ned_message, M.MAVLink_set_attitude_target_message,
    M.MAVLink_actuator_output_status_message, M.MAVLink_debug_float_array_message)}


def parse_hot(data: bytes, pos: int, verify=None):
    """(message, end) of the frame at ``data[pos:]`` if it is a hot message this module parses
    exactly as pymavlink would (MAVLink 2, known length, good CRC; unsigned, or with
    ``verify(frame, sysid, compid)`` given, signed and verified); else (None, pos)."""
    n = len(data)
    if n - pos < HEADER_LEN + 2 or data[pos] != MAGIC_V2:
        return None, pos
    _, mlen, incompat, _, seq, sysid, compid, lo, hi = _HEADER.unpack_from(data, pos)
    codec = HOT.get(lo | hi << 16)
    end = pos + HEADER_LEN + mlen + 2
    if codec is None or mlen > codec.size or mlen == 0 or incompat != (0 if verify is None else SIGNED):
        return None, pos
    stop = end + (SIGNATURE_LEN if incompat else 0)
    if stop > n:
        return None, pos
    body = data[pos + 1:end - 2]
    (crc,) = _CRC.unpack_from(data, end - 2)
    if _mcrf4xx(body + codec.extra, 0xFFFF) != crc:
        return None, pos
    frame = data[pos:stop]
    if verify is not None and not verify(frame, sysid, compid):
        return None, pos  # (pymavlink then refuses and counts it)
    return codec.parse(body[HEADER_LEN - 1:], mlen, (sysid, compid, seq), frame), stop
