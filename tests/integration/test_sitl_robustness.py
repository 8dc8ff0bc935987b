"""Hostile and lossy links: fuzzing the endpoint, and a mission upload through 20% loss.

Fuzz: 100 000 frames (random bytes, truncated frames, CRC-corrupted frames, and valid frames
of every message type in the dialect with out-of-range field values: NaN, inf, huge, random)
go into one TCP connection while a second connection watches the heartbeat. The SITL must not
crash, the heartbeat must never stop for long, and afterwards the vehicle still answers.

Loss: missions are uploaded through a UDP relay that drops 20% of datagrams in each
direction, once by MAVSDK (with its own retries; if its client gives up, which it does when a
restarted COUNT is lost, the upload call is repeated, at most three times) and once by a
minimal spec client that relies on the vehicle's re-requests (every 0.25 s) and its repeated
ACK for a resent last item.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

pytestmark = pytest.mark.integration

FRAMES = 100_000
EXCLUDED = {mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING}  # a valid random key would lock us out


_EDGE_FLOATS = (float("nan"), float("inf"), -float("inf"), 3.4e38, -3.4e38, 0.0)
_BITS = {"b": 8, "B": 8, "h": 16, "H": 16, "i": 32, "I": 32, "q": 64, "Q": 64}


def _random_value(rng: random.Random, fmt: str) -> object:
    """An edge value or a random one, each choice equally likely: floats NaN, ±inf, ±3.4e38, 0,
    uniform in ±1e6 or in ±10; integers the type's min, max, 0, 1 or uniform over the type.
    Only the chosen value is drawn (this runs for every field of 75 000 messages)."""
    if fmt in "fd":
        k = rng.getrandbits(3)
        if k < 6:
            return _EDGE_FLOATS[k]
        return rng.uniform(-1e6, 1e6) if k == 6 else rng.uniform(-10.0, 10.0)
    bits = _BITS[fmt]
    lo = -(1 << (bits - 1)) if fmt.islower() else 0
    k = int(rng.random() * 5)
    if k == 0:
        return lo
    if k == 1:
        return lo + (1 << bits) - 1
    if k == 4:
        return lo + rng.getrandbits(bits)
    return k - 2  # 0 or 1


TYPE_CODES = {"float": "f", "double": "d", "int8_t": "b", "uint8_t": "B", "int16_t": "h",
              "uint16_t": "H", "int32_t": "i", "uint32_t": "I", "int64_t": "q",
              "uint64_t": "Q", "char": "c", "uint8_t_mavlink_version": "B"}
_FIELDS: dict[type, list[tuple[str, int]]] = {}


def _fields(cls: type) -> list[tuple[str, int]]:
    """(type code, array length or 0) of each constructor argument of a message class."""
    if cls not in _FIELDS:
        _FIELDS[cls] = [(TYPE_CODES[ftype], cls.array_lengths[cls.ordered_fieldnames.index(name)])
                        for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)]
    return _FIELDS[cls]


def random_message(rng: random.Random, cls: type) -> mavlink2.MAVLink_message:
    """An instance of a message class with hostile values in every field."""
    args: list[object] = []
    for code, length in _fields(cls):
        if code == "c":  # char[n]: random bytes
            args.append(rng.randbytes(max(length, 1)))
        elif length:
            args.append([_random_value(rng, code) for _ in range(length)])
        else:
            args.append(_random_value(rng, code))
    return cls(*args)


def fuzz_frames(n: int, seed: int = 1) -> list[bytes]:
    rng = random.Random(seed)
    mav = mavlink2.MAVLink(None, srcSystem=66, srcComponent=66)
    classes = [c for mid, c in mavlink2.mavlink_map.items() if mid not in EXCLUDED]
    frames = []
    for k in range(n):
        kind = k % 4
        if kind == 0:
            frames.append(rng.randbytes(rng.randint(1, 60)))
            continue
        try:
            frame = random_message(rng, rng.choice(classes)).pack(mav)
        except Exception:  # a value pymavlink itself refuses to pack: send raw bytes instead
            frame = b"\xfd" + rng.randbytes(20)
        if kind == 1:
            frame = frame[: rng.randint(1, max(1, len(frame) - 1))]
        elif kind == 2:
            i = rng.randrange(len(frame))
            frame = frame[:i] + bytes([frame[i] ^ 0xFF]) + frame[i + 1:]
        frames.append(frame)
    return frames


def test_fuzz_100k_frames_no_crash_no_stall(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0})
    watch = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=250)
    assert watch.wait_heartbeat(timeout=10)
    frames = fuzz_frames(FRAMES)
    beats: list[float] = []
    stop = threading.Event()

    def watcher() -> None:
        while not stop.is_set():
            if watch.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
                beats.append(time.monotonic())

    thread = threading.Thread(target=watcher, daemon=True)
    thread.start()
    sock = socket.create_connection((sitl[0].host, sitl[0].tcp_port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
    drain = threading.Thread(target=_drain, args=(sock, stop), daemon=True)
    drain.start()
    t0 = time.monotonic()
    try:
        for i in range(0, len(frames), 500):
            sock.sendall(b"".join(frames[i:i + 500]))
        sent_s = time.monotonic() - t0
        time.sleep(2.0)
    finally:
        stop.set()
        thread.join(2)
        sock.close()
    assert sitl.alive(), f"SITL died under fuzzing:\n{sitl.log_tail()}"
    during = [b for b in beats if b >= t0]
    assert len(during) >= 5, f"only {len(during)} heartbeats while fuzzing for {sent_s:.1f} s"
    gaps = [b - a for a, b in zip(during, during[1:], strict=False)]
    assert max(gaps) < 2.0, f"telemetry stalled for {max(gaps):.2f} s"
    # still answering commands and parameters on a fresh connection
    conn = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=251)
    assert conn.wait_heartbeat(timeout=5)
    conn.mav.param_request_read_send(1, 1, b"SYSID_THISMAV", -1)
    value = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert value is not None and value.param_value == 1.0
    conn.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    assert conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=5) is not None
    conn.close()
    watch.close()


def _drain(sock: socket.socket, stop: threading.Event) -> None:
    """Read and discard the replies (select, not a socket timeout: sendall must block)."""
    while not stop.is_set():
        try:
            ready, _, _ = select.select([sock], [], [], 0.2)
            if ready and not sock.recv(65536):
                return
        except (OSError, ValueError):
            return


class LossyUdpRelay:
    """Forwards datagrams between a client and a UDP server, dropping a fraction each way."""

    def __init__(self, server: tuple[str, int], loss: float, seed: int = 7) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.server, self.loss = server, loss
        self.rng = random.Random(seed)
        self.client: tuple[str, int] | None = None
        self.dropped = [0, 0]
        self.passed = [0, 0]
        self._stop = threading.Event()
        for target in (self._up, self._down):
            threading.Thread(target=target, daemon=True).start()

    @property
    def port(self) -> int:
        return self.front.getsockname()[1]

    def _pass(self, direction: int) -> bool:
        if self.rng.random() < self.loss:
            self.dropped[direction] += 1
            return False
        self.passed[direction] += 1
        return True

    def _up(self) -> None:
        self.front.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data, addr = self.front.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            self.client = addr
            if self._pass(0):
                self.back.sendto(data, self.server)

    def _down(self) -> None:
        self.back.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data, _ = self.back.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            if self.client is not None and self._pass(1):
                self.front.sendto(data, self.client)

    def close(self) -> None:
        self._stop.set()
        time.sleep(0.3)
        self.front.close()
        self.back.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_mission_upload_through_20_percent_loss(sitl_factory) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    udp_port = _free_udp_port()
    sitl = sitl_factory(instances=1, speedup=1.0, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--udp-in", f"127.0.0.1:{udp_port}"])
    relay = LossyUdpRelay(("127.0.0.1", udp_port), loss=0.2)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.COMPANION_COMPUTER))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{relay.port}")
        system = sdk.first_autopilot(20.0)
        assert system is not None
        mission = MissionRaw(system)
        lat0, lon0 = 44.418163, 26.086555
        items = [MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, round(lat0 * 1e7), round(lon0 * 1e7),
                             80.0, 0),
                 MissionItem(1, 6, 22, 1, 1, 0, 0, 0, 0, 0, 0, 10.0, 0)]
        for k in range(2, 16):
            items.append(MissionItem(k, 6, 16, 0, 1, 0, 0, 0, 0, round((lat0 + k * 1e-4) * 1e7),
                                     round(lon0 * 1e7), 10.0 + k, 0))
        for attempt in range(3):  # MAVSDK may give up on COUNT itself; the vehicle must not
            try:
                mission.upload_mission(items)
                break
            except Exception:
                if attempt == 2:
                    raise
        assert sum(relay.dropped) > 0
        conn = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=251)
        assert conn.wait_heartbeat(timeout=5)
        conn.mav.mission_request_list_send(1, 1)
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
        assert count is not None and count.count == len(items)
        conn.mav.mission_request_int_send(1, 1, 15)
        last = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=5)
        assert last.seq == 15 and last.x == round((lat0 + 15e-4) * 1e7) and last.z == 25.0
        conn.close()
    finally:
        sdk.destroy()
        relay.close()


def test_spec_client_upload_through_20_percent_loss(sitl_factory) -> None:
    """A minimal client that follows the spec (COUNT resent after 1.5 s, every request
    answered, last item resent if the ACK is lost) and nothing more: the vehicle's re-requests
    and its repeated ACK must carry the upload."""
    udp_port = _free_udp_port()
    sitl_factory(instances=1, speedup=1.0, params={"FS_GCS_ENABLE": 0},
                 extra_args=["--udp-in", f"127.0.0.1:{udp_port}"])
    relay = LossyUdpRelay(("127.0.0.1", udp_port), loss=0.2, seed=11)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.05)
    mav = mavlink2.MAVLink(None, srcSystem=245, srcComponent=190)
    mav.robust_parsing = True
    target = ("127.0.0.1", relay.port)
    lat0, lon0 = 44.418163, 26.086555
    items = [mav.mission_item_int_encode(1, 1, k, 6, 16, 0, 1, 0, 0, 0, 0,
                                         round((lat0 + k * 1e-4) * 1e7), round(lon0 * 1e7),
                                         10.0 + k, 0) for k in range(25)]
    try:
        result, sent_items, count_sends = None, 0, 0
        last_send = 0.0
        deadline = time.monotonic() + 60
        requested = False
        while result is None and time.monotonic() < deadline:
            now = time.monotonic()
            if now - last_send > 1.5:  # the client's own timeout: COUNT, or the last item
                if not requested:
                    sock.sendto(mav.mission_count_encode(1, 1, len(items), 0).pack(mav), target)
                    count_sends += 1
                else:
                    sock.sendto(items[-1].pack(mav), target)
                last_send = now
            try:
                data = sock.recvfrom(65536)[0]
            except TimeoutError:
                continue
            for msg in mav.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq < len(items):
                    requested = True
                    sock.sendto(items[msg.seq].pack(mav), target)
                    sent_items += 1
                    last_send = time.monotonic()
                elif kind == "MISSION_ACK":
                    result = msg.type
        assert result == mavlink2.MAV_MISSION_ACCEPTED, f"upload ended with {result}"
        assert sum(relay.dropped) > 0 and sent_items > len(items)  # losses were recovered
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{udp_port}", source_system=246)
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        conn.mav.mission_request_list_send(1, 1)
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
        assert count is not None and count.count == len(items)
        conn.close()
    finally:
        sock.close()
        relay.close()
