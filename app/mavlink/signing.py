"""MAVLink 2 signing key files.

A key file holds the 32-byte secret either as 64 hexadecimal characters (whitespace ignored) or as
exactly 32 raw bytes. Use the same key on the autopilot (ArduPilot: MAVProxy ``signing setup``; PX4:
``MAV_n_SIGNING`` / key file).
"""
from __future__ import annotations

import string
from pathlib import Path

from app.mavlink.errors import LinkConfigError


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte secret key; raises :class:`LinkConfigError` naming the file and the problem."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise LinkConfigError(f"signing.key_file {str(p)!r}: file not found") from None
    except OSError as exc:
        raise LinkConfigError(f"signing.key_file {str(p)!r}: cannot read ({exc.strerror})") from None
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 64 and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    if len(data) == 32:
        return data
    raise LinkConfigError(f"signing.key_file {str(p)!r}: expected 64 hex characters or 32 raw bytes, "
                          f"found {len(data)} bytes")
