"""MAVLink 2 message signing on quadlift's links: the key, and who may send what.

The key is a passphrase, as MAVProxy (``signing key PASSPHRASE``) and Mission Planner take
it: the 32-byte secret is its SHA-256 (QGroundControl's rule is not verified here). It comes
from a file (``--sign-key FILE``: the first line) or from the environment
(``QUADLIFT_SIGNING_KEY``), never from the command line, where every user of the machine can
read it.

With a key, a link signs every frame it sends and accepts a frame only when it is signed with
the key and its timestamp is newer than the last one of its stream (link id, system,
component): MAVLink's replay rule. A new stream is accepted when its timestamp is at most a
minute behind the link's own clock. Unsigned frames are refused, except RADIO_STATUS (as PX4
accepts it: radios inject it without a key). pymavlink's own check records a stream's
timestamp before it compares the signature, so one forged frame with a far-future timestamp
would shut its stream out; :func:`verifier` compares the signature first.
"""

import hashlib
import os
import secrets
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

KEY_ENV = "QUADLIFT_SIGNING_KEY"
UNSIGNED_ACCEPTED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us from 2015-01-01 UTC
NEW_STREAM_SLACK = 6_000_000  # 10 us units: a new stream may be a minute behind the link's clock


class SigningError(Exception):
    """The signing key cannot be had (an unreadable or empty file, an empty variable)."""


def secret(passphrase: str) -> bytes:
    """The 32-byte signing secret of a passphrase (MAVProxy's rule)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def fresh_passphrase() -> str:
    return secrets.token_hex(16)


def load_passphrase(path: str | None) -> str | None:
    """The passphrase from ``path`` (its first line) or, without one, from ``QUADLIFT_SIGNING_KEY``;
    None when neither is given (signing off)."""
    if path is not None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise SigningError(f"--sign-key {path}: cannot read it ({e.strerror})") from None
        phrase = text.splitlines()[0].strip() if text.strip() else ""
        if not phrase:
            raise SigningError(f"--sign-key {path}: the file is empty; its first line is the passphrase")
        return phrase
    phrase = os.environ.get(KEY_ENV)
    if phrase is None:
        return None
    if not phrase.strip():
        raise SigningError(f"{KEY_ENV} is set but empty; unset it for no signing")
    return phrase.strip()


def now_timestamp() -> int:
    """MAVLink's signing clock now: 10 us units since 2015-01-01 UTC."""
    return int((time.time() - _EPOCH_2015) * 100_000)


def verifier(mav):
    """A replacement for ``mav.check_signature`` that applies MAVLink's rules in a safe order:
    the signature first, then the timestamp (newer than its stream's last; a new stream at
    most a minute behind), and only then records it."""
    sig = mav.signing
    unpack = mav.mav_sign_unpacker.unpack

    def check(msgbuf, src_system, src_component) -> bool:
        h = hashlib.sha256(sig.secret_key)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != bytes(msgbuf[-6:]):
            return False
        lo, hi = unpack(msgbuf[-12:-6])
        stamp = lo + (hi << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = sig.stream_timestamps.get(stream)
        if last is not None and stamp <= last:
            return False  # a replay
        if last is None and stamp + NEW_STREAM_SLACK < sig.timestamp:
            return False
        sig.stream_timestamps[stream] = stamp
        sig.timestamp = max(sig.timestamp, stamp)
        return True

    return check


def setup(sender, parser, passphrase: str, link_id: int) -> None:
    """Sign what ``sender`` (a pymavlink MAVLink) sends and make ``parser`` accept signed frames only."""
    key = secret(passphrase)
    for mav in (sender, parser):
        mav.signing.secret_key = key
        mav.signing.timestamp = now_timestamp()
        mav.signing.link_id = link_id
    sender.signing.sign_outgoing = True
    parser.signing.allow_unsigned_callback = lambda _mav, msgid: msgid in UNSIGNED_ACCEPTED
    parser.check_signature = verifier(parser)
