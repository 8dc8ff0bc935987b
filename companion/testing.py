"""Test and bench helpers: a companion with its API in-process, real byte bridges, a GCS.

Nothing here is a mock: the bridges move real bytes through real sockets and ptys, the GCS is
pymavlink over UDP, the companion and SITL are the real ones.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx

from companion.link import Transport
from companion.server import ApiThread
from companion.service import CompanionService
from companion.settings import CompanionSettings


def wait_for(cond: Callable[[], object], timeout_s: float, what: str,
             poll_s: float = 0.05) -> object:
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)


class LoopTransport(Transport):
    """An in-memory transport (the guide's loopback): records what is written, reads nothing."""

    def __init__(self, name: str) -> None:
        self.uri = f"loop:{name}"
        self.written: list[bytes] = []

    def read(self, timeout_s: float) -> bytes:
        time.sleep(timeout_s)
        return b""

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def close(self) -> None:
        pass


class Companion:
    """A CompanionService plus its API on a free port and an httpx client."""

    def __init__(self, **settings: object) -> None:
        settings.setdefault("state_dir", None)
        self.settings = CompanionSettings(**settings)  # type: ignore[arg-type]
        self.service = CompanionService(self.settings)
        self.api: ApiThread | None = None
        self.http: httpx.Client | None = None

    def __enter__(self) -> Companion:
        self.service.start()
        self.api = ApiThread(self.service).start()
        self.http = httpx.Client(base_url=self.api.url, timeout=60.0,
                                 headers={"Authorization": f"Bearer {self.api.token}"})
        return self

    def __exit__(self, *exc: object) -> None:
        if self.http:
            self.http.close()
        if self.api:
            self.api.stop()
        self.service.stop()

    def wait_ready(self, sysids: list[int], timeout_s: float = 30.0) -> None:
        """Every vehicle connected, 3-D fix, pre-arm ok, position known."""
        from companion.executor import preflight_problem

        def ready() -> bool:
            for s in sysids:
                ap = self.service.autopilot(s)
                if ap is None or preflight_problem(ap, self.service.exec_settings):
                    return False
            return True

        wait_for(ready, timeout_s, f"vehicles {sysids} ready")

    def mission(self, mission_id: str) -> dict:
        assert self.http is not None
        return self.http.get(f"/api/v1/missions/{mission_id}").json()

    def wait_state(self, mission_id: str, states: tuple[str, ...], timeout_s: float) -> dict:
        return wait_for(lambda: (m := self.mission(mission_id))["state"] in states and m,
                        timeout_s, f"mission {mission_id} in {states}", 0.1)  # type: ignore


# -- a TCP relay that can be cut (autopilot link loss) -----------------------------------------
class TcpRelay:
    """Listens on a free port and relays to ``target``; ``cut()`` drops and refuses clients."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self._server = socket.socket()
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(4)
        self.port = self._server.getsockname()[1]
        self.cut_event = threading.Event()
        self._stop = threading.Event()
        self._socks: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def uri(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    def _accept(self) -> None:
        self._server.settimeout(0.2)
        while not self._stop.is_set():
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if self.cut_event.is_set():
                client.close()
                continue
            upstream = socket.create_connection(self.target)
            self._socks += [client, upstream]
            threading.Thread(target=self._pump, args=(client, upstream), daemon=True).start()

    def _pump(self, a: socket.socket, b: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while not self.cut_event.is_set() and not self._stop.is_set():
                ready, _, _ = select.select([a, b], [], [], 0.1)
                for s in ready:
                    data = s.recv(65536)
                    if not data:
                        return
                    (b if s is a else a).sendall(data)
        for s in (a, b):
            with contextlib.suppress(OSError):
                s.close()

    def cut(self) -> None:
        self.cut_event.set()

    def close(self) -> None:
        self._stop.set()
        self.cut_event.set()
        self._server.close()


# -- a pty pair with a baud-limited relay (serial link) ----------------------------------------
class PtyBridge:
    """Two ptys joined by a relay thread that passes at most ``baud``/10 bytes per second each
    way (8N1), like a 57600-baud radio; ``device_a``/``device_b`` are the two ends' paths."""

    def __init__(self, baud: int = 57600) -> None:
        self.baud = baud
        self._masters = []
        self.devices: list[str] = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self._masters.append(master)
            self.devices.append(os.ttyname(slave))
            self._keep = getattr(self, "_keep", []) + [slave]
        self._stop = threading.Event()
        self.bytes = [0, 0]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def device_a(self) -> str:
        return self.devices[0]

    @property
    def device_b(self) -> str:
        return self.devices[1]

    def _run(self) -> None:
        a, b = self._masters
        rate = self.baud / 10.0
        budget = [0.0, 0.0]
        last = time.monotonic()
        pending = [bytearray(), bytearray()]
        while not self._stop.is_set():
            ready, _, _ = select.select([a, b], [], [], 0.002)
            for i, fd in enumerate((a, b)):
                if fd in ready:
                    with contextlib.suppress(OSError):
                        pending[i] += os.read(fd, 4096)
            now = time.monotonic()
            for i in range(2):
                budget[i] = min(budget[i] + (now - last) * rate, rate * 0.05)
                n = int(min(len(pending[i]), budget[i]))
                if n > 0:
                    out = (b, a)[i]
                    with contextlib.suppress(OSError):
                        os.write(out, bytes(pending[i][:n]))
                    del pending[i][:n]
                    budget[i] -= n
                    self.bytes[i] += n
                if len(pending[i]) > 16384:  # a radio's buffer overflows: oldest bytes lost
                    del pending[i][:-16384]
            last = now

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in self._masters + self._keep:
            with contextlib.suppress(OSError):
                os.close(fd)


# -- a GCS over UDP ----------------------------------------------------------------------------
class Gcs:
    """pymavlink GCS (sysid 255, compid 190) listening on a UDP port the companion sends to;
    sends HEARTBEATs at ``heartbeat_hz`` of wall time until ``silence()``."""

    def __init__(self, heartbeat_hz: float = 1.0) -> None:
        from pymavlink import mavutil

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        self.port = sock.getsockname()[1]
        sock.close()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}",
                                               source_system=255, source_component=190)
        self.heartbeat_hz = heartbeat_hz
        self._quiet = threading.Event()
        self._stop = threading.Event()
        self.lock = threading.Lock()
        self.counts: dict[tuple[int, str], int] = {}
        self.messages: list[object] = []  # every message received (bounded)
        threading.Thread(target=self._beat, daemon=True).start()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_msg()
            except OSError:
                return
            if msg is None:
                time.sleep(0.002)
                continue
            key = (msg.get_srcSystem(), msg.get_type())
            self.counts[key] = self.counts.get(key, 0) + 1
            self.messages.append(msg)
            if len(self.messages) > 50_000:
                del self.messages[:25_000]

    def wait_message(self, kind: str, cond: Callable[[object], bool] = lambda m: True,
                     timeout_s: float = 5.0, after: int = 0) -> object:
        """First message of ``kind`` (index ≥ ``after`` in ``messages``) that satisfies cond."""
        def find() -> object:
            for m in self.messages[after:]:
                if m.get_type() == kind and cond(m):
                    return m
            return None

        return wait_for(find, timeout_s, f"GCS message {kind}")

    @property
    def uri(self) -> str:
        return f"udp:127.0.0.1:{self.port}"

    def _beat(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as m

        while not self._stop.is_set():
            if not self._quiet.is_set() and self.conn.clients:
                with self.lock:
                    self.conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 m.MAV_STATE_ACTIVE)
            time.sleep(1.0 / self.heartbeat_hz)

    def silence(self) -> None:
        self._quiet.set()

    def close(self) -> None:
        self._stop.set()
        self.conn.close()


