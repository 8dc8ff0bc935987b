"""One MAVLink channel: a transport link with its own parser, sender, rates and signing.

Each peer gets its own sequence numbers and stream rates (as ArduPilot's channels do), so a
second GCS asking for 10 Hz attitude does not change what the first one receives.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink.framing import Packed, frame
from firmware_sitl.mavlink.rates import RateTable
from firmware_sitl.mavlink.signing import SignatureChecker, configure_outgoing, refresh_timestamp
from firmware_sitl.transport import Link

log = logging.getLogger(__name__)
Message = mavlink2.MAVLink_message
BAD_DATA = "BAD_DATA"


class Channel:
    """A link to one peer, speaking MAVLink 2 as (sysid, compid 1)."""

    def __init__(
        self,
        link: Link,
        sysid: int,
        streamable: frozenset[int],
        link_id: int,
        checker: SignatureChecker | None,
    ) -> None:
        self.link = link
        self.name = link.name
        self._parser = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._parser.robust_parsing = True
        self._sender = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._checker = checker
        configure_outgoing(self._sender, checker.key if checker else None, link_id)
        self.rates = RateTable(streamable)
        self.received = 0
        self.bad = 0
        self.sent = 0
        self.peer_sysid: int | None = None  # last sender seen on this channel
        self._out: list[bytes] = []

    @property
    def closed(self) -> bool:
        return self.link.closed

    def set_sysid(self, sysid: int) -> None:
        self._parser.srcSystem = sysid
        self._sender.srcSystem = sysid

    def set_signing(self, checker: SignatureChecker | None, link_id: int) -> None:
        self._checker = checker
        configure_outgoing(self._sender, checker.key if checker else None, link_id)

    def receive(self) -> list[Message]:
        """Decoded, accepted messages that arrived since the last call."""
        data = self.link.read()
        if not data:
            return []
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises more than MAVError on hostile input
            log.debug("%s: parser reset after %s", self.name, exc)
            self.bad += 1
            self._parser = _fresh_parser(self._parser)
            return []
        out = []
        for msg in msgs:
            if msg.get_type() == BAD_DATA:
                self.bad += 1
                continue
            if self._checker is not None:
                frame = bytes(msg.get_msgbuf())
                signed = frame[0] == 0xFD and bool(frame[2] & 0x01)
                if not self._checker.accept(frame, msg.get_msgId(), signed):
                    continue
            self.received += 1
            self.peer_sysid = msg.get_srcSystem()
            out.append(msg)
        return out

    def send(self, msg: Message | Packed) -> None:
        """Pack (with this channel's sequence number and signature) and queue for flush()."""
        sender = self._sender
        refresh_timestamp(sender)
        if type(msg) is Packed:  # telemetry: payload packed already, framed without pymavlink
            data = frame(sender, msg.msg_id, msg.crc_extra, msg.payload)
        else:
            try:
                data = msg.pack(sender)
            except Exception as exc:  # a value out of a field's range: a bug, keep flying
                log.warning("%s: cannot pack %s: %s", self.name, msg.get_type(), exc)
                return
        # pack() reads the sequence number but only MAVLink.send() advances it: do it here,
        # so that receivers can count lost frames
        sender.seq = (sender.seq + 1) % 256
        self.sent += 1
        self._out.append(data)

    def flush(self) -> None:
        """Write everything queued since the last flush in one go; never blocks."""
        if self._out:
            data = b"".join(self._out) if len(self._out) > 1 else self._out[0]
            self._out.clear()
            self.link.write(data)


def _fresh_parser(old: mavlink2.MAVLink) -> mavlink2.MAVLink:
    parser = mavlink2.MAVLink(None, srcSystem=old.srcSystem, srcComponent=old.srcComponent)
    parser.robust_parsing = True
    return parser
