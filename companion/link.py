"""MAVLink links by URI: byte transports, frame splitting and one reader thread per link.

URIs (grammar: ``ecoswarm_common.link_uri``; the companion is the *client* of an autopilot, as
MAVProxy and mavlink-router are)::

    tcp:HOST:PORT            connect to a TCP server (the SITL, ArduPilot SITL); reconnects
                             (``tcpout:`` is the same)
    udp:HOST:PORT            send to HOST:PORT (a GCS on 14550); replies are read
    udpin:HOST:PORT          listen; replies go to every peer heard in the last 30 s
    serial:/dev/ttyX:BAUD    a serial device through pyserial (57600 baud if left out)

Frames are split here without decoding, so that the router forwards every frame byte for byte
(signature, sequence number and unknown message ids included). Frames whose id the dialect
knows are CRC-checked and decoded once (``Frame.msg``); a frame with a bad CRC is dropped and
the splitter resynchronises on the next start byte.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ecoswarm_common.link_uri import LinkError, parse_link_uri
from ecoswarm_common.sockets import listening_socket

log = logging.getLogger(__name__)
M = mavlink2
STX_V1, STX_V2 = 0xFE, 0xFD
UDPIN_PEER_EXPIRY_S = 30.0
RECONNECT_S = 0.5
MAX_FRAME_BYTES = 280
SCHEMES = ("tcp", "tcpout", "udp", "udpout", "udpin", "serial")
SERIAL_BAUD = 57600


@dataclass(frozen=True, slots=True)
class Frame:
    """One MAVLink frame as received: its bytes, header fields and the decoded message."""

    raw: bytes
    msg_id: int
    src_system: int
    src_component: int
    msg: object | None  # pymavlink message, None for ids the dialect does not know


class FrameSplitter:
    """Incremental MAVLink 1/2 frame splitter; ``feed(bytes)`` returns complete frames."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._decoder = M.MAVLink(None)
        self._decoder.robust_parsing = False
        self.bad_crc = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[Frame]:
        buf = self._buf
        buf += data
        out: list[Frame] = []
        i = 0
        n = len(buf)
        while i < n:
            b = buf[i]
            if b != STX_V2 and b != STX_V1:
                i += 1
                self.garbage_bytes += 1
                continue
            if n - i < 3:
                break
            plen = buf[i + 1]
            if b == STX_V2:
                signed = buf[i + 2] & 0x01
                size = 12 + plen + (13 if signed else 0)
            else:
                size = 8 + plen
            if n - i < size:
                break
            raw = bytes(buf[i:i + size])
            if b == STX_V2:
                msg_id = raw[7] | raw[8] << 8 | raw[9] << 16
                sysid, compid = raw[5], raw[6]
            else:
                msg_id, sysid, compid = raw[5], raw[3], raw[4]
            msg = None
            if msg_id in M.mavlink_map:
                try:
                    msg = self._decoder.decode(bytearray(raw))
                except Exception:  # bad CRC or length: not a frame, resync after this byte
                    self.bad_crc += 1
                    i += 1
                    continue
            out.append(Frame(raw, msg_id, sysid, compid, msg))
            i += size
        del buf[:i]
        return out


# -- transports -----------------------------------------------------------------------------
class Transport:
    """Bytes in and out; ``read`` blocks at most ``timeout_s`` and returns b"" on timeout."""

    uri: str

    def read(self, timeout_s: float) -> bytes:
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class TcpClient(Transport):
    def __init__(self, host: str, port: int) -> None:
        self.uri = f"tcp:{host}:{port}"
        self._addr = (host, port)
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._closed = False
        self._connect()

    def _connect(self) -> bool:
        try:
            sock = socket.create_connection(self._addr, timeout=1.0)
        except OSError:
            return False
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        return True

    def read(self, timeout_s: float) -> bytes:
        sock = self._sock
        if sock is None:
            if self._closed or not self._connect():
                time.sleep(min(timeout_s, RECONNECT_S))
            return b""
        sock.settimeout(timeout_s)
        try:
            data = sock.recv(65536)
        except TimeoutError:
            return b""
        except OSError:
            data = b""
        if not data:  # peer closed: drop the socket, reconnect on the next read
            self._drop()
        return data

    def _drop(self) -> None:
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None

    def write(self, data: bytes) -> None:
        with self._lock:
            sock = self._sock
            if sock is None:
                return
            try:
                sock.sendall(data)
            except OSError:
                sock.close()
                self._sock = None

    def close(self) -> None:
        self._closed = True
        self._drop()


