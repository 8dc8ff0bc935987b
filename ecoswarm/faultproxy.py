"""A MAVLink fault proxy: a lossy radio between two endpoints on loopback, reproducibly.

UDP (``FaultProxy.udp``): listens on ``listen``; datagrams from clients go to ``target``, and
the target's replies go back to every client heard in the last 30 s. TCP (``FaultProxy.tcp``):
each accepted client gets its own connection to ``target``. Bytes are split into whole MAVLink
frames with :class:`companion.link.FrameSplitter` and the faults act on frames, never inside
one, so a TCP stream stays parseable (a lossy radio modem bridged to TCP). Bytes that are not
a valid frame (bad CRC, garbage) are not forwarded.

Faults are per direction (``to_target``: client -> target, ``to_client``: target -> client),
drawn from a seeded RNG per direction (same seed, same traffic -> same decisions):

- drop: each frame lost with ``drop_p``;
- duplicate: each frame sent twice with ``duplicate_p``;
- reorder: a frame held with ``reorder_p`` and released after the next ``reorder_after``
  frames, or ``reorder_window_ms`` after it arrived, whichever comes first;
- delay: ``delay_ms`` + uniform [0, ``jitter_ms``]; frames keep their order (a delayed frame
  holds those behind it, as a radio's queue does);
- cut: scheduled :class:`Outage` windows or ``cut()`` / ``restore()``; in a cut, frames are
  lost (``CutMode.LOSE``), held until the restore (``STALL``), or, for TCP, the connections are
  closed and new ones refused until the restore (``CLOSE``; UDP treats it as ``LOSE``);
- targeted: ``drop_when(direction, predicate)`` also drops the frames a predicate picks
  (e.g. the first COMMAND_ACK of a take-off).

One thread runs a ``selectors`` loop (no blocking socket call in it but the loopback
``connect`` at accept); the proxy is a context manager::

    with FaultProxy.tcp(target=("127.0.0.1", sitl_port), to_target=Faults(drop_p=0.1),
                        to_client=Faults(drop_p=0.1), seed=1) as proxy:
        conn = mavutil.mavlink_connection(proxy.uri)
        ...
        print(proxy.stats())

CLI: ``ecoswarm faultproxy --tcp --target 127.0.0.1:5760 --listen 127.0.0.1:5770 --drop 0.1``.
"""

from __future__ import annotations

import argparse
import contextlib
import enum
import math
import random
import selectors
import socket
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field, fields

from companion.link import FrameSplitter
from ecoswarm_common.link_uri import LinkError, parse_host_port
from ecoswarm_common.sockets import listening_socket

TO_TARGET, TO_CLIENT = "to_target", "to_client"
DIRECTIONS = (TO_TARGET, TO_CLIENT)
UDP_CLIENT_EXPIRY_S = 30.0
LOOP_PERIOD_S = 0.002  # longest sleep of the loop when nothing is due (delay resolution)
TCP_BUFFER_BYTES = 1 << 20  # a client that does not read loses frames beyond this backlog


class FaultConfigError(ValueError):
    """A fault setting or address out of range; the message names the setting and value."""


class CutMode(enum.Enum):
    LOSE = "lose"  # frames sent during the cut are lost (out of radio range)
    STALL = "stall"  # frames are held and delivered in order when the link returns
    CLOSE = "close"  # TCP: connections closed, new ones refused until restore


