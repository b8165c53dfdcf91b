"""MAVLink 2 signing key files.

A key file holds the 32-byte secret either as 64 hexadecimal characters (whitespace ignored) or as
exactly 32 raw bytes. Use the same key on the autopilot (ArduPilot: MAVProxy ``signing setup``; PX4:
``MAV_n_SIGNING`` / key file). A key file that other users can read is used but logged as a warning
(``chmod 600`` it). Incoming signatures are checked by :func:`check_signature_verify_first`.
"""
from __future__ import annotations

import hashlib
import hmac
import logging
import string
import struct
import time
import types
from pathlib import Path
from typing import Any

from app.mavlink.errors import LinkConfigError

log = logging.getLogger(__name__)


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte secret key; raises :class:`LinkConfigError` naming the file and the problem."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise LinkConfigError(f"signing.key_file {str(p)!r}: file not found") from None
    except OSError as exc:
        raise LinkConfigError(f"signing.key_file {str(p)!r}: cannot read ({exc.strerror})") from None
    try:
        if p.stat().st_mode & 0o077:
            log.warning("signing.key_file %r can be read by other users (mode %o); chmod 600 it", str(p),
                        p.stat().st_mode & 0o777)
    except OSError:
        pass
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 64 and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    if len(data) == 32:
        return data
    raise LinkConfigError(f"signing.key_file {str(p)!r}: expected 64 hex characters or 32 raw bytes, "
                          f"found {len(data)} bytes")


#: Signing timestamps count 10 microsecond units since 2015-01-01 00:00:00 UTC.
SIGNING_EPOCH_UNIX_S = 1420070400
#: A stream not seen before is accepted only if its timestamp is at most this far (10 us units, one
#: minute) behind our own signing clock, as the MAVLink signing specification says.
NEW_STREAM_MAX_LAG = 6000 * 1000


def check_signature_verify_first(mav_obj: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """MAVLink 2 signature check that verifies the signature *before* it touches any stream state.

    Same rules as pymavlink's ``MAVLink.check_signature`` (SHA-256 of key + frame, 48-bit signature;
    per-stream timestamps must increase; a new stream may lag our clock by at most one minute), but the
    timestamp of stream ``(link_id, system, component)`` is stored, and our own signing clock advanced, only
    once the signature proved to come from a key holder. pymavlink 2.4.50 stores the timestamp first, so a
    single forged frame with a huge timestamp made every later genuine frame of that stream "old".
    """
    signing = mav_obj.signing
    if signing.secret_key is None or len(msgbuf) < 13 + 6:
        return False
    link_id = msgbuf[-13]
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    digest = hashlib.sha256(bytes(signing.secret_key) + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        return False
    stream_key = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(stream_key)
    if last is not None:
        if timestamp <= last:
            return False  # replayed or stale
    elif timestamp + NEW_STREAM_MAX_LAG < signing.timestamp:
        return False  # a "new" stream far in the past: a recording being replayed
    signing.stream_timestamps[stream_key] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def install_verify_first_signing(mav_obj: Any) -> None:
    """Make a pymavlink ``MAVLink`` parser use :func:`check_signature_verify_first` (instance override:
    pymavlink's ``decode`` calls ``self.check_signature``)."""
    mav_obj.check_signature = types.MethodType(check_signature_verify_first, mav_obj)


def signing_timestamp_now() -> int:
    """Our signing clock from the wall clock: 10 us units since 2015-01-01 UTC."""
    return int((max(time.time(), SIGNING_EPOCH_UNIX_S) - SIGNING_EPOCH_UNIX_S) * 100_000)
