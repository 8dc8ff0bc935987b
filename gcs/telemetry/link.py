"""One MAVLink link as an asyncio task: TCP client (``tcp:HOST:PORT``, reconnecting) or UDP
listener (``udpin:HOST:PORT``, replies to the last sender). No threads, no blocking reads.

Every frame received or sent goes to ``on_frame(sysid, raw_bytes, incoming)`` (for the tlogs);
every decoded message to ``on_message(link, msg)``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as M

log = logging.getLogger(__name__)
RECONNECT_S = 1.0


class LinkError(RuntimeError):
    pass


def parse_uri(uri: str) -> tuple[str, str, int]:
    scheme, _, rest = uri.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "udpin") or not host or not port.isdigit():
        raise LinkError(f"link {uri!r}: expected tcp:HOST:PORT or udpin:HOST:PORT")
    return scheme, host, int(port)


class _Writer:
    """File-like sink pymavlink's encoder writes to."""

    def __init__(self, link: MavLink) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        self.link._write(bytes(buf))


class MavLink:
    def __init__(self, uri: str, sysid: int, compid: int,
                 on_message: Callable[[MavLink, M.MAVLink_message], None],
                 on_frame: Callable[[int, bytes, bool], None] | None = None,
                 heartbeat_hz: float = 1.0) -> None:
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.uri = uri
        self.scheme, self.host, self.port = parse_uri(uri)
        self.on_message = on_message
        self.on_frame = on_frame
        self.mav = M.MAVLink(_Writer(self), srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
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
                self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                        M.MAV_STATE_ACTIVE)
            await asyncio.sleep(self.heartbeat_period_s)

    # -- data ----
    def feed(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception as exc:  # noqa: BLE001 - a corrupt frame must not kill the link
            log.debug("link %s: parse error %s", self.uri, exc)
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            if self.on_frame is not None:
                self.on_frame(msg.get_srcSystem(), bytes(msg.get_msgbuf()), True)
            self.on_message(self, msg)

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
        self.link._peer = addr
        self.link.feed(data)
