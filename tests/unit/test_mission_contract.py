"""One mission contract: the GCS preview and the companion plan the same mission to the same
samples through their real HTTP routes, refuse the same bad field with the same 422, and the
GCS forwards the mission to the companion whole (no field dropped, none refused)."""

from __future__ import annotations

import asyncio
import copy
import dataclasses
from pathlib import Path
from types import SimpleNamespace

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from companion.api import create_app as companion_app
from companion.geo import MissionFrame
from companion.mission.schema import MissionIn, spec_option_names
from companion.planner import PATH_DT_S, TRACKING_ALLOWANCE_M, MissionSpec
from companion.planning.geometry import Box, Circle, face_clearance, polyline_min_distance
from companion.planning.result import SUBSTEPS
from companion.service import CompanionService
from companion.settings import CompanionSettings
from gcs.app import create_app as gcs_app
from gcs.core.config import Settings
from gcs.core.errors import GcsError
from gcs.execution import Executor
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

pytestmark = pytest.mark.unit
LAT, LON = 44.418163, 26.086555
D = 0.0002  # ~22 m north, ~16 m east
TOKEN = "contract-test-token"


def _wp(dn: float, de: float, alt: float | None = None) -> dict:
    w = {"lat": round(LAT + dn * D, 8), "lon": round(LON + de * D, 8)}
    return w if alt is None else {**w, "alt_m": alt}


MINACC = {"name": "minacc", "planner": "minacc", "limits": {"v_max_m_s": 4, "a_max_m_s2": 2},
          "safety_distance_m": 1.0, "altitude_m": 8, "finish": "land",
          "vehicles": [{"sysid": 1, "waypoints": [_wp(0, 0, 8), _wp(1, 0, 10), _wp(1, 1, 8),
                                                  _wp(0, 1)]}],
          "obstacles": [{"kind": "circle", **_wp(-1, 0.5), "radius_m": 3}]}
# two vehicles converging from 22 m to 3.6 m apart (separation_m 2.5), an obstacle beside.
# Their straight lines are free, so IRRT* is not sampled and the plan is deterministic: where
# OMPL samples (a blocked line, crossing paths) its time-budgeted Informed RRT* differs from
# call to call, in one process as in two, and only the guarantees can be compared
# (test_crossing_formation_keeps_the_separation_both_ways).
FORMATION = {"name": "converge", "planner": "irrtoptacc",
             "limits": {"v_max_m_s": 3, "a_max_m_s2": 2}, "safety_distance_m": 1.0,
             "separation_m": 2.5, "altitude_m": 10, "finish": "hold", "dt_s": 0.5,
             "vehicles": [{"sysid": 1, "waypoints": [_wp(0, 0), _wp(0.5, 1.5)]},
                          {"sysid": 2, "waypoints": [_wp(1, 0), _wp(0.66, 1.5)]}],
             "obstacles": [{"kind": "box", "vertices": [_wp(1.3, 1.3), _wp(1.5, 1.6)]}]}
CROSSING = {**FORMATION, "name": "cross",
            "vehicles": [{"sysid": 1, "waypoints": [_wp(0, 0), _wp(1, 1)]},
                         {"sysid": 2, "waypoints": [_wp(1, 0), _wp(0, 1)]}],
            "obstacles": [{"kind": "circle", **_wp(0.5, 0.62), "radius_m": 1.5}]}


@pytest.fixture
def gcs(tmp_path: Path):
    with TestClient(gcs_app(Settings(state_dir=tmp_path / "gcs", links=[], tile_url=""))) as c:
        h = {"Authorization": "Bearer " + c.post("/api/v1/auth/login", json={
            "username": "admin", "password": "admin"}).json()["access_token"]}
        assert c.post("/api/v1/auth/password", headers=h, json={
            "old_password": "admin", "new_password": "contract-pass-1"}).status_code == 200
        c.headers.update(h)
        yield c


