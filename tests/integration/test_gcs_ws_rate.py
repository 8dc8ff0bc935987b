"""The per-client WebSocket cap (``ws_rate_hz``): two vehicles send positions at ~200 Hz over
UDP into a real GCS (uvicorn on loopback); a real WebSocket client gets at most ws_rate_hz
snapshots a second of each, each one the latest (the last position sent is the last one
received), and the server's outbox for a client that does not read holds one slot per vehicle,
never a queue."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

pytestmark = pytest.mark.integration
RATE_HZ = 4.0
SYSIDS = (3, 4)


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def gcs(tmp_path: Path):  # noqa: ANN201
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    port, udp = _free_port(socket.SOCK_STREAM), _free_port(socket.SOCK_DGRAM)
    app = create_app(Settings(state_dir=tmp_path, links=[f"udpin:127.0.0.1:{udp}"],
                              request_rate_hz=0, ws_rate_hz=RATE_HZ))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    c = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=20)
    deadline = time.monotonic() + 30
    while True:
        try:
            c.get("/health")
            break
        except httpx.HTTPError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)
    tok = c.post("/auth/login", json={"username": "admin", "password": "admin"}).json()
    c.headers["Authorization"] = f"Bearer {tok['access_token']}"
    c.post("/auth/password", json={"old_password": "admin", "new_password": "operator-pass-1"})
    c.token, c.udp, c.app = tok["access_token"], udp, app  # type: ignore[attr-defined]
    c.ws_url = f"ws://127.0.0.1:{port}/api/v1/ws/telemetry"  # type: ignore[attr-defined]
    yield c
    server.should_exit = True
    thread.join(10)


class Vehicles:
    """Two vehicles sending a HEARTBEAT and a new position every 5 ms over UDP."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = ("127.0.0.1", port)
        self.mavs = {s: M.MAVLink(None, srcSystem=s, srcComponent=1) for s in SYSIDS}
        self.sent = 0  # positions of each vehicle; the last one sent has time_boot_ms = sent
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.is_set():
            self.sent += 1
            for mav in self.mavs.values():
                if self.sent % 50 == 1:
                    self.sock.sendto(mav.heartbeat_encode(
                        M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                        M.MAV_STATE_STANDBY).pack(mav), self.addr)
                self.sock.sendto(mav.global_position_int_encode(
                    self.sent, 444_000_000 + self.sent, 260_000_000, 90_000, 10_000, 0, 0, 0,
                    0).pack(mav), self.addr)
            time.sleep(0.005)
        for _ in range(3):  # the last position again (same values): a datagram may be lost
            time.sleep(0.05)
            for mav in self.mavs.values():
                self.sock.sendto(mav.global_position_int_encode(
                    self.sent, 444_000_000 + self.sent, 260_000_000, 90_000, 10_000, 0, 0, 0,
                    0).pack(mav), self.addr)

    def __enter__(self) -> Vehicles:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


async def _receive(url: str, token: str, span_s: float, quiet_s: float,
                   vehicles: Vehicles) -> tuple[dict[int, list[int]], float]:
    """time_boot_ms of each snapshot per vehicle while the vehicles send for ``span_s``, then
    for ``quiet_s`` after they stop; the span the snapshots were received over (s)."""
    import websockets

    from gcs.api.routes.ws import vehicle_snapshots, ws_subprotocols

    got: dict[int, list[int]] = {s: [] for s in SYSIDS}
    async with websockets.connect(url, subprotocols=ws_subprotocols(token)) as ws:
        start = time.monotonic()
        end = start + span_s + quiet_s
        async for _, v in vehicle_snapshots(ws, lambda: time.monotonic() < end):
            if time.monotonic() > start + span_s:
                vehicles.stop.set()
            if v["sysid"] in got and v["time_boot_ms"] is not None:
                got[v["sysid"]].append(v["time_boot_ms"])
        return got, time.monotonic() - start


def test_each_client_gets_at_most_ws_rate_hz_of_each_vehicle_the_latest(gcs) -> None:  # noqa: ANN001
    with Vehicles(gcs.udp) as vehicles:
        deadline = time.monotonic() + 30
        while len(gcs.get("/vehicles").json()) < len(SYSIDS):
            assert time.monotonic() < deadline, "vehicles never seen"
            time.sleep(0.1)
        got, span_s = asyncio.run(_receive(gcs.ws_url, gcs.token, 3.0, 1.5, vehicles))
    for sysid, seen in got.items():
        # at least 1 / RATE_HZ s apart: over span_s at most RATE_HZ x span_s + 1
        assert 2 <= len(seen) <= RATE_HZ * span_s + 1, (sysid, len(seen), span_s)
        assert seen == sorted(seen)  # in order, newest last
        assert seen[-1] == vehicles.sent, (sysid, seen[-3:], vehicles.sent)  # the latest
    assert vehicles.sent > 10 * RATE_HZ * 3.0  # the cap, not the source, set the rate


def test_a_client_that_does_not_read_holds_one_slot_per_vehicle(gcs) -> None:  # noqa: ANN001
    import websockets

    from gcs.api.routes.ws import ws_subprotocols

    async def idle_client() -> tuple[int, int]:
        hub = gcs.app.state.hub
        async with websockets.connect(gcs.ws_url, subprotocols=ws_subprotocols(gcs.token),
                                      max_queue=1, close_timeout=1):
            deadline = time.monotonic() + 30
            while not hub.subscribers:
                assert time.monotonic() < deadline, "the client never subscribed"
                await asyncio.sleep(0.05)
            most = coalesced = 0
            for _ in range(40):  # 2 s, not reading a frame
                await asyncio.sleep(0.05)
                for sub in list(hub.subscribers):
                    most, coalesced = max(most, len(sub)), max(coalesced, sub.coalesced)
            return most, coalesced

    with Vehicles(gcs.udp):
        most, coalesced = asyncio.run(idle_client())
    assert most <= len(SYSIDS) and coalesced > 100, (most, coalesced)