@contextlib.contextmanager
def autopilot_over_tcp(name: str, clock: object) -> Iterator[tuple[object, socket.socket]]:
    """(the companion's ``Autopilot``, the vehicle's end of its real TCP link): a router and
    link as the service builds them, the far socket accepted and left to the caller to speak
    MAVLink on; everything closed on exit."""
    from companion.autopilot import Autopilot
    from companion.link import Link, TcpClient
    from companion.router import Router

    srv = socket.create_server(("127.0.0.1", 0))
    aps: list[Autopilot] = []
    router = Router(on_local=lambda link, f: f.msg is not None and aps[0].on_message(f.msg))
    aps.append(Autopilot(name, router, clock))
    link = Link("ap", "autopilot", TcpClient("127.0.0.1", srv.getsockname()[1]), router.handle)
    router.add(link)
    link.start()
    peer, _ = srv.accept()
    try:
        yield aps[0], peer
    finally:
        link.close()
        peer.close()
        srv.close()


def wp4_waypoints(path: Path | None = None) -> list[dict]:
    """WP4 of examples/thesis_table6_1_missions.json as API waypoints."""
    import json

    path = path or Path(__file__).resolve().parent.parent / "examples" / \
        "thesis_table6_1_missions.json"
    doc = json.loads(path.read_text())
    wp = next(m for m in doc["missions"] if m["id"] == "WP4")["waypoints"]
    return [{"lat": w["latitude_deg"], "lon": w["longitude_deg"], "alt_m": w["altitude_rel_m"]}
            for w in wp]


@contextlib.contextmanager
def companion(**settings: object) -> Iterator[Companion]:
    with Companion(**settings) as c:
        yield c


def upload_mission(ap: object, items: list[tuple[int, int, float, float, float, float]],
                   timeout_s: float = 10.0) -> None:
    """Upload a mission through an ``Autopilot`` proxy (the companion's own link): items are
    (command, frame, param1, lat, lon, alt); seq 0 is home, as ArduPilot expects."""
    from pymavlink.dialects.v20 import ardupilotmega as m

    sysid = ap.sysid  # type: ignore[attr-defined]
    ap.latest.pop("MISSION_REQUEST", None)  # type: ignore[attr-defined]
    ap.latest.pop("MISSION_REQUEST_INT", None)  # type: ignore[attr-defined]
    ap.latest.pop("MISSION_ACK", None)  # type: ignore[attr-defined]
    ap.send(m.MAVLink_mission_count_message(sysid, 1, len(items), 0))  # type: ignore
    sent: set[int] = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ack = ap.latest.get("MISSION_ACK")  # type: ignore[attr-defined]
        if ack is not None:
            if ack.type != m.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: MAV_MISSION_RESULT {ack.type}")
            return
        for kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            req = ap.latest.pop(kind, None)  # type: ignore[attr-defined]
            if req is not None:
                cmd, frame, p1, lat, lon, alt = items[req.seq]
                ap.send(m.MAVLink_mission_item_int_message(  # type: ignore[attr-defined]
                    sysid, 1, req.seq, frame, cmd, 0, 1, p1, 0, 0, 0,
                    int(lat * 1e7), int(lon * 1e7), alt, 0))
                sent.add(req.seq)
        time.sleep(0.005)
    raise TimeoutError(f"mission upload: no MISSION_ACK (items sent {sorted(sent)})")