class UdpOut(Transport):
    def __init__(self, host: str, port: int) -> None:
        self.uri = f"udp:{host}:{port}"
        self._addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("0.0.0.0", 0))

    def read(self, timeout_s: float) -> bytes:
        self._sock.settimeout(timeout_s)
        try:
            return self._sock.recv(65536)
        except (TimeoutError, ConnectionRefusedError):
            return b""
        except OSError:
            time.sleep(timeout_s)
            return b""

    def write(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # nobody listening: lost, as on a radio
            self._sock.sendto(data, self._addr)

    def close(self) -> None:
        self._sock.close()


class UdpIn(Transport):
    def __init__(self, host: str, port: int) -> None:
        self._sock = listening_socket(f"udpin:{host}:{port}", host, port, stream=False,
                                      blocking=True)
        self.port = self._sock.getsockname()[1]
        self.uri = f"udpin:{host}:{self.port}"
        self._peers: dict[tuple[str, int], float] = {}

    def read(self, timeout_s: float) -> bytes:
        self._sock.settimeout(timeout_s)
        try:
            data, addr = self._sock.recvfrom(65536)
        except (TimeoutError, ConnectionRefusedError):
            return b""
        except OSError:
            time.sleep(timeout_s)
            return b""
        self._peers[addr] = time.monotonic()
        return data

    def write(self, data: bytes) -> None:
        now = time.monotonic()
        for addr, heard in list(self._peers.items()):
            if now - heard > UDPIN_PEER_EXPIRY_S:
                self._peers.pop(addr, None)
                continue
            with contextlib.suppress(OSError):
                self._sock.sendto(data, addr)

    def close(self) -> None:
        self._sock.close()


class Serial(Transport):
    def __init__(self, device: str, baud: int) -> None:
        import serial  # pyserial

        self.uri = f"serial:{device}:{baud}"
        try:
            self._dev = serial.Serial(device, baud, timeout=0.05, write_timeout=1.0)
        except (serial.SerialException, ValueError) as exc:
            raise LinkError(f"serial:{device}:{baud}: {exc}") from exc
        self._lock = threading.Lock()

    def read(self, timeout_s: float) -> bytes:
        try:
            self._dev.timeout = timeout_s
            first = self._dev.read(1)
            if not first:
                return b""
            waiting = self._dev.in_waiting
            return first + (self._dev.read(waiting) if waiting else b"")
        except (OSError, TypeError):
            time.sleep(timeout_s)
            return b""

    def write(self, data: bytes) -> None:
        with self._lock:
            try:
                self._dev.write(data)
            except Exception:  # SerialTimeoutException: the far end does not read
                log.warning("%s: write timed out, frame dropped", self.uri)

    def close(self) -> None:
        self._dev.close()


def open_transport(uri: str) -> Transport:
    """Open the transport a URI names (module docstring); LinkError if it cannot."""
    link = parse_link_uri(uri, SCHEMES)
    if link.scheme in ("tcp", "tcpout"):
        return TcpClient(*link.address)
    if link.scheme in ("udp", "udpout"):
        return UdpOut(*link.address)
    if link.scheme == "udpin":
        return UdpIn(*link.address)
    return Serial(link.device, link.baud or SERIAL_BAUD)


# -- a link: transport + reader thread ---------------------------------------------------------
class Link:
    """A transport with a reader thread that hands every frame to ``on_frame(link, frame)``."""

    def __init__(self, name: str, role: str, transport: Transport,
                 on_frame: Callable[[Link, Frame], None]) -> None:
        self.name = name
        self.role = role  # "autopilot" or "gcs"
        self.transport = transport
        self.uri = transport.uri
        self._on_frame = on_frame
        self._splitter = FrameSplitter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"link {name}", daemon=True)
        self.frames_in = 0
        self.frames_out = 0
        self.last_rx_wall_s: float | None = None
        self.sysids_seen: set[int] = set()

    def start(self) -> None:
        self._thread.start()

    def send(self, data: bytes) -> None:
        self.frames_out += 1
        self.transport.write(data)

    def _run(self) -> None:
        from companion.clock import raise_thread_priority

        raise_thread_priority()
        while not self._stop.is_set():
            data = self.transport.read(0.05)
            if not data:
                continue
            self.last_rx_wall_s = time.monotonic()
            for frame in self._splitter.feed(data):
                self.frames_in += 1
                self.sysids_seen.add(frame.src_system)
                try:
                    self._on_frame(self, frame)
                except Exception:  # one bad message must not stop the link
                    log.exception("%s: handling message %d failed", self.name, frame.msg_id)

    def close(self) -> None:
        self._stop.set()
        self.transport.close()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)
