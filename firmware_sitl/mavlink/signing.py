"""MAVLink 2 message signing: key handling, incoming verification, outgoing setup.

The 13-byte trailer is link id (1), timestamp (6, little endian, 10 µs units since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(key + frame-without-signature-bytes).
Incoming frames are verified here rather than by pymavlink, because pymavlink records a
stream's timestamp before checking the signature (a forged frame could then lock the
stream out). Replay rule: a timestamp must be newer than the last one seen for the same
(link id, sysid, compid); a stream never seen before may be at most 60 s behind our clock.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

EPOCH_2015_S = 1420070400  # 2015-01-01T00:00:00Z as a Unix time
NEW_STREAM_SLACK = 6_000_000  # 60 s in 10 µs units

# messages a vehicle with a key still takes unsigned (ArduPilot: radio status only)
UNSIGNED_ALLOWED = frozenset({109, 166})  # RADIO_STATUS, RADIO


class SigningError(ValueError):
    """A signing key that cannot be used; the message says why."""


def parse_key(text: str) -> bytes:
    """A 32-byte key from 64 hex digits, or SHA-256 of a passphrase (as MAVProxy does)."""
    text = text.strip()
    if not text:
        raise SigningError("empty signing key")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode()).digest()


def now_timestamp() -> int:
    """The current signing timestamp (10 µs units since 2015-01-01)."""
    return int((time.time() - EPOCH_2015_S) * 100_000)


@dataclass(slots=True)
class SignatureChecker:
    """Verifies signed frames for one vehicle (timestamps are kept per link, sysid, compid)."""

    key: bytes
    timestamp: int = field(default_factory=now_timestamp)
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    rejected: int = 0

    def accept(self, frame: bytes, msg_id: int, signed: bool) -> bool:
        """True if a decoded frame may reach the vehicle."""
        if not signed:
            if msg_id in UNSIGNED_ALLOWED:
                return True
            self.rejected += 1
            return False
        if len(frame) < 13 + 12 or frame[0] != 0xFD:
            self.rejected += 1
            return False
        digest = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            self.rejected += 1
            return False
        link_id = frame[-13]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        self.timestamp = max(self.timestamp, now_timestamp())
        if (last is not None and stamp <= last) or (
            last is None and stamp + NEW_STREAM_SLACK < self.timestamp
        ):
            self.rejected += 1
            return False
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return True


def configure_outgoing(mav: object, key: bytes | None, link_id: int) -> None:
    """Make a pymavlink ``MAVLink`` sender sign what it packs (or stop signing if key is None)."""
    signing = mav.signing  # type: ignore[attr-defined]
    signing.secret_key = key
    signing.sign_outgoing = key is not None
    signing.link_id = link_id & 0xFF
    signing.timestamp = max(int(signing.timestamp), now_timestamp())
