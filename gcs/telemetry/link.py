"""One MAVLink link as an asyncio task: TCP client (``tcp:HOST:PORT``, reconnecting) or UDP
listener (``udpin:HOST:PORT``, replies to the last sender). No threads, no blocking reads. The
URI grammar and ``LinkError`` are ``ecoswarm_common.link_uri``'s.

Every frame received or sent goes to ``on_frame(sysid, raw_bytes, incoming)`` (for the tlogs);
every decoded message to ``on_message(link, msg)``.

Signing (``keys``: one 32-byte key per vehicle sysid): a message to vehicle N is signed with
key N (``mav`` picks the encoder by the message's target_system; this link's ``link_id``).
The GCS heartbeat goes once per keyed vehicle heard on this link (``vehicles``, kept by the
hub), signed with its key, plus one unsigned copy when there are no keys or a vehicle without
one is heard here (so no keyed vehicle sees the others' copies as forgeries). A frame from a
keyed sysid that is unsigned, wrongly signed or replayed is dropped and reported to
``on_rejected(sysid, reason)``. Sysids without a key pass, unless ``keyed_only``: then their
frames are dropped too and reported as ``unsigned`` or ``unknown_key``, and no unsigned
HEARTBEAT is sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm_common.link_uri import parse_link_uri
from ecoswarm_common.signing import (
    UNKNOWN_KEY,
    UNSIGNED,
    FreshMAVLink,
    SignatureChecker,
    configure_outgoing,
    is_signed,
)

log = logging.getLogger(__name__)
RECONNECT_S = 1.0
SCHEMES = ("tcp", "udpin")


class _Writer:
    """File-like sink pymavlink's encoder writes to."""

    def __init__(self, link: MavLink) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        self.link._write(bytes(buf))


class _Encoder(FreshMAVLink):
    """The link's sender: a message to a keyed vehicle goes through that vehicle's signing
    encoder (own key, own sequence numbers), anything else unsigned through this one."""

    def __init__(self, link: MavLink, sysid: int, compid: int, keys: dict[int, bytes],
                 link_id: int) -> None:
        super().__init__(_Writer(link), srcSystem=sysid, srcComponent=compid)
        self.robust_parsing = True
        self._link = link
        self.signed: dict[int, FreshMAVLink] = {}
        for target, key in keys.items():
            enc = FreshMAVLink(_Writer(link), srcSystem=sysid, srcComponent=compid)
            configure_outgoing(enc, key, link_id)
            self.signed[target] = enc

    def send(self, mavmsg: M.MAVLink_message, force_mavlink1: bool = False) -> None:
        target = getattr(mavmsg, "target_system", 0)
        enc = self.signed.get(target)
        if enc is None:
            super().send(mavmsg, force_mavlink1=force_mavlink1)
            return
        self._link.target_sysid = target
        enc.send(mavmsg, force_mavlink1=force_mavlink1)


