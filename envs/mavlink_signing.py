"""MAVLink 2 message signing for the bridge: the secret key and pymavlink's signing state.

Key
---
32 bytes, from a passphrase as MAVProxy (``signing setup PASSPHRASE``) and
ArduPilot's tools derive it, ``sha256(passphrase.encode("utf-8")).digest()``, or from
a key file holding either the 32 raw bytes or their 64 hexadecimal digits (spaces and
a trailing newline ignored).

Signing
-------
With a key every frame we send is signed (link id :data:`LINK_ID`, timestamp in
10 microsecond units since 2015-01-01 00:00 UTC, never going backwards) and every
incoming frame must carry a valid signature from the same key: unsigned frames and
frames with a wrong signature or a replayed (not increasing) timestamp are rejected
by pymavlink's decoder and counted by the bridge.

pymavlink stores a stream's timestamp *before* it compares the signature, so a
single forged frame with a far-future timestamp would make every later genuine
frame of that stream look replayed. :func:`enable_signing` wraps its check so that
a frame that fails keeps the stream's previous timestamp.
"""

from __future__ import annotations

import hashlib
import string
import time
from pathlib import Path
from typing import Any

from adtrack.errors import InvalidValue

#: Signing link id of the bridge's outgoing frames.
LINK_ID = 0
#: Start of the MAVLink signing clock (2015-01-01 00:00:00 UTC), Unix seconds.
SIGNING_EPOCH_S = 1420070400
#: Key length, bytes.
KEY_BYTES = 32


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: ``sha256(utf-8 bytes)`` (MAVProxy's derivation).

    Raises
    ------
    ValueError
        For an empty or non-string passphrase.
    """
    if not isinstance(passphrase, str) or not passphrase:
        raise InvalidValue(f"MAVLink signing passphrase must be a non-empty string, "
                         f"got {type(passphrase).__name__}")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def key_from_file(path: str | Path) -> bytes:
    """Read a key file: 32 raw bytes, or 64 hexadecimal digits.

    Raises
    ------
    ValueError
        When the file is missing or holds anything else (the message names the file).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InvalidValue(f"MAVLink signing key file {path}: {error.strerror}") from None
    if len(data) == KEY_BYTES:
        return data
    text = data.decode("ascii", errors="replace").strip().replace(" ", "")
    if len(text) == 2 * KEY_BYTES and all(c in string.hexdigits for c in text):
        return bytes.fromhex(text)
    raise InvalidValue(f"MAVLink signing key file {path} must hold {KEY_BYTES} raw bytes or "
                     f"{2 * KEY_BYTES} hexadecimal digits, got {len(data)} bytes")


def signing_timestamp(now_s: float | None = None) -> int:
    """The signing clock at Unix time ``now_s`` (default: now), 10 microsecond units."""
    now = time.time() if now_s is None else now_s
    return int((max(now, SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


def enable_signing(mav: Any, key: bytes) -> None:
    """Sign everything ``mav`` (a pymavlink ``MAVLink``) sends; accept only signed input.

    Also guards the stream timestamps against forged frames (module docstring).
    """
    if len(key) != KEY_BYTES:
        raise InvalidValue(f"MAVLink signing key must be {KEY_BYTES} bytes, got {len(key)}")
    signing = mav.signing
    signing.secret_key = key
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = None
    signing.link_id = LINK_ID
    signing.timestamp = signing_timestamp()
    check = mav.check_signature

    def guarded_check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        stream = (msgbuf[-13], src_system, src_component)
        previous = signing.stream_timestamps.get(stream)
        if check(msgbuf, src_system, src_component):
            return True
        if previous is None:
            signing.stream_timestamps.pop(stream, None)
        else:
            signing.stream_timestamps[stream] = previous
        return False

    mav.check_signature = guarded_check
