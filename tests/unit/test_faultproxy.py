"""The fault proxy on real loopback sockets: measured drop and duplicate fractions, order,
delay, cuts (lose, stall, close), scheduled outages, reproducibility, and bad arguments.

Frames are TIMESYNC messages whose ``tc1`` is their index, so the receiver can tell which
arrived, in what order and how often. Order is checked over TCP only: Linux can reorder
loopback UDP datagrams on its own when the sending thread moves between CPUs. Counts are
compared with binomial bounds (±5 sigma); delays only with their lower bound (never a speed
assertion)."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from companion.link import FrameSplitter
from ecoswarm.faultproxy import (
    CutMode,
    FaultConfigError,
    FaultProxy,
    Faults,
    Outage,
    main,
    parse_outage,
)
from ecoswarm_common.link_uri import LinkError, parse_host_port

pytestmark = pytest.mark.integration  # real sockets


def _frames(n: int, first: int = 0) -> list[bytes]:
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    return [m.MAVLink_timesync_message(first + i, 0).pack(mav) for i in range(n)]


def _wait(cond, timeout_s: float = 10.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.01)


class Receiver:
    """A UDP or TCP socket collecting the indices of the frames it receives (wall time too)."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.sock.settimeout(0.05)
        self.splitter = FrameSplitter()
        self.got: list[tuple[int, float]] = []

    def pump(self, quiet_s: float = 0.3, timeout_s: float = 10.0) -> list[int]:
        """Read until nothing came for ``quiet_s``; the indices received, in order."""
        deadline = time.monotonic() + timeout_s
        last = time.monotonic()
        while time.monotonic() - last < quiet_s and time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                break
            last = time.monotonic()
            self.got += [(f.msg.tc1, last) for f in self.splitter.feed(data)]
        return [i for i, _ in self.got]


def _udp_pair(**kw) -> tuple[FaultProxy, socket.socket, Receiver]:  # noqa: ANN003
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    target.bind(("127.0.0.1", 0))
    proxy = FaultProxy.udp(target.getsockname(), **kw).start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    return proxy, sender, Receiver(target)


def _send_udp(proxy: FaultProxy, sender: socket.socket, frames: list[bytes]) -> None:
    """Send at a pace the proxy keeps up with (UDP on loopback loses nothing then)."""
    base = proxy.stats("to_target").frames_in
    for k, f in enumerate(frames):
        sender.sendto(f, proxy.address)
        if k % 50 == 49:
            _wait(lambda k=k: proxy.stats("to_target").frames_in >= base + k + 1)
    _wait(lambda: proxy.stats("to_target").frames_in == base + len(frames))


def _within(count: int, n: int, p: float) -> bool:
    sigma = (n * p * (1 - p)) ** 0.5
    return abs(count - n * p) <= 5 * sigma + 1


def test_udp_drop_fraction_near_setting() -> None:
    n, p = 3000, 0.3
    proxy, sender, rx = _udp_pair(to_target=Faults(drop_p=p), seed=1)
    with proxy:
        _send_udp(proxy, sender, _frames(n))
        got = rx.pump()
        st = proxy.stats("to_target")
    assert st.frames_in == n
    assert _within(st.dropped, n, p), st
    assert len(got) == n - st.dropped == st.frames_out
    assert len(set(got)) == len(got)  # drop alone never duplicates


def test_udp_duplicates_and_replies_reach_the_client() -> None:
    n, p = 1000, 0.4
    proxy, sender, rx = _udp_pair(to_target=Faults(duplicate_p=p), seed=2)
    with proxy:
        _send_udp(proxy, sender, _frames(n))
        got = rx.pump()
        st = proxy.stats("to_target")
        # the target answers the address it heard from; the reply reaches the sender
        rx.sock.sendto(_frames(1, first=99999)[0], _peer(proxy))
        sender.settimeout(5.0)
        reply = FrameSplitter().feed(sender.recv(65536))
    assert _within(st.duplicated, n, p), st
    assert len(got) == n + st.duplicated
    assert sorted(set(got)) == list(range(n))
    assert reply[0].msg.tc1 == 99999
    assert proxy.stats("to_client").frames_out == 1


