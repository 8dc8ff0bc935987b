"""MAVLink 2 frames from payloads packed with ``struct``: the telemetry path's encoder.

pymavlink's ``MAVLink_xxx_message(...).pack(mav)`` builds a message object, a header object
and strips trailing zeros in a Python loop: ~10 us a frame. Telemetry encoders instead pack
their payload with the message class's own ``struct`` (``unpacker``, fields in wire order) and
:func:`frame` wraps it here in ~1.5 us, byte for byte what pymavlink would send: zero-trimmed
payload, CRC-16/MCRF4XX (``fastcrc``, the same one pymavlink uses) with the message's CRC extra,
and the 13-byte signature when the sender signs. Sequence numbers and the signing timestamp
live in the channel's pymavlink ``MAVLink`` sender, so both paths share one stream.
"""

from __future__ import annotations

import hashlib
import struct

from fastcrc.crc16 import mcrf4xx

STX_V2 = 0xFD
IFLAG_SIGNED = 0x01
_HEADER = struct.Struct("<BBBBBBBHB")
_SIGN_PREFIX = struct.Struct("<BQ")


class Packed:
    """A message already packed to its (untrimmed) payload; what telemetry encoders return."""

    __slots__ = ("msg_id", "crc_extra", "payload", "name")

    def __init__(self, msg_id: int, crc_extra: int, payload: bytes, name: str) -> None:
        self.msg_id = msg_id
        self.crc_extra = crc_extra
        self.payload = payload
        self.name = name

    def get_type(self) -> str:  # as a pymavlink message (logs, dispatch by name)
        return self.name

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's spelling
        return self.msg_id


def frame(mav: object, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """The MAVLink 2 frame pymavlink's ``pack(mav)`` makes of ``payload``: the sender's
    sequence number (not advanced here), system and component ids, and its signature and
    timestamp (advanced by one) when ``mav.signing.sign_outgoing``."""
    body = payload.rstrip(b"\0") or payload[:1]  # MAVLink 2 trims trailing zeros, keeps 1 byte
    signing = mav.signing  # type: ignore[attr-defined]
    signed = signing.sign_outgoing
    header = _HEADER.pack(STX_V2, len(body), IFLAG_SIGNED if signed else 0, 0,
                          mav.seq, mav.srcSystem, mav.srcComponent,  # type: ignore[attr-defined]
                          msg_id & 0xFFFF, msg_id >> 16)
    crc = mcrf4xx(header[1:] + body + bytes((crc_extra,)))
    out = header + body + bytes((crc & 0xFF, crc >> 8))
    if not signed:
        return out
    out += _SIGN_PREFIX.pack(signing.link_id, signing.timestamp)[:7]
    signing.timestamp += 1
    return out + hashlib.sha256(signing.secret_key + out).digest()[:6]
