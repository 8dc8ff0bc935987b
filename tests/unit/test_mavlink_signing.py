"""Signing: key parsing, verification of pymavlink-signed frames, replay and forgery."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink.signing import (
    SignatureChecker,
    SigningError,
    configure_outgoing,
    now_timestamp,
    parse_key,
)

pytestmark = pytest.mark.unit
KEY = hashlib.sha256(b"secret").digest()


def signed_sender(key: bytes = KEY, link_id: int = 3) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    configure_outgoing(mav, key, link_id)
    return mav


def arm_frame(mav: mavlink2.MAVLink) -> bytes:
    return bytes(mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))


def test_parse_key() -> None:
    assert parse_key("secret") == KEY
    assert parse_key(KEY.hex()) == KEY
    with pytest.raises(SigningError):
        parse_key("  ")


def test_signed_accepted_unsigned_rejected_radio_allowed() -> None:
    checker = SignatureChecker(KEY)
    frame = arm_frame(signed_sender())
    assert frame[2] & 1
    assert checker.accept(frame, 76, True)
    plain = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    assert not checker.accept(arm_frame(plain), 76, False)
    assert checker.accept(b"", 109, False)  # RADIO_STATUS
    assert checker.rejected == 1


def test_replay_and_wrong_key_rejected() -> None:
    checker = SignatureChecker(KEY)
    sender = signed_sender()
    first, second = arm_frame(sender), arm_frame(sender)
    assert checker.accept(first, 76, True)
    assert checker.accept(second, 76, True)
    assert not checker.accept(first, 76, True)  # replayed: older timestamp
    assert not checker.accept(arm_frame(signed_sender(b"\x01" * 32, 4)), 76, True)
    tampered = bytearray(arm_frame(sender))
    tampered[12] ^= 0x01
    assert not checker.accept(bytes(tampered), 76, True)


def test_forged_frame_does_not_lock_out_the_stream() -> None:
    """A frame with a bad signature and a far-future timestamp must not poison the stream."""
    checker = SignatureChecker(KEY)
    sender = signed_sender()
    forged = bytearray(arm_frame(sender))
    forged[-12:-6] = (now_timestamp() + 10**9).to_bytes(6, "little")
    assert not checker.accept(bytes(forged), 76, True)
    assert checker.accept(arm_frame(sender), 76, True)


def test_old_new_stream_rejected() -> None:
    checker = SignatureChecker(KEY)
    sender = signed_sender()
    sender.signing.timestamp = now_timestamp() - 10 * 6_000_000  # 10 min in the past
    assert not checker.accept(arm_frame(sender), 76, True)