def _peer(proxy: FaultProxy) -> tuple[str, int]:
    return proxy._upstream.getsockname()  # the proxy's own sending socket (what a target sees)


def test_no_faults_is_transparent() -> None:
    proxy, sender, rx = _udp_pair()
    with proxy:
        _send_udp(proxy, sender, _frames(500))
        assert sorted(rx.pump()) == list(range(500))
        st = proxy.stats("to_target")
    assert (st.dropped, st.duplicated, st.reordered, st.delayed) == (0, 0, 0, 0)


# -- TCP -------------------------------------------------------------------------------------
class TcpSetup:
    def __init__(self, **kw: object) -> None:
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(4)
        self.proxy = FaultProxy.tcp(self.server.getsockname(), **kw).start()  # type: ignore
        self.client, self.rx = self.connect()

    def connect(self) -> tuple[socket.socket, Receiver]:
        client = socket.create_connection(self.proxy.address)
        self.server.settimeout(5.0)
        conn, _ = self.server.accept()
        return client, Receiver(conn)

    def close(self) -> None:
        self.proxy.stop()
        self.server.close()
        self.client.close()


def test_tcp_faults_act_on_whole_frames_only() -> None:
    """Loss, duplicates and reordering on a TCP stream: what arrives always parses."""
    t = TcpSetup(to_target=Faults(drop_p=0.3, duplicate_p=0.1, reorder_p=0.1), seed=5)
    try:
        blob = b"".join(_frames(2000))
        for k in range(0, len(blob), 777):  # chunks that split frames anywhere
            t.client.sendall(blob[k:k + 777])
        _wait(lambda: t.proxy.stats("to_target").frames_in == 2000)
        got = t.rx.pump()
        st = t.proxy.stats("to_target")
    finally:
        t.close()
    assert t.rx.splitter.bad_crc == 0 and t.rx.splitter.garbage_bytes == 0
    assert len(got) == st.frames_out == 2000 - st.dropped + st.duplicated
    assert _within(st.dropped, 2000, 0.3), st


def test_tcp_reorder_keeps_every_frame_and_counts_holds() -> None:
    n = 1000
    t = TcpSetup(to_target=Faults(reorder_p=0.2, reorder_after=2), seed=3)
    try:
        t.client.sendall(b"".join(_frames(n)))
        got = t.rx.pump()
        st = t.proxy.stats("to_target")
    finally:
        t.close()
    assert sorted(got) == list(range(n))  # nothing lost, nothing doubled
    inversions = sum(1 for a, b in zip(got, got[1:], strict=False) if b < a)
    assert st.reordered > 0 and inversions > 0
    assert _within(st.reordered, n, 0.2), st


def test_tcp_mixed_faults_drop_duplicate_reorder_and_jitter_together() -> None:
    """The bench's mixed profile (ecoswarm.reliability.links.MIXED) in both directions:
    every fault acts, each counted; what arrives is whole frames, each frame at most twice,
    nothing it did not send; jitter alone never reorders, so inversions come from holds."""
    from ecoswarm.reliability.links import MIXED

    n = 600
    t = TcpSetup(to_target=MIXED.faults, to_client=MIXED.faults, seed=9)
    try:
        back = Receiver(t.client)  # the target answers through the to_client direction
        for k, f in enumerate(_frames(n)):
            t.client.sendall(f)
            t.rx.sock.sendall(_frames(1, first=k)[0])
            if k % 50 == 49:
                time.sleep(0.02)  # a paced stream, as a 25-50 Hz link is
        got, got_back = t.rx.pump(quiet_s=0.5), back.pump(quiet_s=0.5)
        stats = {d: t.proxy.stats(d) for d in ("to_target", "to_client")}
    finally:
        t.close()
    for direction, received, rx in (("to_target", got, t.rx), ("to_client", got_back, back)):
        st = stats[direction]
        assert rx.splitter.bad_crc == 0 and rx.splitter.garbage_bytes == 0
        assert st.frames_in == n and len(received) == st.frames_out == \
            n - st.dropped + st.duplicated, st
        assert set(received) <= set(range(n)) and max(received.count(i) for i in received) <= 2
        assert _within(st.dropped, n, 0.10) and st.duplicated > 0 and st.reordered > 0, st
        assert st.delayed > 0, st  # jitter: uniform 0-50 ms on (nearly) every frame
        inversions = sum(1 for a, b in zip(received, received[1:], strict=False) if b < a)
        assert 0 < inversions <= st.reordered + st.duplicated, (inversions, st)