class MavLink:
    def __init__(self, uri: str, sysid: int, compid: int,
                 on_message: Callable[[MavLink, M.MAVLink_message], None],
                 on_frame: Callable[[int, bytes, bool], None] | None = None,
                 heartbeat_hz: float = 1.0, keys: dict[int, bytes] | None = None,
                 link_id: int = 0,
                 on_rejected: Callable[[int, str], None] | None = None,
                 keyed_only: bool = False) -> None:
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.uri = uri
        link = parse_link_uri(uri, SCHEMES)  # LinkError if malformed
        self.scheme, self.host, self.port = link.scheme, link.host, link.port
        self.on_message = on_message
        self.on_frame = on_frame
        keys = keys or {}
        self.mav = _Encoder(self, sysid, compid, keys, link_id)
        self._checkers = {s: SignatureChecker(k) for s, k in keys.items()}
        self.on_rejected = on_rejected
        self.keyed_only = keyed_only
        self.vehicles: set[int] = set()  # vehicle sysids heard on this link (the hub adds them)
        self._parser = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._parser.robust_parsing = True
        self._transport: asyncio.BaseTransport | None = None
        self._peer: tuple | None = None
        self._task: asyncio.Task | None = None
        self._hb_task: asyncio.Task | None = None
        self.connected = asyncio.Event()
        self.target_sysid = 0  # of the last frame sent, for on_frame
        self.error: str | None = None  # why the link is down, for /health

    # -- lifecycle ----
    def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"mavlink {self.uri}")
        self._hb_task = asyncio.create_task(self._heartbeats(), name=f"heartbeat {self.uri}")

    async def stop(self) -> None:
        for t in (self._task, self._hb_task):
            if t:
                t.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await t
        if self._transport:
            self._transport.close()

    async def _run(self) -> None:
        if self.scheme == "udpin":
            loop = asyncio.get_running_loop()
            while self._transport is None:
                try:
                    self._transport, _ = await loop.create_datagram_endpoint(
                        lambda: _UdpProtocol(self), local_addr=(self.host, self.port))
                except OSError as exc:  # port taken: say so, keep trying
                    self.error = f"cannot listen on {self.host}:{self.port}: {exc.strerror}"
                    log.warning("link %s: %s", self.uri, self.error)
                    await asyncio.sleep(RECONNECT_S)
            self.error = None
            self.connected.set()
            await asyncio.Future()  # until cancelled
        while True:
            try:
                reader, writer = await asyncio.open_connection(self.host, self.port)
            except OSError as exc:
                self.error = f"cannot connect to {self.host}:{self.port}: {exc.strerror or exc}"
                log.debug("link %s: %s", self.uri, exc)
                await asyncio.sleep(RECONNECT_S)
                continue
            self.error = None
            self._transport = writer.transport
            self.connected.set()
            try:
                while data := await reader.read(65536):
                    self.feed(data)
            except OSError as exc:
                log.info("link %s lost: %s", self.uri, exc)
            finally:
                self.connected.clear()
                self._transport = None
                writer.close()
            await asyncio.sleep(RECONNECT_S)

    async def _heartbeats(self) -> None:
        while True:
            if self._transport is not None:
                self.send_heartbeats()
            await asyncio.sleep(self.heartbeat_period_s)

    def send_heartbeats(self) -> None:
        """The GCS HEARTBEAT: a signed copy per keyed vehicle heard here, unsigned if needed."""
        msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                          M.MAV_STATE_ACTIVE, 2)
        signed = self.mav.signed
        for sysid in sorted(self.vehicles & signed.keys()):
            self.target_sysid = sysid
            signed[sysid].send(msg)
        if not self.keyed_only and (not signed or any(s not in signed for s in self.vehicles)):
            self.mav.send(msg)

    # -- data ----
    def feed(self, data: bytes) -> bool:
        """Parse, verify and hand over; True if a message was accepted (with keys: a message
        from a keyed sysid that verified)."""
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception as exc:  # noqa: BLE001 - a corrupt frame must not kill the link
            log.debug("link %s: parse error %s", self.uri, exc)
            return False
        accepted = False
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            if (self._checkers or self.keyed_only) and not self._verified(msg):
                continue
            accepted = accepted or not self._checkers or msg.get_srcSystem() in self._checkers
            if self.on_frame is not None:
                self.on_frame(msg.get_srcSystem(), bytes(msg.get_msgbuf()), True)
            self.on_message(self, msg)
        return accepted

    def _verified(self, msg: M.MAVLink_message) -> bool:
        checker = self._checkers.get(msg.get_srcSystem())
        if checker is None and not self.keyed_only:
            return True
        raw = bytes(msg.get_msgbuf())
        if checker is None:  # keyed-only: no key for this sysid, whatever the frame
            reason: str | None = UNKNOWN_KEY if is_signed(raw) else UNSIGNED
        else:
            reason = checker.check(raw, msg.get_msgId(), is_signed(raw))
        if reason is not None and self.on_rejected is not None:
            self.on_rejected(msg.get_srcSystem(), reason)
        return reason is None

    def _write(self, buf: bytes) -> None:
        t = self._transport
        if t is None or t.is_closing():
            return
        if self.scheme == "udpin":
            if self._peer is None:
                return
            t.sendto(buf, self._peer)  # type: ignore[attr-defined]
        else:
            t.write(buf)  # type: ignore[attr-defined]
        if self.on_frame is not None and self.target_sysid:
            self.on_frame(self.target_sysid, buf, False)

    @property
    def writable(self) -> bool:
        return self._transport is not None and (self.scheme == "tcp" or self._peer is not None)


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: MavLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        if self.link.feed(data) or self.link._peer is None:
            self.link._peer = addr  # with keys: a sender of verified frames is the peer