@pytest.fixture
def service(tmp_path: Path) -> CompanionService:
    svc = CompanionService(CompanionSettings(autopilots=[], state_dir=tmp_path / "companion",
                                             api_token=TOKEN))
    # two known vehicles without a link: plans start at each first waypoint, as the GCS's do
    svc.autopilots = [SimpleNamespace(sysid=s, connected=False, frame_pair=None)
                      for s in (1, 2)]  # type: ignore[list-item]
    return svc


@pytest.fixture
def companion(service: CompanionService):
    with TestClient(companion_app(service, TOKEN)) as c:
        c.headers["Authorization"] = f"Bearer {TOKEN}"
        yield c


@pytest.mark.parametrize("body", [MINACC, FORMATION], ids=["minacc", "formation"])
def test_preview_is_the_companion_plan(gcs: TestClient, companion: TestClient,
                                       body: dict) -> None:
    b = companion.post("/api/v1/plans", json=body)  # first: pays the solvers' imports
    a = gcs.post("/api/v1/plans?from_vehicle=false", json=body)
    assert a.status_code == 200, a.text
    assert b.status_code == 200, b.text
    pa, pb = a.json(), b.json()
    for key in ("planner", "status", "duration_s", "min_separation_m", "min_clearance_m"):
        assert pa[key] == pb[key], key
    assert pa["vehicles"] == pb["vehicles"]  # figures and every path sample, bit for bit
    assert pa["min_clearance_m"] >= body["safety_distance_m"]
    if len(body["vehicles"]) > 1:
        assert pa["min_separation_m"] >= body["separation_m"]
    # speed is a benchmark's business (shared, noisy machines): same code path, same samples


def test_crossing_formation_keeps_the_separation_both_ways(gcs: TestClient,
                                                         companion: TestClient) -> None:
    for c in (gcs, companion):
        r = c.post("/api/v1/plans?from_vehicle=false", json=CROSSING)
        assert r.status_code == 200, r.text
        p = r.json()
        assert p["planner"] == "irrtoptacc" and len(p["vehicles"]) == 2
        assert p["min_separation_m"] >= CROSSING["separation_m"]
        assert p["min_clearance_m"] >= CROSSING["safety_distance_m"]
        # level flight at the mission altitude, as the companion flies OPT*/IRRTOPT*
        assert {q["alt_m"] for v in p["vehicles"] for q in v["path"]} == {10.0}


def _bad(body: dict, path: list, value: object) -> dict:
    out = copy.deepcopy(body)
    target = out
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return out


@pytest.mark.parametrize(("body", "loc"), [
    (_bad(MINACC, ["limits", "v_max_m_s"], 25), ["body", "limits", "v_max_m_s"]),
    (_bad(MINACC, ["limits", "a_max_m_s2"], 15), ["body", "limits", "a_max_m_s2"]),
    (_bad(MINACC, ["vehicles", 0, "sysid"], 255), ["body", "vehicles", 0, "sysid"]),
    (_bad(MINACC, ["vehicles", 0, "waypoints", 1, "alt_m"], 130),
     ["body", "vehicles", 0, "waypoints", 1, "alt_m"]),
    (_bad(FORMATION, ["separation_m"], -1), ["body", "separation_m"]),
    (_bad(FORMATION, ["allocation"], "evenly"), ["body", "allocation"]),
    (_bad(FORMATION, ["obstacles", 0, "vertices"], [_wp(0, 0)]),
     ["body", "obstacles", 0, "box", "vertices"]),
    (_bad(FORMATION, ["vehicles", 1, "sysid"], 1), ["body", "vehicles"]),
    (_bad(MINACC, ["warp_factor"], 9), ["body", "warp_factor"]),
    (_bad(FORMATION, ["clearance"], "sample"), ["body", "clearance"]),
    (_bad(MINACC, ["clearence"], "samples"), ["body", "clearence"]),  # a typo is not ignored
    # refused by the planner, not the schema: a waypoint inside the obstacle
    (_bad(MINACC, ["obstacles", 0], {"kind": "circle", **_wp(1, 0), "radius_m": 3}), None),
    # OPT*/IRRTOPT* fly start to goal: three waypoints are refused naming the vehicle
    (_bad(FORMATION, ["vehicles", 0, "waypoints"], [_wp(0, 0), _wp(1, 1), _wp(2, 2)]),
     ["body", "vehicles", 0, "waypoints"]),
], ids=["v_max", "a_max", "sysid", "alt", "separation", "allocation", "box", "twice", "extra",
        "clearance", "clearance-typo", "inside-obstacle", "start-goal"])