def test_no_faults_keeps_the_order() -> None:
    t = TcpSetup()
    try:
        t.client.sendall(b"".join(_frames(1000)))
        assert t.rx.pump() == list(range(1000))
    finally:
        t.close()


def test_tcp_delay_is_at_least_the_setting_and_order_is_kept() -> None:
    t = TcpSetup(to_client=Faults(delay_ms=150.0, jitter_ms=50.0), seed=4)
    try:
        rx = Receiver(t.client)  # this time the target speaks, the client listens
        sent = {}
        for i, f in enumerate(_frames(20)):
            sent[i] = time.monotonic()
            t.rx.sock.sendall(f)
            time.sleep(0.01)
        got = rx.pump(quiet_s=0.5)
        st = t.proxy.stats("to_client")
    finally:
        t.close()
    assert got == list(range(20))
    assert st.delayed == 20
    assert all(t_rx - sent[i] >= 0.150 for i, t_rx in rx.got)


def test_same_seed_same_decisions() -> None:
    """Over TCP (ordered input): the same seed drops and doubles the same frames."""
    def run(seed: int) -> list[int]:
        t = TcpSetup(to_target=Faults(drop_p=0.3, duplicate_p=0.1), seed=seed)
        try:
            t.client.sendall(b"".join(_frames(400)))
            return t.rx.pump()
        finally:
            t.close()

    first = run(7)
    assert run(7) == first
    assert run(8) != first


def test_drop_when_loses_exactly_the_frames_it_picks() -> None:
    t = TcpSetup()
    try:
        t.proxy.drop_when("to_target", lambda raw: FrameSplitter().feed(raw)[0].msg.tc1 % 3 == 0)
        t.client.sendall(b"".join(_frames(30)))
        got = t.rx.pump()
        counts = t.proxy.message_counts("to_target")[m.MAVLINK_MSG_ID_TIMESYNC]
    finally:
        t.close()
    assert got == [i for i in range(30) if i % 3]
    assert counts == (30, 20, 10)  # in, sent, lost


def test_tcp_cut_lose_then_restore() -> None:
    t = TcpSetup()
    try:
        t.client.sendall(b"".join(_frames(10)))
        assert t.rx.pump() == list(range(10))
        t.proxy.cut()
        _wait(lambda: t.proxy.cut_active)
        t.client.sendall(b"".join(_frames(10, first=10)))
        assert t.rx.pump() == list(range(10))  # nothing new arrived
        t.proxy.restore()
        _wait(lambda: not t.proxy.cut_active)
        t.client.sendall(b"".join(_frames(10, first=20)))
        got = t.rx.pump()
        st = t.proxy.stats("to_target")
    finally:
        t.close()
    assert got == list(range(10)) + list(range(20, 30))
    assert st.cut_dropped == 10


def test_tcp_cut_stall_delivers_the_backlog_in_order() -> None:
    t = TcpSetup(cut_mode=CutMode.STALL)
    try:
        t.proxy.cut()
        _wait(lambda: t.proxy.cut_active)
        t.client.sendall(b"".join(_frames(30)))
        _wait(lambda: t.proxy.stats("to_target").frames_in == 30)
        assert t.rx.pump() == []
        t.proxy.restore()
        got = t.rx.pump()
    finally:
        t.close()
    assert got == list(range(30))


