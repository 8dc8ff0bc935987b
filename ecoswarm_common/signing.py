"""MAVLink 2 message signing for every role (SITL, companion, GCS): keys, checks, senders.

The 13-byte trailer is link id (1), timestamp (6, little endian, 10 µs units since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(key + frame-without-signature-bytes).
Incoming frames are verified here rather than by pymavlink, because pymavlink records a
stream's timestamp before checking the signature (a forged frame could then lock the
stream out). Replay rule: a timestamp must be newer than the last one seen for the same
(link id, sysid, compid); a stream never seen before may be at most 60 s behind our clock.
Rejections are counted per reason: ``unsigned``, ``bad_signature``, ``replay``; a receiver
in keyed-only mode also drops every frame from a sysid it has no key for, counted as
``unsigned`` or ``unknown_key`` (signed, but with a key it does not hold).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

EPOCH_2015_S = 1420070400  # 2015-01-01T00:00:00Z as a Unix time
NEW_STREAM_SLACK = 6_000_000  # 60 s in 10 µs units
SIGNATURE_BYTES = 13
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
REPLAY = "replay"
REASONS = (UNSIGNED, BAD_SIGNATURE, REPLAY)
UNKNOWN_KEY = "unknown_key"
NO_KEY_REASONS = (UNSIGNED, UNKNOWN_KEY)  # keyed-only: frames from a sysid without a key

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
    return passphrase_key(text)


def passphrase_key(passphrase: str) -> bytes:
    """SHA-256 of a passphrase: the key MAVProxy's ``signing key PASSPHRASE`` uses."""
    return hashlib.sha256(passphrase.encode()).digest()


def fingerprint(key: bytes) -> str:
    """First 8 hex digits of SHA-256(key): names a key without revealing it."""
    return hashlib.sha256(key).hexdigest()[:8]


def now_timestamp() -> int:
    """The current signing timestamp (10 µs units since 2015-01-01)."""
    return int((time.time() - EPOCH_2015_S) * 100_000)


def is_signed(frame: bytes) -> bool:
    """Whether a raw frame is MAVLink 2 with the signed flag set."""
    return len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & 0x01)


def signature_valid(key: bytes, frame: bytes) -> bool:
    """Whether a signed MAVLink 2 frame carries a good signature for ``key`` (no replay check)."""
    if len(frame) < SIGNATURE_BYTES + 12 or frame[0] != 0xFD:
        return False
    return hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]


@dataclass(slots=True)
class SignatureChecker:
    """Verifies signed frames for one key (timestamps are kept per link, sysid, compid)."""

    key: bytes
    timestamp: int = field(default_factory=now_timestamp)
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    rejected: int = 0
    reasons: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))

    def accept(self, frame: bytes, msg_id: int, signed: bool) -> bool:
        """True if a decoded frame may pass (rejections are counted by reason)."""
        return self.check(frame, msg_id, signed) is None

    def check(self, frame: bytes, msg_id: int, signed: bool) -> str | None:
        """None if the frame may pass, else the reason (``unsigned``, ``bad_signature``,
        ``replay``), counted."""
        if not signed:
            if msg_id in UNSIGNED_ALLOWED:
                return None
            return self.reject(UNSIGNED)
        if not signature_valid(self.key, frame):
            return self.reject(BAD_SIGNATURE)
        return self.check_fresh(frame)

    def check_fresh(self, frame: bytes) -> str | None:
        """The replay rule for a frame whose signature is already known good."""
        link_id = frame[-13]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        self.timestamp = max(self.timestamp, now_timestamp())
        if (last is not None and stamp <= last) or (
            last is None and stamp + NEW_STREAM_SLACK < self.timestamp
        ):
            return self.reject(REPLAY)
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return None

    def reject(self, reason: str) -> str:
        self.rejected += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1
        return reason


def configure_outgoing(mav: object, key: bytes | None, link_id: int) -> None:
    """Make a pymavlink ``MAVLink`` sender sign what it packs (or stop signing if key is None)."""
    signing = mav.signing  # type: ignore[attr-defined]
    signing.secret_key = key
    signing.sign_outgoing = key is not None
    signing.link_id = link_id & 0xFF
    signing.timestamp = max(int(signing.timestamp), now_timestamp())


def refresh_timestamp(mav: object) -> None:
    """Keep a signing sender's timestamp at least the wall clock (call before each pack).

    pymavlink only adds 1 per frame, so a long-lived sender falls behind real time, and a
    receiver that meets its stream for the first time would take it for a 60 s-old replay."""
    signing = mav.signing  # type: ignore[attr-defined]
    if signing.sign_outgoing:
        signing.timestamp = max(signing.timestamp, now_timestamp())


class FreshMAVLink(mavlink2.MAVLink):
    """A pymavlink ``MAVLink`` whose ``*_send`` methods keep the signing timestamp fresh."""

    def send(self, mavmsg: mavlink2.MAVLink_message, force_mavlink1: bool = False) -> None:
        refresh_timestamp(self)
        super().send(mavmsg, force_mavlink1=force_mavlink1)
