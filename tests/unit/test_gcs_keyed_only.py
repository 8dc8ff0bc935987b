"""Keyed-only signing in process: the real app (TestClient runs its lifespan, so the hub's UDP
link listens on a real loopback port) fed by real UDP senders. A keyed vehicle's signed frames
make vehicle 1; a spoofer on sysid 9 (unsigned and signed with an unknown key) is dropped,
counted per reason in GET /signing, pushed to WebSocket subscribers as ``rejected_sysid`` and
never becomes a vehicle; the GCS sends no unsigned HEARTBEAT. Without keyed-only the same
spoofer is a vehicle (what the mode is for). keyed_only without a key store is refused."""

from __future__ import annotations

import contextlib
import json
import socket
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError
from test_gcs_security import API, bearer, first_admin

from ecoswarm.reliability.signing_scenario import encoder, frames, spoof_telemetry
from ecoswarm.reliability.spoofer import spoof
from ecoswarm.reliability.stack import free_udp_port
from ecoswarm_common.keys import KeyStore
from ecoswarm_common.signing import is_signed
from gcs.api.routes.ws import unbatch, ws_subprotocols
from gcs.app import create_app
from gcs.cli import main as gcs_main
from gcs.core.config import Settings

pytestmark = pytest.mark.unit


def wait(cond, what: str, timeout_s: float = 30.0):  # noqa: ANN001, ANN201
    deadline = time.monotonic() + timeout_s
    while not (got := cond()):
        assert time.monotonic() < deadline, f"timed out: {what}"
        time.sleep(0.05)
    return got


def app_client(tmp_path: Path, keyed_only: bool) -> tuple[TestClient, int, bytes]:
    store = KeyStore(tmp_path / "keys")
    store.generate(1)
    port = free_udp_port()
    settings = Settings(state_dir=tmp_path / "gcs", links=[f"udpin:127.0.0.1:{port}"],
                        tile_url="", signing_keys=store.root, keyed_only=keyed_only,
                        heartbeat_hz=10.0, request_rate_hz=0.0)
    return TestClient(create_app(settings)), port, store.load(1)  # type: ignore[return-value]


def keyed_vehicle(sock: socket.socket, key: bytes, to: tuple[str, int]) -> None:
    mav = encoder(1, 1, key)
    for msg in spoof_telemetry(mav):  # a heartbeat and a position, signed with key 1
        sock.sendto(frames(mav, msg, 1)[0], to)


def test_keyed_only_drops_and_counts_a_new_sysid_and_keeps_the_keyed_vehicle(
        tmp_path: Path) -> None:
    c, port, key = app_client(tmp_path, keyed_only=True)
    to = ("127.0.0.1", port)
    with c, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        admin = bearer(first_admin(c))
        vehicle.settimeout(0.2)
        wait(lambda: keyed_vehicle(vehicle, key, to) or
             c.get(f"{API}/vehicles", headers=admin).json(), "vehicle 1")
        sent = spoof(to, sysid=9, rounds=10, rate_hz=200.0)
        unsigned_1 = encoder(1, 1, None)  # a keyed sysid's unsigned frame: its own counter
        vehicle.sendto(frames(unsigned_1, spoof_telemetry(unsigned_1)[0], 1)[0], to)

        def view() -> dict:
            return c.get(f"{API}/signing", headers=admin).json()

        want = [{"sysid": 9, "rejected": sent, "total": sum(sent.values())}]
        wait(lambda: view()["unknown"] == want, f"the spoofer counted as {want}")
        v = view()
        assert v["keyed_only"] and sent == {"unsigned": 20, "unknown_key": 20}
        assert [(x["sysid"], x["rejected"]["unsigned"]) for x in v["vehicles"]] == [(1, 1)]
        assert [x["sysid"] for x in c.get(f"{API}/vehicles", headers=admin).json()] == [1]
        assert c.get(f"{API}/vehicles/9", headers=admin).status_code == 404

        token = admin["Authorization"].removeprefix("Bearer ")
        with c.websocket_connect(f"{API}/ws/telemetry",
                                 subprotocols=ws_subprotocols(token)) as ws:
            seen = []
            while not any(m["type"] == "rejected_sysid" for m in seen):
                seen += unbatch(ws.receive_text())
        pushed = next(m for m in seen if m["type"] == "rejected_sysid")
        assert (pushed["sysid"], pushed["total"]) == (9, 40)
        assert {m["vehicle"]["sysid"] for m in seen if m["type"] == "vehicle"} == {1}

        heard: list[bytes] = []  # what the GCS sends the keyed vehicle: all signed
        deadline = time.monotonic() + 1.5  # 15 heartbeat periods
        while time.monotonic() < deadline:
            keyed_vehicle(vehicle, key, to)
            with contextlib.suppress(TimeoutError):
                heard.append(vehicle.recv(4096))
        assert len(heard) >= 5 and all(is_signed(f) for f in heard), len(heard)


def test_without_keyed_only_the_same_spoofer_becomes_a_vehicle(tmp_path: Path) -> None:
    c, port, _ = app_client(tmp_path, keyed_only=False)
    with c:
        admin = bearer(first_admin(c))
        spoof(("127.0.0.1", port), sysid=9, rounds=3, rate_hz=200.0)
        wait(lambda: any(v["sysid"] == 9 for v in
                         c.get(f"{API}/vehicles", headers=admin).json()), "vehicle 9")
        assert c.get(f"{API}/signing", headers=admin).json()["unknown"] == []


def test_keyed_only_needs_a_key_store(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(ValidationError, match="keyed_only needs signing_keys"):
        Settings(state_dir=tmp_path, keyed_only=True)
    assert gcs_main(["--keyed-only", "--state-dir", str(tmp_path)]) == 2
    assert "keyed_only needs signing_keys" in capsys.readouterr().err
    assert json.loads(Settings(state_dir=tmp_path, signing_keys=tmp_path,
                               keyed_only=True).model_dump_json())["keyed_only"] is True
