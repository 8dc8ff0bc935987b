"""Byte transports behind one URI-dispatched interface (like cflib's ``crtp``).

A :class:`Port` is where a vehicle listens or sends (a TCP server, a UDP socket, a serial
device, an in-memory loopback); each peer it talks to is a :class:`Link`. Everything is
non-blocking: :meth:`Port.poll` moves whatever bytes are waiting into the links' inboxes and
accepts new peers, :meth:`Link.write` never waits (a peer that does not read loses frames,
the vehicle keeps flying).

URIs (grammar and ``LinkError``: ``ecoswarm_common.link_uri``)::

    tcp:HOST:PORT            TCP server, several clients at once (PORT 0: any free port)
    udp:HOST:PORT            UDP out to a GCS; replies to the same socket are read
    udpin:HOST:PORT          UDP listen; every sender address is a link
    serial:/dev/ttyX:BAUD    serial device through pyserial (115200 baud if left out)
    loop:NAME                in-memory loopback; the other end is ``loopback_client(NAME)``
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections import deque

from ecoswarm_common.link_uri import LinkError, parse_link_uri
from ecoswarm_common.sockets import listening_socket

MAX_BACKLOG_BYTES = 1 << 20  # a link that falls this far behind drops new frames
MAX_READ_BYTES = 1 << 16  # read at most this much per link per poll: a flood cannot stall
MAX_DATAGRAMS = 64  # UDP datagrams per poll
UDPIN_PEER_EXPIRY_S = 30.0  # wall seconds of silence before a udpin peer is forgotten
UDPIN_MAX_PEERS = 16
TCP_MAX_CLIENTS = 32
SCHEMES = ("tcp", "udp", "udpout", "udpin", "serial", "loop")
SERIAL_BAUD = 115200


class Link:
    """One byte pipe to one peer. Subclasses implement :meth:`_send`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.closed = False
        self._inbox: list[bytes] = []
        self._backlog = bytearray()

    def read(self) -> bytes:
        """Bytes received since the last call (b"" if none)."""
        if not self._inbox:
            return b""
        data = b"".join(self._inbox)
        self._inbox.clear()
        return data

    def write(self, data: bytes) -> None:
        """Queue ``data`` (a whole frame) and send what the OS takes now; never blocks."""
        if self.closed:
            return
        if self._backlog:
            if len(self._backlog) + len(data) > MAX_BACKLOG_BYTES:
                return
            self._backlog += data
            self.flush()
            return
        sent = self._send(data)
        if sent < len(data):
            self._backlog += data[sent:]

    def flush(self) -> None:
        """Send queued bytes that an earlier write could not hand to the OS."""
        if self._backlog and not self.closed:
            sent = self._send(bytes(self._backlog))
            del self._backlog[:sent]

    def _send(self, data: bytes) -> int:
        raise NotImplementedError

    def _deliver(self, data: bytes) -> None:
        self._inbox.append(data)

    def close(self) -> None:
        self.closed = True


class Port:
    """A place the vehicle talks through; owns zero or more links."""

    uri: str

    def poll(self) -> None:
        """Accept peers and move received bytes into the links; never blocks."""

    def links(self) -> list[Link]:
        raise NotImplementedError

    def fileno_list(self) -> list[int]:
        """File descriptors to wait on with ``select`` (empty if the port cannot be waited on)."""
        return []

    def close(self) -> None:
        for link in self.links():
            link.close()


# -- sockets ------------------------------------------------------------------------------------
class _SocketLink(Link):
    def __init__(self, name: str, sock: socket.socket) -> None:
        super().__init__(name)
        self.sock = sock

    def _send(self, data: bytes) -> int:
        try:
            return self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self.close()
            return len(data)

    def close(self) -> None:
        if not self.closed:
            super().close()
            self.sock.close()


class TcpServerPort(Port):
    """A TCP server; each accepted client is a link, dropped when it disconnects."""

    def __init__(self, host: str, port: int) -> None:
        self._server = listening_socket(f"tcp:{host}:{port}", host, port, stream=True)
        self.host, self.port = self._server.getsockname()[:2]
        self.uri = f"tcp:{self.host}:{self.port}"
        self._clients: list[_SocketLink] = []

    def poll(self) -> None:
        # one select instead of an accept() and a recv() per client that mostly raise
        # BlockingIOError: the server polls every couple of milliseconds
        socks = [self._server] + [c.sock for c in self._clients if not c.closed]
        try:
            readable = set(select.select(socks, [], [], 0)[0])
        except (OSError, ValueError):  # a socket closed under us: try them all
            readable = set(socks)
        if self._server in readable:
            readable.update(self._accept())  # a new client's first bytes are read at once
        for link in self._clients:
            link.flush()
            if link.closed or link.sock not in readable:
                continue
            try:
                data = link.sock.recv(MAX_READ_BYTES)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                link.close()
                continue
            if not data:
                link.close()
                continue
            link._deliver(data)
        self._clients = [c for c in self._clients if not c.closed]

    def _accept(self) -> list[socket.socket]:
        new = []
        while True:
            try:
                sock, addr = self._server.accept()
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if len(self._clients) >= TCP_MAX_CLIENTS:
                sock.close()
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(_SocketLink(f"tcp client {addr[0]}:{addr[1]}", sock))
            new.append(sock)
        return new

    def links(self) -> list[Link]:
        return list(self._clients)

    def fileno_list(self) -> list[int]:
        return [self._server.fileno()] + [c.sock.fileno() for c in self._clients]

    def close(self) -> None:
        super().close()
        self._server.close()