@dataclass(frozen=True, slots=True)
class Faults:
    """What one direction does to frames: probabilities in [0, 1], times in milliseconds."""

    drop_p: float = 0.0
    duplicate_p: float = 0.0
    reorder_p: float = 0.0
    reorder_after: int = 1  # frames that overtake a held frame
    reorder_window_ms: float = 50.0  # a held frame is released this long after arrival at most
    delay_ms: float = 0.0
    jitter_ms: float = 0.0

    def __post_init__(self) -> None:
        for name in ("drop_p", "duplicate_p", "reorder_p"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise FaultConfigError(f"{name}={value!r}: a probability must be in [0, 1]")
        for name in ("reorder_window_ms", "delay_ms", "jitter_ms"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise FaultConfigError(f"{name}={value!r}: must be a finite number >= 0 ms")
        if not isinstance(self.reorder_after, int) or self.reorder_after < 1:
            raise FaultConfigError(f"reorder_after={self.reorder_after!r}: must be an integer "
                                   ">= 1 (frames that overtake a held one)")


@dataclass(frozen=True, slots=True)
class Outage:
    """A scheduled cut: from ``start_s`` after the proxy started, for ``duration_s``."""

    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise FaultConfigError(f"outage start_s={self.start_s!r}: must be >= 0 s")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise FaultConfigError(f"outage duration_s={self.duration_s!r}: must be > 0 s")

    def active(self, since_start_s: float) -> bool:
        return self.start_s <= since_start_s < self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Frame counters of one direction since the proxy started."""

    frames_in: int = 0
    frames_out: int = 0  # written to a socket (duplicates included)
    dropped: int = 0  # by drop_p
    cut_dropped: int = 0  # lost in a cut (LOSE / CLOSE)
    duplicated: int = 0
    reordered: int = 0  # held back and overtaken
    delayed: int = 0  # sent later than they arrived by delay / jitter
    overflowed: int = 0  # TCP: lost because the receiver did not read (backlog full)
    bytes_in: int = 0
    bytes_out: int = 0


@dataclass(slots=True)
class _Counts:
    values: dict[str, int] = field(default_factory=lambda: {f.name: 0 for f in
                                                            fields(LinkStats)})
    msg_in: Counter = field(default_factory=Counter)  # message id -> frames in
    msg_out: Counter = field(default_factory=Counter)  # message id -> frames sent
    msg_lost: Counter = field(default_factory=Counter)  # message id -> dropped or cut

    def add(self, name: str, n: int = 1) -> None:
        self.values[name] += n


def msg_id_of(raw: bytes) -> int:
    """The message id in a MAVLink 1 or 2 frame's header."""
    return raw[7] | raw[8] << 8 | raw[9] << 16 if raw[0] == 0xFD else raw[5]


class _Channel:
    """One direction of one connection: faults in, (due time, frame) out in send order."""

    def __init__(self, faults: Faults, rng: random.Random, counts: _Counts) -> None:
        self.faults, self.rng, self.counts = faults, rng, counts
        self.splitter = FrameSplitter()
        self.out: deque[tuple[float, bytes]] = deque()  # due times never decrease
        self.held: list[list] = []  # [raw, frames still to overtake, release time]
        self.stalled: list[bytes] = []
        self.drop_when: Callable[[bytes], bool] | None = None
        self._last_due_s = 0.0
        self._delayed_due_s = 0.0  # when the last frame held back by a delay goes out

    def feed(self, data: bytes, now_s: float, cut: CutMode | None,
             datagram: bool = False) -> None:
        """Bytes received; a datagram is whole (a partial frame at its end is not kept)."""
        self.counts.add("bytes_in", len(data))
        splitter = FrameSplitter() if datagram else self.splitter
        for frame in splitter.feed(data):
            self.push(frame.raw, now_s, cut)

    def push(self, raw: bytes, now_s: float, cut: CutMode | None) -> None:
        f, rng, c = self.faults, self.rng, self.counts
        c.add("frames_in")
        msg_id = msg_id_of(raw)
        c.msg_in[msg_id] += 1
        if cut is CutMode.STALL:
            self.stalled.append(raw)
            return
        if cut is not None:
            c.add("cut_dropped")
            c.msg_lost[msg_id] += 1
            return
        if (f.drop_p and rng.random() < f.drop_p) or (self.drop_when and self.drop_when(raw)):
            c.add("dropped")
            c.msg_lost[msg_id] += 1
            return
        if f.reorder_p and rng.random() < f.reorder_p:
            self.held.append([raw, f.reorder_after, now_s + f.reorder_window_ms * 1e-3])
            c.add("reordered")
            return
        self._emit(raw, now_s)
        for h in list(self.held):
            h[1] -= 1
            if h[1] <= 0:
                self.held.remove(h)
                self._emit(h[0], now_s)

    def _emit(self, raw: bytes, now_s: float) -> None:
        f = self.faults
        copies = 2 if f.duplicate_p and self.rng.random() < f.duplicate_p else 1
        if copies == 2:
            self.counts.add("duplicated")
        delay_s = (f.delay_ms + (self.rng.uniform(0.0, f.jitter_ms) if f.jitter_ms else 0.0)) \
            * 1e-3
        due = max(now_s + delay_s, self._last_due_s)
        # later than it came by a delay, its own or one it queues behind (order is kept); a
        # late timestamp on a loaded host is not a delay of ours
        if delay_s > 0 or self._delayed_due_s > now_s + 1e-3:
            self.counts.add("delayed")
            self._delayed_due_s = due
        self._last_due_s = due
        for _ in range(copies):
            self.out.append((due, raw))

    def restore(self, now_s: float) -> None:
        """The cut ended: a stalled backlog goes out now, in order."""
        for raw in self.stalled:
            self._emit(raw, now_s)
        self.stalled.clear()

    def due(self, now_s: float) -> list[bytes]:
        for h in [h for h in self.held if h[2] <= now_s]:
            self.held.remove(h)
            self._emit(h[0], now_s)
        frames = []
        while self.out and self.out[0][0] <= now_s:
            frames.append(self.out.popleft()[1])
        return frames

    def next_due_s(self) -> float:
        times = [self.out[0][0]] if self.out else []
        times += [h[2] for h in self.held]
        return min(times, default=math.inf)


class _TcpPair:
    def __init__(self, client: socket.socket, upstream: socket.socket,
                 channels: dict[str, _Channel]) -> None:
        self.client, self.upstream, self.channels = client, upstream, channels
        self.pending = {TO_TARGET: bytearray(), TO_CLIENT: bytearray()}
        self.closed = False

    def sock_for(self, direction: str) -> socket.socket:
        return self.upstream if direction == TO_TARGET else self.client


class FaultProxy:
    """The proxy (module docstring). Build with :meth:`udp` or :meth:`tcp` (``LinkError`` if it
    cannot listen); ``start()`` or ``with``; ``stats()`` any time; ``stop()`` closes every
    socket."""

    def __init__(self, kind: str, target: tuple[str, int], listen: tuple[str, int],
                 to_target: Faults, to_client: Faults, seed: int,
                 outages: tuple[Outage, ...], cut_mode: CutMode,
                 tap: Callable[[str, bytes], None] | None = None) -> None:
        if kind not in ("udp", "tcp"):
            raise FaultConfigError(f"kind={kind!r}: expected 'udp' or 'tcp'")
        for name, addr in (("target", target), ("listen", listen)):
            _check_address(name, addr)
        for name, value in (("to_target", to_target), ("to_client", to_client)):
            if not isinstance(value, Faults):
                raise FaultConfigError(f"{name}={value!r}: expected a Faults")
        if not isinstance(cut_mode, CutMode):
            raise FaultConfigError(f"cut_mode={cut_mode!r}: expected a CutMode")
        self.kind, self.target = kind, target
        self.faults = {TO_TARGET: to_target, TO_CLIENT: to_client}
        self.seed = seed
        self.outages = tuple(outages)
        self.cut_mode = cut_mode
        self.tap = tap  # called with (direction, frame) for every frame sent, in the loop thread
        self._rng = {d: random.Random(f"{seed}:{d}") for d in DIRECTIONS}
        self._counts = {d: _Counts() for d in DIRECTIONS}
        self._drop_when: dict[str, Callable[[bytes], bool] | None] = dict.fromkeys(DIRECTIONS)
        self._sel = selectors.DefaultSelector()
        self._manual_cut = False
        self._cut_now: CutMode | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._pairs: list[_TcpPair] = []
        self._udp_clients: dict[tuple[str, int], float] = {}
        self._listen = listening_socket(f"{kind}:{listen[0]}:{listen[1]}", *listen,
                                        stream=kind == "tcp", reuse_address=kind == "tcp")
        self.address: tuple[str, int] = self._listen.getsockname()[:2]
        if kind == "udp":
            self._upstream = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._upstream.bind((listen[0], 0))
            self._upstream.setblocking(False)
            self._udp = {d: self._channel(d) for d in DIRECTIONS}
            self._sel.register(self._listen, selectors.EVENT_READ, self._on_udp_client)
            self._sel.register(self._upstream, selectors.EVENT_READ, self._on_udp_target)
        else:
            self._sel.register(self._listen, selectors.EVENT_READ, self._on_accept)

    @classmethod
    def udp(cls, target: tuple[str, int], listen: tuple[str, int] = ("127.0.0.1", 0), *,
            to_target: Faults | None = None, to_client: Faults | None = None, seed: int = 0,
            outages: tuple[Outage, ...] = (), cut_mode: CutMode = CutMode.LOSE,
            tap: Callable[[str, bytes], None] | None = None) -> FaultProxy:
        return cls("udp", target, listen, to_target or Faults(), to_client or Faults(), seed,
                   outages, cut_mode, tap)

    @classmethod
    def tcp(cls, target: tuple[str, int], listen: tuple[str, int] = ("127.0.0.1", 0), *,
            to_target: Faults | None = None, to_client: Faults | None = None, seed: int = 0,
            outages: tuple[Outage, ...] = (), cut_mode: CutMode = CutMode.LOSE,
            tap: Callable[[str, bytes], None] | None = None) -> FaultProxy:
        return cls("tcp", target, listen, to_target or Faults(), to_client or Faults(), seed,
                   outages, cut_mode, tap)

    # -- public ----------------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self.address[1]

    @property
    def udp_clients(self) -> list[tuple[str, int]]:
        """UDP clients heard (source addresses), oldest first; empty for TCP."""
        return list(self._udp_clients)

    @property
    def uri(self) -> str:
        """What a client passes to pymavlink / the companion / the GCS to go through us."""
        scheme = "tcp" if self.kind == "tcp" else "udp"
        return f"{scheme}:{self.address[0]}:{self.address[1]}"

    def start(self) -> FaultProxy:
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"faultproxy {self.port}",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        for pair in self._pairs:
            self._close_pair(pair)
        for sock in [self._listen] + ([self._upstream] if self.kind == "udp" else []):
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(sock)
            sock.close()
        self._sel.close()

    def __enter__(self) -> FaultProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def cut(self) -> None:
        """Start an outage now (until ``restore()``), in ``cut_mode``."""
        self._manual_cut = True

    def restore(self) -> None:
        self._manual_cut = False

    def set_faults(self, direction: str, faults: Faults) -> None:
        """Change one direction's faults from now on (the RNG stream goes on)."""
        if direction not in DIRECTIONS or not isinstance(faults, Faults):
            raise FaultConfigError(f"set_faults({direction!r}, {faults!r}): expected one of "
                                   f"{DIRECTIONS} and a Faults")
        self.faults[direction] = faults
        for ch in self._channels(direction):
            ch.faults = faults

    def drop_when(self, direction: str, predicate: Callable[[bytes], bool] | None) -> None:
        """Also drop the frames of ``direction`` for which ``predicate(frame)`` is true (a
        targeted fault: "lose the first take-off ACK"); None removes it. Runs in the loop."""
        if direction not in DIRECTIONS:
            raise FaultConfigError(f"direction {direction!r}: expected one of {DIRECTIONS}")
        self._drop_when[direction] = predicate
        for ch in self._channels(direction):
            ch.drop_when = predicate

    def stats(self, direction: str | None = None) -> dict[str, LinkStats] | LinkStats:
        """Counters of one direction, or of both as {direction: LinkStats}."""
        if direction is not None:
            if direction not in DIRECTIONS:
                raise FaultConfigError(f"direction {direction!r}: expected one of {DIRECTIONS}")
            return LinkStats(**self._counts[direction].values)
        return {d: LinkStats(**self._counts[d].values) for d in DIRECTIONS}

    def message_counts(self, direction: str) -> dict[int, tuple[int, int, int]]:
        """Per message id: (frames in, frames sent, frames lost) in one direction."""
        c = self._counts[direction]
        return {i: (c.msg_in[i], c.msg_out[i], c.msg_lost[i]) for i in set(c.msg_in)}

    @property
    def cut_active(self) -> bool:
        return self._cut_now is not None

    # -- internals ---------------------------------------------------------------------------
    def _channel(self, direction: str) -> _Channel:
        ch = _Channel(self.faults[direction], self._rng[direction], self._counts[direction])
        ch.drop_when = self._drop_when[direction]
        return ch

    def _channels(self, direction: str) -> list[_Channel]:
        if self.kind == "udp":
            return [self._udp[direction]]
        return [p.channels[direction] for p in self._pairs]

    def _cut_state(self, now_s: float) -> CutMode | None:
        scheduled = any(o.active(now_s - self._t0) for o in self.outages)
        if not (self._manual_cut or scheduled):
            return None
        if self.cut_mode is CutMode.CLOSE and self.kind == "udp":
            return CutMode.LOSE
        return self.cut_mode

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            cut = self._cut_state(now)
            if cut != self._cut_now:
                self._on_cut_change(self._cut_now, cut, now)
                self._cut_now = cut
            nxt = min((ch.next_due_s() for d in DIRECTIONS for ch in self._channels(d)),
                      default=math.inf)
            timeout = max(0.0, min(LOOP_PERIOD_S, nxt - now))
            for key, _ in self._sel.select(timeout):
                try:
                    key.data(key.fileobj)
                except OSError:  # a peer vanished between select and use
                    continue
            self._release(time.monotonic())

    def _on_cut_change(self, was: CutMode | None, now_cut: CutMode | None, now_s: float) -> None:
        if now_cut is CutMode.CLOSE:
            for pair in list(self._pairs):
                self._close_pair(pair)
        if now_cut is None and was is CutMode.STALL:
            for d in DIRECTIONS:
                for ch in self._channels(d):
                    ch.restore(now_s)

    def _release(self, now_s: float) -> None:
        if self.kind == "udp":
            for frame in self._udp[TO_TARGET].due(now_s):
                self._udp_send(self._upstream, frame, [self.target], TO_TARGET)
            frames = self._udp[TO_CLIENT].due(now_s)
            if frames:
                live = [a for a, t in self._udp_clients.items()
                        if now_s - t < UDP_CLIENT_EXPIRY_S]
                for frame in frames:
                    self._udp_send(self._listen, frame, live, TO_CLIENT)
            return
        for pair in list(self._pairs):
            for d in DIRECTIONS:
                for frame in pair.channels[d].due(now_s):
                    if len(pair.pending[d]) < TCP_BUFFER_BYTES:
                        pair.pending[d] += frame
                        self._sent(d, frame)
                    else:
                        self._counts[d].add("overflowed")
                self._flush(pair, d)

    def _udp_send(self, sock: socket.socket, frame: bytes, addrs: list, direction: str) -> None:
        for addr in addrs:
            with contextlib.suppress(OSError):  # nobody listening: lost, as on a radio
                sock.sendto(frame, addr)
                self._sent(direction, frame)

    def _sent(self, direction: str, frame: bytes) -> None:
        c = self._counts[direction]
        c.add("frames_out")
        c.add("bytes_out", len(frame))
        c.msg_out[msg_id_of(frame)] += 1
        if self.tap is not None:
            self.tap(direction, frame)

    # UDP
    def _on_udp_client(self, sock: socket.socket) -> None:
        data, addr = sock.recvfrom(65536)
        now = time.monotonic()
        self._udp_clients[addr] = now
        self._udp[TO_TARGET].feed(data, now, self._cut_now, datagram=True)

    def _on_udp_target(self, sock: socket.socket) -> None:
        data, _ = sock.recvfrom(65536)
        self._udp[TO_CLIENT].feed(data, time.monotonic(), self._cut_now, datagram=True)

    # TCP
    def _on_accept(self, sock: socket.socket) -> None:
        client, _ = sock.accept()
        if self._cut_now is CutMode.CLOSE:
            client.close()
            return
        try:
            upstream = socket.create_connection(self.target, timeout=2.0)  # loopback: at once
        except OSError:
            client.close()
            return
        for s in (client, upstream):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.setblocking(False)
        pair = _TcpPair(client, upstream, {d: self._channel(d) for d in DIRECTIONS})
        self._pairs.append(pair)
        self._sel.register(client, selectors.EVENT_READ,
                           lambda s, p=pair: self._on_tcp(p, TO_TARGET, s))
        self._sel.register(upstream, selectors.EVENT_READ,
                           lambda s, p=pair: self._on_tcp(p, TO_CLIENT, s))

    def _on_tcp(self, pair: _TcpPair, direction: str, sock: socket.socket) -> None:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:  # one side closed: close the other, as a transparent proxy does
            self._close_pair(pair)
            return
        pair.channels[direction].feed(data, time.monotonic(), self._cut_now)

    def _flush(self, pair: _TcpPair, direction: str) -> None:
        buf = pair.pending[direction]
        if not buf or pair.closed:
            return
        try:
            sent = pair.sock_for(direction).send(buf)
        except BlockingIOError:
            return
        except OSError:
            self._close_pair(pair)
            return
        del buf[:sent]

    def _close_pair(self, pair: _TcpPair) -> None:
        if pair.closed:
            return
        pair.closed = True
        for s in (pair.client, pair.upstream):
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(s)
            s.close()
        if pair in self._pairs:
            self._pairs.remove(pair)


def _check_address(name: str, addr: object) -> None:
    ok = (isinstance(addr, tuple) and len(addr) == 2 and isinstance(addr[0], str)
          and isinstance(addr[1], int) and 0 <= addr[1] <= 65535)
    if not ok:
        raise FaultConfigError(f"{name}={addr!r}: expected (host, port) with port 0-65535")


def parse_outage(text: str) -> Outage:
    """``START_S+DURATION_S``, e.g. ``10+3`` (cut from 10 s to 13 s after start)."""
    start, sep, duration = text.partition("+")
    try:
        return Outage(float(start), float(duration))
    except ValueError:
        raise FaultConfigError(f"outage {text!r}: expected START_S+DURATION_S, e.g. 10+3") \
            from None


# -- CLI -----------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm faultproxy", description=__doc__.split("\n")[0])
    kind = p.add_mutually_exclusive_group(required=True)
    kind.add_argument("--udp", action="store_true", help="UDP: listen -> target datagrams")
    kind.add_argument("--tcp", action="store_true", help="TCP: accept -> connect to target")
    p.add_argument("--target", required=True, metavar="HOST:PORT", help="where frames go")
    p.add_argument("--listen", default="127.0.0.1:0", metavar="HOST:PORT",
                   help="where clients connect (127.0.0.1:0 = a free port, printed)")
    p.add_argument("--drop", type=float, default=0.0, help="drop probability per frame")
    p.add_argument("--duplicate", type=float, default=0.0, help="duplicate probability")
    p.add_argument("--reorder", type=float, default=0.0, help="hold-back probability")
    p.add_argument("--reorder-after", type=int, default=1, help="frames that overtake (1)")
    p.add_argument("--reorder-window-ms", type=float, default=50.0, help="max hold (50 ms)")
    p.add_argument("--delay-ms", type=float, default=0.0, help="fixed delay (ms)")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform delay (ms)")
    p.add_argument("--direction", choices=("both", TO_TARGET, TO_CLIENT), default="both",
                   help="which direction the faults apply to (both)")
    p.add_argument("--outage", action="append", default=[], metavar="START+DURATION",
                   help="scheduled cut in seconds after start, e.g. 10+3 (repeatable)")
    p.add_argument("--cut-mode", choices=[m.value for m in CutMode], default="lose")
    p.add_argument("--seed", type=int, default=0, help="RNG seed (0)")
    p.add_argument("--stats-every", type=float, default=5.0, metavar="S",
                   help="print the counters every S seconds (5; 0 = only at exit)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        faults = Faults(args.drop, args.duplicate, args.reorder, args.reorder_after,
                        args.reorder_window_ms, args.delay_ms, args.jitter_ms)
        clean = Faults()
        up = faults if args.direction in ("both", TO_TARGET) else clean
        down = faults if args.direction in ("both", TO_CLIENT) else clean
        build = FaultProxy.udp if args.udp else FaultProxy.tcp
        proxy = build(parse_host_port(args.target, f"--target {args.target!r}"),
                      parse_host_port(args.listen, f"--listen {args.listen!r}"),
                      to_target=up, to_client=down,
                      seed=args.seed, outages=tuple(parse_outage(o) for o in args.outage),
                      cut_mode=CutMode(args.cut_mode))
    except (FaultConfigError, LinkError) as exc:
        print(f"ecoswarm faultproxy: {exc}", file=sys.stderr)
        return 2
    print(f"fault proxy {proxy.uri} -> {args.target} (seed {args.seed}); Ctrl-C stops",
          flush=True)
    t0 = time.monotonic()
    last = t0
    with proxy:
        try:
            while args.duration is None or time.monotonic() - t0 < args.duration:
                time.sleep(0.1)
                if args.stats_every and time.monotonic() - last >= args.stats_every:
                    last = time.monotonic()
                    _print_stats(proxy)
        except KeyboardInterrupt:
            pass
    _print_stats(proxy)
    return 0


def _print_stats(proxy: FaultProxy) -> None:
    for d, s in proxy.stats().items():  # type: ignore[union-attr]
        print(f"{d:<10} in {s.frames_in} out {s.frames_out} dropped {s.dropped} "
              f"cut {s.cut_dropped} dup {s.duplicated} reordered {s.reordered} "
              f"delayed {s.delayed}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
