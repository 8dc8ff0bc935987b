"""Execution through the companion's HTTP API (a fake companion behind httpx.MockTransport):
the mission body goes to POST /api/v1/missions, then /start; pause etc. are forwarded; a
companion refusal reaches the operator with its message."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest

from companion.mission.schema import MissionIn as CompanionMissionIn
from gcs.core.errors import Conflict, GcsError
from gcs.execution import Executor
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

pytestmark = pytest.mark.unit
BODY = {"name": "m", "planner": "minsnap", "limits": {"v_max_m_s": 3, "a_max_m_s2": 2},
        "safety_distance_m": 1, "altitude_m": 10, "finish": "rtl", "setpoint_rate_hz": 10,
        "vehicles": [{"sysid": 1, "waypoints": [{"lat": 44.4, "lon": 26.0, "alt_m": 10}]}],
        "obstacles": [], "sensors": [{"name": "s", "lat": 44.4, "lon": 26.0, "range_m": 9}]}


def executor(handler) -> Executor:  # noqa: ANN001
    hub = TelemetryHub([], request_rate_hz=0)
    client = httpx.AsyncClient(transport=httpx.MockTransport(handler))
    return Executor(hub, Commander(hub), "http://companion", client)


def test_start_and_pause_through_the_companion() -> None:
    calls: list[tuple[str, str, dict]] = []

    def handler(req: httpx.Request) -> httpx.Response:
        body = json.loads(req.content) if req.content else {}
        calls.append((req.method, req.url.path, body))
        if req.url.path == "/api/v1/health":
            return httpx.Response(200, json={"status": "ok"})
        if req.url.path == "/api/v1/missions":
            return httpx.Response(201, json={"id": "c-7", "state": "planned", "vehicles": []})
        if req.method == "GET":
            return httpx.Response(200, json={"id": "c-7", "state": "flying", "progress": 0.25,
                                             "phase": "cruise"})
        return httpx.Response(200, json={"id": "c-7", "state": "running"})

    async def run() -> None:
        ex = executor(handler)
        r = await ex.start(5, BODY)
        assert (r.via, r.companion_id, r.state) == ("companion", "c-7", "running")
        with pytest.raises(Conflict):
            await ex.start(5, BODY)  # already running
        assert (await ex.act(5, "pause")).state == "paused"
        p = await ex.progress(5)
        assert p["state"] == "running" and p["vehicles"][0]["fraction"] == 0.25
        await ex.close()
    asyncio.run(run())
    paths = [p for _, p, _ in calls]
    assert paths == ["/api/v1/health", "/api/v1/missions", "/api/v1/missions/c-7/start",
                     "/api/v1/missions/c-7/pause", "/api/v1/missions/c-7"]
    # every field is forwarded, and the companion's own model takes it as it is
    sent = calls[1][2]
    assert sent == BODY and CompanionMissionIn.model_validate(sent).sensors[0].name == "s"


def test_companion_refusal_is_reported() -> None:
    def handler(req: httpx.Request) -> httpx.Response:
        if req.url.path == "/api/v1/health":
            return httpx.Response(200, json={})
        return httpx.Response(422, json={"message": "waypoint inside obstacle"})

    async def run() -> None:
        ex = executor(handler)
        with pytest.raises(GcsError) as e:
            await ex.start(1, BODY, "companion")
        assert "waypoint inside obstacle" in e.value.message
        assert (await ex.progress(1))["state"] == "failed"
        await ex.close()
    asyncio.run(run())


def test_auto_falls_back_to_mavlink_without_companion() -> None:
    def handler(req: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("refused")

    async def run() -> None:
        ex = executor(handler)
        with pytest.raises(GcsError) as e:
            await ex.start(1, BODY)  # mavlink path: vehicle 1 not connected
        assert "not connected" in e.value.message
        await ex.close()
    asyncio.run(run())