def test_same_bad_field_same_422(gcs: TestClient, companion: TestClient, body: dict,
                                 loc: list | None) -> None:
    a = gcs.post("/api/v1/plans?from_vehicle=false", json=body)
    b = companion.post("/api/v1/plans", json=body)
    assert a.status_code == b.status_code == 422, (a.text, b.text)
    la, lb = a.json()["detail"][0]["loc"], b.json()["detail"][0]["loc"]
    assert la == lb, (la, lb)
    if loc is not None:
        assert la == loc
    if a.json()["detail"][0]["type"] != "plan_failed":  # a schema error: not stored either
        assert gcs.post("/api/v1/missions", json=body).status_code == 422


def test_gcs_forwards_every_field_and_the_companion_plans_the_preview(
        gcs: TestClient, companion: TestClient, service: CompanionService) -> None:
    """GCS executor → companion's real POST /api/v1/missions (ASGI in process): nothing
    dropped or refused, and the plan it would fly is the GCS's preview, sample for sample."""
    stored = gcs.post("/api/v1/missions", json={**FORMATION, "sensors": [
        {"name": "S1", "lat": LAT, "lon": LON, "range_m": 30}]})
    assert stored.status_code == 201, stored.text
    body = stored.json()["body"]
    preview = gcs.post("/api/v1/plans?from_vehicle=false", json=body).json()

    async def run() -> None:
        client = httpx.AsyncClient(transport=httpx.ASGITransport(app=companion.app),
                                   timeout=30.0)
        ex = Executor(TelemetryHub([], request_rate_hz=0), Commander(TelemetryHub([])),
                      "http://companion", client, TOKEN)
        with pytest.raises(GcsError) as err:  # planned, then /start: no vehicle connected
            await ex.start(1, body, "companion")
        assert "not connected" in err.value.message
        await ex.close()

    asyncio.run(run())
    (rec,) = service.store.all()
    assert rec.request == MissionIn.model_validate(body).model_dump()
    assert [dict(v) for v in rec.vehicles] == preview["vehicles"]


def test_every_mission_option_reaches_the_planner_spec() -> None:
    """Adding a planner option = a MissionIn field and a same-named MissionSpec field."""
    spec_fields = {f.name for f in dataclasses.fields(MissionSpec)}
    built = {"limits", "sensors", "vehicles", "obstacles", "setpoint_rate_hz", "auto_estimate",
             "reserve_pct", "member"}  # reserve_pct: MissionSpec.reserve_fraction; member:
    # its member_layer and member_sensors
    assert set(MissionIn.model_fields) - built <= spec_fields
    spec = MissionIn.model_validate(FORMATION).to_spec()
    for name in spec_option_names():
        assert getattr(spec, name) == FORMATION.get(name, MissionIn.model_fields[name].default)


# -- clearance: what safety_distance_m means, through the API -----------------------------------
FRAME = MissionFrame(LAT, LON)  # the mission frame: the first vehicle's first waypoint


def _at(x_m: float, y_m: float) -> dict:
    lat, lon = FRAME.to_geo(x_m, y_m)
    return {"lat": lat, "lon": lon}