class _UdpPeerLink(Link):
    def __init__(self, name: str, sock: socket.socket, address: tuple[str, int]) -> None:
        super().__init__(name)
        self._sock = sock
        self.address = address
        self.last_heard = time.monotonic()

    def _send(self, data: bytes) -> int:
        # nobody listening yet, or buffer full: a lost datagram, as on a radio
        with contextlib.suppress(OSError):
            self._sock.sendto(data, self.address)
        return len(data)


class UdpOutPort(Port):
    """Send to a fixed address (a GCS on 14550); whatever comes back is read on one link."""

    def __init__(self, host: str, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._sock.bind(("0.0.0.0", 0))
        self.uri = f"udp:{host}:{port}"
        self._link = _UdpPeerLink(f"udp out {host}:{port}", self._sock, (host, port))

    def poll(self) -> None:
        for _ in range(MAX_DATAGRAMS):
            try:
                data, _ = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from an earlier send
                continue
            self._link._deliver(data)

    def links(self) -> list[Link]:
        return [self._link]

    def fileno_list(self) -> list[int]:
        return [self._sock.fileno()]

    def close(self) -> None:
        super().close()
        self._sock.close()


class UdpInPort(Port):
    """Listen on a UDP address; every sender becomes a link (forgotten after silence)."""

    def __init__(self, host: str, port: int) -> None:
        self._sock = listening_socket(f"udpin:{host}:{port}", host, port, stream=False)
        self.host, self.port = self._sock.getsockname()[:2]
        self.uri = f"udpin:{self.host}:{self.port}"
        self._peers: dict[tuple[str, int], _UdpPeerLink] = {}

    def poll(self) -> None:
        now = time.monotonic()
        for _ in range(MAX_DATAGRAMS):
            try:
                data, addr = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue
            link = self._peers.get(addr)
            if link is None:
                if len(self._peers) >= UDPIN_MAX_PEERS:
                    continue
                link = _UdpPeerLink(f"udpin peer {addr[0]}:{addr[1]}", self._sock, addr)
                self._peers[addr] = link
            link.last_heard = now
            link._deliver(data)
        for addr, link in list(self._peers.items()):
            if now - link.last_heard > UDPIN_PEER_EXPIRY_S:
                link.close()
                del self._peers[addr]

    def links(self) -> list[Link]:
        return list(self._peers.values())

    def fileno_list(self) -> list[int]:
        return [self._sock.fileno()]

    def close(self) -> None:
        super().close()
        self._sock.close()


# -- serial -------------------------------------------------------------------------------------
class _SerialLink(Link):
    def __init__(self, name: str, device: object) -> None:
        super().__init__(name)
        self.device = device

    def _send(self, data: bytes) -> int:
        try:
            return int(self.device.write(data) or 0)  # type: ignore[attr-defined]
        except Exception:  # pyserial raises SerialTimeoutException / SerialException
            return 0


class SerialPort(Port):
    """A serial device (or one end of a pty pair) through pyserial, non-blocking."""

    def __init__(self, device: str, baud: int) -> None:
        import serial  # pyserial; imported here so sockets-only users do not need it

        try:
            self._dev = serial.Serial(device, baud, timeout=0, write_timeout=0)
        except (serial.SerialException, ValueError) as exc:
            raise LinkError(f"serial:{device}:{baud}: {exc}") from exc
        self.uri = f"serial:{device}:{baud}"
        self._link = _SerialLink(f"serial {device}", self._dev)

    def poll(self) -> None:
        self._link.flush()
        try:
            waiting = min(self._dev.in_waiting, MAX_READ_BYTES)
            if waiting:
                self._link._deliver(self._dev.read(waiting))
        except OSError:
            pass

    def links(self) -> list[Link]:
        return [self._link]

    def fileno_list(self) -> list[int]:
        return [self._dev.fileno()]

    def close(self) -> None:
        super().close()
        self._dev.close()


# -- in-memory loopback -------------------------------------------------------------------------
class LoopbackLink(Link):
    """One end of an in-memory pipe; what one end writes, the other reads."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.peer: LoopbackLink | None = None
        self._queue: deque[bytes] = deque()

    def _send(self, data: bytes) -> int:
        if self.peer is not None:
            self.peer._queue.append(data)
        return len(data)

    def read(self) -> bytes:
        while self._queue:
            self._inbox.append(self._queue.popleft())
        return super().read()


_LOOPBACKS: dict[str, LoopbackLink] = {}


class LoopbackPort(Port):
    """The vehicle end of a named in-memory pipe (for tests without sockets)."""

    def __init__(self, name: str) -> None:
        self.uri = f"loop:{name}"
        vehicle_end, client_end = LoopbackLink(f"loop {name}"), LoopbackLink(f"loop {name} peer")
        vehicle_end.peer, client_end.peer = client_end, vehicle_end
        self._link = vehicle_end
        _LOOPBACKS[name] = client_end

    def links(self) -> list[Link]:
        return [self._link]


def loopback_client(name: str) -> LoopbackLink:
    """The client end of the loopback port opened as ``loop:NAME``."""
    try:
        return _LOOPBACKS[name]
    except KeyError:
        raise LinkError(f"loop:{name}: no such loopback port is open") from None


# -- dispatch -----------------------------------------------------------------------------------
def open_port(uri: str) -> Port:
    """Open the port a URI names (see the module docstring); LinkError if it cannot."""
    link = parse_link_uri(uri, SCHEMES)
    if link.scheme == "tcp":
        return TcpServerPort(*link.address)
    if link.scheme in ("udp", "udpout"):
        return UdpOutPort(*link.address)
    if link.scheme == "udpin":
        return UdpInPort(*link.address)
    if link.scheme == "serial":
        return SerialPort(link.device, link.baud or SERIAL_BAUD)
    return LoopbackPort(link.device)
