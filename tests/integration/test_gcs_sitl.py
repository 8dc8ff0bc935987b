"""The GCS against a real SITL process over TCP: telemetry over the WebSocket, commands
(arm, take-off, mode, go-to, land) acknowledged by the vehicle, every one audited, and the
flight's .tlog downloadable, readable by pymavlink and replayable as a track."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.integration


@pytest.fixture(params=[1])
def gcs(request, sitl_factory, tmp_path: Path):  # noqa: ANN001, ANN201
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    sitl = sitl_factory(instances=request.param, speedup=5.0, params={"FS_GCS_ENABLE": 0})
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(Settings(state_dir=tmp_path, links=[v.pymavlink_url for v in sitl],
                              heartbeat_hz=5.0))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    c = httpx.Client(base_url=url + "/api/v1", timeout=20)
    for _ in range(100):
        try:
            c.get("/health")
            break
        except httpx.HTTPError:
            time.sleep(0.05)
    tok = c.post("/auth/login", json={"username": "admin", "password": "admin"}).json()
    c.headers["Authorization"] = f"Bearer {tok['access_token']}"
    c.post("/auth/password", json={"old_password": "admin", "new_password": "operator-pass-1"})
    c.token = tok["access_token"]  # type: ignore[attr-defined]
    c.ws_url = url.replace("http", "ws") + "/api/v1/ws/telemetry"  # type: ignore[attr-defined]
    yield c
    server.should_exit = True
    thread.join(10)


def wait_vehicle(c: httpx.Client, cond, timeout_s: float = 30.0) -> dict:  # noqa: ANN001
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        vs = c.get("/vehicles").json()
        if vs:
            last = vs[0]
            if cond(last):
                return last
        time.sleep(0.2)
    raise AssertionError(f"vehicle never reached the state; last {last}")


def command(c: httpx.Client, body: dict) -> dict:
    r = c.post("/vehicles/1/commands", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def test_commands_telemetry_and_tlog(gcs: httpx.Client, tmp_path: Path) -> None:
    import websockets

    from gcs.api.routes.ws import ws_subprotocols

    v = wait_vehicle(gcs, lambda v: v["gps_fix"] >= 3 and v["battery_v"])
    assert v["mode"] == "STABILIZE" and not v["armed"] and v["connected"]

    async def ws_messages(n: int) -> list[dict]:
        out: list[dict] = []
        async with websockets.connect(gcs.ws_url, subprotocols=ws_subprotocols(gcs.token)) as ws:
            while len(out) < n:
                m = json.loads(await ws.recv())
                out += m["items"] if m["type"] == "batch" else [m]
        return out
    msgs = asyncio.run(ws_messages(12))
    assert all(m["type"] == "vehicle" and m["vehicle"]["sysid"] == 1 for m in msgs)

    async def refused() -> int:
        async with websockets.connect(gcs.ws_url, subprotocols=ws_subprotocols("wrong")) as ws:
            try:
                await ws.recv()
            except websockets.ConnectionClosed as exc:
                return exc.rcvd.code if exc.rcvd else 0
        return 0
    assert asyncio.run(refused()) == 4401

    assert command(gcs, {"kind": "takeoff", "alt_m": 8})["result"] == "ACCEPTED"
    v = wait_vehicle(gcs, lambda v: v["relative_alt_m"] > 7)
    assert v["mode"] == "GUIDED" and v["armed"]
    target = (v["lat"] + 0.0002, v["lon"] + 0.0001)
    command(gcs, {"kind": "goto", "lat": target[0], "lon": target[1], "alt_m": 8})
    wait_vehicle(gcs, lambda v: abs(v["lat"] - target[0]) < 2e-5
                 and abs(v["lon"] - target[1]) < 2e-5, 40)
    command(gcs, {"kind": "mode", "mode": "LOITER"})
    assert wait_vehicle(gcs, lambda v: v["mode"] == "LOITER")
    command(gcs, {"kind": "land"})
    v = wait_vehicle(gcs, lambda v: not v["armed"], 60)
    assert v["relative_alt_m"] < 1.0 and v["energy_used_wh"] > 0

    audit = [a["action"] for a in gcs.get("/audit").json()]
    assert audit[:4] == ["command.land", "command.mode", "command.goto", "command.takeoff"]

    flights = []
    for _ in range(50):
        flights = gcs.get("/flights").json()
        if flights and flights[0]["ended_at"]:
            break
        time.sleep(0.1)
    assert flights and flights[0]["frames"] > 100
    r = gcs.get(f"/flights/{flights[0]['id']}/tlog")
    assert r.status_code == 200 and len(r.content) == flights[0]["bytes"]
    from pymavlink import mavutil

    tmp = tmp_path / "downloaded.tlog"  # not in the source tree: parallel runs share that
    tmp.write_bytes(r.content)
    log = mavutil.mavlink_connection(str(tmp))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    log.close()
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "COMMAND_ACK"} <= types
    assert "COMMAND_LONG" in types or "COMMAND_INT" in types  # both directions recorded
    track = gcs.get(f"/flights/{flights[0]['id']}/track").json()["points"]
    assert len(track) > 20 and max(p["alt_m"] for p in track) > 7


@pytest.mark.parametrize("gcs", [2], indirect=True)
def test_two_vehicles_fly_one_mission_as_mavlink_missions(gcs: httpx.Client) -> None:
    deadline = time.monotonic() + 30
    vs: list[dict] = []
    while time.monotonic() < deadline:
        vs = gcs.get("/vehicles").json()
        if len(vs) == 2 and all(v["gps_fix"] >= 3 for v in vs):
            break
        time.sleep(0.2)
    assert [v["sysid"] for v in vs] == [1, 2]
    lat, lon = vs[0]["lat"], vs[0]["lon"]
    body = {"name": "pair", "altitude_m": 8, "finish": "land", "limits": {"v_max_m_s": 4,
                                                                        "a_max_m_s2": 2},
            "vehicles": [
                {"sysid": 1, "waypoints": [{"lat": lat + 2e-4, "lon": lon, "alt_m": 8}]},
                {"sysid": 2, "waypoints": [{"lat": lat, "lon": lon + 3e-4, "alt_m": 12}]}]}
    mid = gcs.post("/missions", json=body).json()["id"]
    r = gcs.post(f"/missions/{mid}/start", json={"via": "mavlink"})
    assert r.status_code == 200, r.text
    assert [v["items"] for v in r.json()["vehicles"]] == [5, 5]
    seen_flying: set[int] = set()
    deadline = time.monotonic() + 90
    p: dict = {}
    while time.monotonic() < deadline:
        p = gcs.get(f"/missions/{mid}/progress").json()
        for v in gcs.get("/vehicles").json():
            if v["armed"] and v["relative_alt_m"] > 6:
                seen_flying.add(v["sysid"])
        if p["state"] == "done":
            break
        time.sleep(0.3)
    assert seen_flying == {1, 2} and p["state"] == "done", p
    end = {v["sysid"]: v for v in gcs.get("/vehicles").json()}
    assert abs(end[1]["lat"] - (lat + 2e-4)) < 3e-5  # landed at its own last waypoint
    assert abs(end[2]["lon"] - (lon + 3e-4)) < 3e-5
    assert gcs.get(f"/missions/{mid}").json()["state"] == "done"