# 12 m east past a box and a circle (local metres); δt 1 s: the path's 0.5 s points are each
# step's start, middle and end, so the held-acceleration motion can be rebuilt from the answer
SCENE = {"name": "clearance", "limits": {"v_max_m_s": 2, "a_max_m_s2": 2},
         "safety_distance_m": 1.0, "altitude_m": 10, "finish": "hold", "dt_s": 1.0,
         "auto_estimate": False, "vehicles": [{"sysid": 1, "waypoints": [_at(0, 0),
                                                                          _at(12, 0.5)]}],
         "obstacles": [{"kind": "box", "vertices": [_at(4, -1.5), _at(6, 1.5)]},
                       {"kind": "circle", **_at(9, 0), "radius_m": 1.0}]}
SCENE_OBSTACLES = (Box((4.0, -1.5), (6.0, 1.5)), Circle((9.0, 0.0), 1.0))


def _fine_grid(path: list[dict], dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(δt samples, 24 points per step) of the motion behind the path's 0.5 s points: per
    step r(τ) = r_k + v_k τ + u_k τ²/2 through its start, middle and end."""
    assert dt_s == 2 * PATH_DT_S
    t = np.array([q["t_s"] for q in path])
    xy = np.array([FRAME.to_local(q["lat"], q["lon"]) for q in path])
    assert len(t) % 2 == 1 and np.allclose(t, PATH_DT_S * np.arange(len(t)), atol=1e-3)
    r0, rm, r1 = xy[0:-1:2], xy[1::2], xy[2::2]
    u = 4.0 * (r1 - 2.0 * rm + r0) / dt_s ** 2
    v = (r1 - r0) / dt_s - 0.5 * u * dt_s
    tau = dt_s * np.arange(SUBSTEPS) / SUBSTEPS
    dense = (r0[:, None] + v[:, None] * tau[None, :, None]
             + 0.5 * u[:, None] * tau[None, :, None] ** 2).reshape(-1, 2)
    return xy[0::2], np.vstack([dense, xy[-1:]])


@pytest.mark.parametrize(("planner", "clearance"), [
    ("irrtoptacc", "continuous"), ("irrtoptacc", "samples"), ("optacc", "samples")])
def test_each_clearance_is_kept_on_a_fine_grid(gcs: TestClient, planner: str,
                                               clearance: str) -> None:
    """The same scene planned in each semantics: a continuous plan keeps the safety distance
    (plus the tracking allowance) on 24 points per step, a samples plan at every δt sample
    outside each obstacle grown face by face; the answer says which, and what it measured."""
    body = {**SCENE, "planner": planner, "clearance": clearance}
    r = gcs.post("/api/v1/plans?from_vehicle=false", json=body)
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["clearance"] == clearance
    keep = body["safety_distance_m"] + TRACKING_ALLOWANCE_M
    samples, dense = _fine_grid(plan["vehicles"][0]["path"], body["dt_s"])
    path_m = min(polyline_min_distance(o, dense)[0] for o in SCENE_OBSTACLES)
    sample_m = min(float(np.min(face_clearance(o, samples))) for o in SCENE_OBSTACLES)
    assert plan["min_clearance_m"] == pytest.approx(path_m, abs=2e-3)
    assert plan["min_sample_clearance_m"] == pytest.approx(sample_m, abs=1e-3)
    if clearance == "continuous":
        assert path_m >= keep - 1e-3, (path_m, keep)
    else:
        assert sample_m >= keep - 1e-4, (sample_m, keep)


def test_a_saved_mission_keeps_its_clearance(gcs: TestClient) -> None:
    body = {**SCENE, "planner": "irrtoptacc", "clearance": "samples"}
    stored = gcs.post("/api/v1/missions", json=body)
    assert stored.status_code == 201, stored.text
    got = gcs.get(f"/api/v1/missions/{stored.json()['id']}").json()
    assert got["body"]["clearance"] == "samples"
    assert MissionIn.model_validate(FORMATION).clearance == "continuous"  # the default