def test_tcp_cut_close_drops_connections_and_refuses_until_restore() -> None:
    t = TcpSetup(cut_mode=CutMode.CLOSE)
    try:
        t.proxy.cut()
        t.client.settimeout(5.0)
        assert t.client.recv(100) == b""  # closed by the proxy
        refused = socket.create_connection(t.proxy.address)
        refused.settimeout(5.0)
        assert refused.recv(100) == b""  # accepted and closed at once
        refused.close()
        t.proxy.restore()
        _wait(lambda: not t.proxy.cut_active)
        t.client.close()
        t.client, t.rx = t.connect()
        t.client.sendall(b"".join(_frames(5)))
        assert t.rx.pump() == list(range(5))
    finally:
        t.close()


def test_scheduled_outage_cuts_and_ends() -> None:
    proxy, sender, rx = _udp_pair(outages=(Outage(0.0, 0.6),))
    with proxy:
        _send_udp(proxy, sender, _frames(5))
        assert rx.pump(quiet_s=0.1) == []
        _wait(lambda: not proxy.cut_active)
        _send_udp(proxy, sender, _frames(5, first=5))
        assert sorted(rx.pump()) == list(range(5, 10))
        assert proxy.stats("to_target").cut_dropped == 5


def test_garbage_is_not_forwarded() -> None:
    proxy, sender, rx = _udp_pair()
    with proxy:
        sender.sendto(b"\x00hello, not mavlink\xfd\x01", proxy.address)
        _send_udp(proxy, sender, _frames(3))
        assert sorted(rx.pump()) == [0, 1, 2]
    assert rx.splitter.garbage_bytes == 0


# -- bad arguments ---------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, word", [
    ({"drop_p": 1.5}, "drop_p"), ({"duplicate_p": -0.1}, "duplicate_p"),
    ({"reorder_p": "x"}, "reorder_p"), ({"delay_ms": -1.0}, "delay_ms"),
    ({"jitter_ms": float("nan")}, "jitter_ms"), ({"reorder_after": 0}, "reorder_after"),
])
def test_bad_faults_name_the_setting(kwargs: dict, word: str) -> None:
    with pytest.raises(FaultConfigError, match=word):
        Faults(**kwargs)


def test_bad_addresses_outages_and_busy_ports() -> None:
    with pytest.raises(FaultConfigError, match="target"):
        FaultProxy.udp(("127.0.0.1", 70000))
    with pytest.raises(LinkError, match="expected HOST:PORT"):
        parse_host_port("localhost", "--target 'localhost'")
    with pytest.raises(FaultConfigError, match="outage"):
        parse_outage("ten")
    with pytest.raises(FaultConfigError, match="duration_s"):
        Outage(1.0, 0.0)
    unused = FaultProxy.udp(("127.0.0.1", 1))
    with pytest.raises(FaultConfigError, match="direction"):
        unused.stats("sideways")
    unused.stop()
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    try:
        with pytest.raises(LinkError, match="cannot listen"):
            FaultProxy.tcp(("127.0.0.1", 1), listen=busy.getsockname())
    finally:
        busy.close()


def test_cli_reports_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--udp", "--target", "127.0.0.1:9", "--drop", "2"]) == 2
    assert "drop_p=2.0" in capsys.readouterr().err
    assert main(["--tcp", "--target", "nowhere"]) == 2
    assert "--target 'nowhere'" in capsys.readouterr().err


def test_cli_runs_and_prints_counters(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--udp", "--target", "127.0.0.1:9", "--drop", "0.1", "--duration", "0.3",
                 "--stats-every", "0"]) == 0
    out = capsys.readouterr().out
    assert "fault proxy udp:127.0.0.1:" in out and "to_target" in out
