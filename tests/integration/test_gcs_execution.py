"""The GCS executor through a real companion (its API in-process, one SITL vehicle): the
mission body goes to POST /api/v1/missions whole, then /start; pause and abort are forwarded
and the companion's state comes back as progress; a companion refusal reaches the operator
with its message; with no companion answering, "auto" falls back to the MAVLink path."""

from __future__ import annotations

import asyncio
import time

import httpx
import pymap3d
import pytest

from companion.testing import Companion
from ecoswarm.reliability.stack import free_tcp_port
from firmware_sitl.testing import THESIS_HOME
from gcs.core.errors import Conflict, GcsError
from gcs.execution import Executor
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

pytestmark = pytest.mark.integration
SPEEDUP = 3.0
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg


def body(north_m: float = 40.0, **extra: object) -> dict:
    lat, lon, _ = pymap3d.enu2geodetic(0.0, north_m, 0.0, LAT0, LON0, 0.0)
    return {"name": "north", "planner": "minjerk",
            "limits": {"v_max_m_s": 3.0, "a_max_m_s2": 1.5}, "safety_distance_m": 1.0,
            "altitude_m": 3.0, "finish": "hold", "setpoint_rate_hz": 25,
            "vehicles": [{"sysid": 1, "waypoints": [{"lat": LAT0, "lon": LON0},
                                                    {"lat": float(lat), "lon": float(lon)}]}],
            "obstacles": [], "sensors": [{"name": "s", "lat": LAT0, "lon": LON0,
                                          "range_m": 9}], **extra}


def executor(companion_url: str, token: str = "") -> Executor:
    hub = TelemetryHub([], request_rate_hz=0)
    return Executor(hub, Commander(hub), companion_url, httpx.AsyncClient(timeout=10.0),
                    token)


async def until(cond, timeout_s: float, what: str):  # noqa: ANN001, ANN201
    deadline = time.monotonic() + timeout_s
    while True:
        value = await cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        await asyncio.sleep(0.2)


def test_start_pause_abort_through_the_companion(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    with Companion(autopilots=[sitl[0].pymavlink_url], speedup=SPEEDUP) as c:
        c.wait_ready([1])
        mission = body()

        async def run() -> None:
            ex = executor(c.api.url, c.api.token)
            r = await ex.start(5, mission)
            assert r.via == "companion" and r.state == "running" and r.companion_id
            with pytest.raises(Conflict):
                await ex.start(5, mission)  # already running
            # every field was forwarded and the companion kept the body as it is
            request = c.service.store.get(r.companion_id).request  # the companion's record
            assert request["sensors"][0]["name"] == "s"
            assert [(w["lat"], w["lon"]) for w in request["vehicles"][0]["waypoints"]] == \
                [(w["lat"], w["lon"]) for w in mission["vehicles"][0]["waypoints"]]
            await until(lambda: _progress_above(ex, 0.2), 90.0, "a fifth of the trajectory")
            assert (await ex.act(5, "pause")).state == "paused"
            await until(lambda: _state(ex, "paused"), 10.0, "paused as the companion says")
            assert c.mission(r.companion_id)["state"] == "paused"
            assert (await ex.act(5, "abort")).state in ("aborted", "done")
            await until(lambda: _state(ex, "aborted"), 10.0, "aborted")
            assert c.service.autopilot(1).mode == "LOITER"
            await ex.close()
        asyncio.run(run())


async def _progress_above(ex: Executor, fraction: float) -> bool:
    p = await ex.progress(5)
    return p["state"] == "running" and (p["vehicles"][0]["fraction"] or 0.0) > fraction


async def _state(ex: Executor, state: str) -> bool:
    return (await ex.progress(5))["state"] == state


def test_companion_refusal_is_reported() -> None:
    """A companion that knows no vehicle 1 refuses the mission (422 naming sysid 1): the GCS
    reports its reason to the operator and the run is failed."""
    with Companion(autopilots=[]) as c:
        async def run() -> None:
            ex = executor(c.api.url, c.api.token)
            with pytest.raises(GcsError) as e:
                await ex.start(1, body(), "companion")
            assert "422" in e.value.message and "unknown sysid 1" in e.value.message
            assert (await ex.progress(1))["state"] == "failed"
            assert c.http.get("/api/v1/missions").json() == []  # nothing was created
            await ex.close()
        asyncio.run(run())


def test_auto_falls_back_to_mavlink_without_companion() -> None:
    """Nothing listens at the companion's address: "auto" takes the MAVLink path, which
    refuses a vehicle the GCS has not heard."""
    async def run() -> None:
        ex = executor(f"http://127.0.0.1:{free_tcp_port()}")
        assert not await ex.companion_available()
        with pytest.raises(GcsError) as e:
            await ex.start(1, body())
        assert "not connected" in e.value.message
        await ex.close()
    asyncio.run(run())
