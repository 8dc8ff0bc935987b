"""GCS HTTP API in process (no MAVLink link): auth and roles, missions CRUD with audit, bad
input → 422 naming the field with nothing written, plan preview, export/import round trips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gcs.app import create_app
from gcs.core.config import Settings

pytestmark = pytest.mark.unit
HOME = (44.418163, 26.086555)
PASSWORD = "operator-pass-1"


def mission(**kw) -> dict:
    lat, lon = HOME
    body = {"name": "square", "planner": "minsnap", "altitude_m": 10, "finish": "rtl",
            "vehicles": [{"sysid": 1, "waypoints": [
                {"lat": lat + 0.0003, "lon": lon, "alt_m": 10},
                {"lat": lat + 0.0003, "lon": lon + 0.0004, "alt_m": 12},
                {"lat": lat, "lon": lon + 0.0004, "alt_m": 10}]}],
            "obstacles": [{"kind": "circle", "lat": lat - 0.001, "lon": lon, "radius_m": 5}],
            "sensors": [{"name": "S1", "lat": lat + 0.0001, "lon": lon, "range_m": 40}]}
    body.update(kw)
    return body


@pytest.fixture
def client(tmp_path: Path, database_url: str):  # SQLite, then PostgreSQL (tests/conftest.py)
    app = create_app(Settings(state_dir=tmp_path, links=[], tile_url="",
                              database_url=database_url))
    with TestClient(app) as c:
        yield c


def login(c: TestClient, user: str, password: str) -> dict:
    r = c.post("/api/v1/auth/login", json={"username": user, "password": password})
    assert r.status_code == 200, r.text
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


@pytest.fixture
def admin(client: TestClient) -> dict:
    h = login(client, "admin", "admin")
    r = client.post("/api/v1/auth/password", headers=h,
                    json={"old_password": "admin", "new_password": PASSWORD})
    assert r.status_code == 200
    return h


def test_health_and_openapi(client: TestClient) -> None:
    assert client.get("/api/v1/health").json()["status"] == "ok"
    spec = client.get("/openapi.json").json()
    assert "/api/v1/vehicles" in spec["paths"] and "/api/v1/missions" in spec["paths"]
    assert client.get("/api/v1/config").json()["fence_ceiling_m"] == 100


def test_first_run_password_must_change(client: TestClient) -> None:
    assert client.post("/api/v1/auth/login",
                       json={"username": "admin", "password": "nope"}).status_code == 401
    assert client.get("/api/v1/vehicles").status_code == 401
    h = login(client, "admin", "admin")
    r = client.get("/api/v1/vehicles", headers=h)
    assert r.status_code == 403 and "first-run password" in r.json()["message"]
    short = client.post("/api/v1/auth/password", headers=h,
                        json={"old_password": "admin", "new_password": "short"})
    assert short.status_code == 422
    assert client.post("/api/v1/auth/password", headers=h,
                       json={"old_password": "admin", "new_password": PASSWORD}).status_code == 200
    assert client.get("/api/v1/vehicles", headers=h).json() == []
    assert client.post("/api/v1/auth/login",
                       json={"username": "admin", "password": "admin"}).status_code == 401


def test_viewer_cannot_command_or_edit(client: TestClient, admin: dict) -> None:
    r = client.post("/api/v1/users", headers=admin,
                    json={"username": "watcher", "password": "viewer-pass", "role": "viewer"})
    assert r.status_code == 201
    v = login(client, "watcher", "viewer-pass")
    assert client.get("/api/v1/missions", headers=v).status_code == 200
    for method, path, body in (("POST", "/api/v1/missions", mission()),
                               ("POST", "/api/v1/vehicles/1/commands", {"kind": "arm"}),
                               ("POST", "/api/v1/missions/1/start", None)):
        r = client.request(method, path, headers=v, json=body)
        assert r.status_code == 403 and "viewer" in r.json()["message"], (path, r.text)
    assert client.post("/api/v1/users", headers=v, json={
        "username": "x", "password": "12345678"}).status_code == 403


def test_mission_crud_is_audited(client: TestClient, admin: dict) -> None:
    r = client.post("/api/v1/missions", headers=admin, json=mission())
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    assert r.json()["body"]["sensors"][0]["range_m"] == 40
    edited = mission(name="square 2")
    edited["vehicles"][0]["waypoints"].reverse()
    r = client.put(f"/api/v1/missions/{mid}", headers=admin, json=edited)
    assert r.status_code == 200 and r.json()["name"] == "square 2"
    assert [m["id"] for m in client.get("/api/v1/missions", headers=admin).json()] == [mid]
    assert client.delete(f"/api/v1/missions/{mid}", headers=admin).status_code == 204
    assert client.get(f"/api/v1/missions/{mid}", headers=admin).status_code == 404
    actions = [(a["username"], a["action"]) for a in
               client.get("/api/v1/audit", headers=admin).json()]
    assert actions[:3] == [("admin", "mission.delete"), ("admin", "mission.update"),
                           ("admin", "mission.create")]


def _bad(path: list, value) -> dict:  # noqa: ANN001
    body = mission()
    target = body
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return body


@pytest.mark.parametrize(("body", "field"), [
    (_bad(["vehicles", 0, "waypoints", 1, "lat"], 91.0), "vehicles.0.waypoints.1.lat"),
    (_bad(["vehicles", 0, "waypoints", 0, "lon"], -180.5), "vehicles.0.waypoints.0.lon"),
    (_bad(["vehicles", 0, "waypoints", 2, "alt_m"], 110.0), "vehicles[0].waypoints[2].alt_m"),
    (_bad(["vehicles", 0, "waypoints", 2, "alt_m"], 150.0), "vehicles.0.waypoints.2.alt_m"),
    (mission(vehicles=mission()["vehicles"] * 2), "vehicles"),  # one sysid twice
    (_bad(["altitude_m"], 120.0), "altitude_m"),
    (_bad(["vehicles", 0, "waypoints"], []), "vehicles.0.waypoints"),
    (_bad(["vehicles"], []), "vehicles"),
    (_bad(["limits"], {"v_max_m_s": -1, "a_max_m_s2": 2}), "limits.v_max_m_s"),
    (_bad(["obstacles", 0, "radius_m"], 0), "obstacles.0.circle.radius_m"),
    (_bad(["planner"], "teleport"), "planner"),
])
def test_bad_missions_are_refused_with_the_field(client: TestClient, admin: dict, body: dict,
                                                 field: str) -> None:
    for method, path in (("POST", "/api/v1/missions"), ("POST", "/api/v1/plans")):
        r = client.request(method, path, headers=admin, json=body)
        assert r.status_code == 422, r.text
        text = json.dumps(r.json())
        locs = [".".join(str(x) for x in d["loc"][1:]) for d in r.json()["detail"]]
        assert any(field in loc for loc in locs) or field in text, (field, text)
    assert client.get("/api/v1/missions", headers=admin).json() == []


def test_nan_is_refused(client: TestClient, admin: dict) -> None:
    text = json.dumps(mission()).replace('"alt_m": 12', '"alt_m": NaN')
    r = client.post("/api/v1/missions", headers={**admin, "Content-Type": "application/json"},
                    content=text)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"][-1] == "alt_m"
    assert client.get("/api/v1/missions", headers=admin).json() == []


def test_plan_preview_gives_path_length_duration_energy(client: TestClient, admin: dict) -> None:
    r = client.post("/api/v1/plans", headers=admin, json=mission())
    assert r.status_code == 200, r.text
    v = r.json()["vehicles"][0]
    assert v["sysid"] == 1 and 60 < v["length_m"] < 200
    assert v["duration_s"] > 0 and v["energy_wh"] > 0 and 150 < v["mean_power_w"] < 300
    speeds = [p["speed_m_s"] for p in v["path"]]
    assert max(speeds) <= 3.0 + 1e-6 and speeds[0] < 0.01
    assert abs(v["path"][0]["lat"] - (HOME[0] + 0.0003)) < 1e-6
    # a waypoint inside an obstacle: the planner's refusal reaches the operator as a 422
    lat, lon = HOME
    body = mission(obstacles=[{"kind": "circle", "lat": lat + 0.0003, "lon": lon,
                               "radius_m": 5}])
    r = client.post("/api/v1/plans", headers=admin, json=body)
    assert r.status_code == 422 and "obstacle" in r.json()["message"]


def test_commands_need_a_connected_vehicle(client: TestClient, admin: dict) -> None:
    r = client.post("/api/v1/vehicles/7/commands", headers=admin, json={"kind": "arm"})
    assert r.status_code == 409 and r.json()["field"] == "sysid"
    r = client.post("/api/v1/vehicles/7/commands", headers=admin,
                    json={"kind": "goto", "lat": 44.0, "lon": 26.0, "alt_m": 500})
    assert r.status_code == 422 and r.json()["field"] == "alt_m"
    r = client.post("/api/v1/vehicles/7/commands", headers=admin,
                    json={"kind": "mode", "mode": "WARP"})
    assert r.status_code == 422
    audit = client.get("/api/v1/audit", headers=admin).json()
    assert audit[0]["action"] == "command.goto" and audit[0]["outcome"] == "invalid_input"


@pytest.mark.parametrize("fmt", ["waypoints", "plan"])
def test_export_then_import_round_trip(client: TestClient, admin: dict, fmt: str) -> None:
    mid = client.post("/api/v1/missions", headers=admin, json=mission()).json()["id"]
    r = client.get(f"/api/v1/missions/{mid}/export?format={fmt}", headers=admin)
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    back = client.post("/api/v1/missions/import", headers=admin,
                       json={"filename": f"x.{fmt}", "content": r.text})
    assert back.status_code == 201, back.text
    wps = back.json()["body"]["vehicles"][0]["waypoints"]
    orig = mission()["vehicles"][0]["waypoints"]
    assert len(wps) == len(orig)
    for a, b in zip(wps, orig, strict=True):
        assert math.isclose(a["lat"], b["lat"], abs_tol=1e-7) and a["alt_m"] == b["alt_m"]
    assert back.json()["body"]["finish"] == "rtl"
    assert back.json()["body"]["altitude_m"] == 10


def test_kml_export(client: TestClient, admin: dict) -> None:
    import xml.etree.ElementTree as ET

    mid = client.post("/api/v1/missions", headers=admin, json=mission()).json()["id"]
    r = client.get(f"/api/v1/missions/{mid}/export?format=kml", headers=admin)
    assert r.status_code == 200
    root = ET.fromstring(r.text)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    names = [n.text for n in root.iterfind(".//k:Placemark/k:name", ns)]
    assert names[:3] == ["WP1", "WP2", "WP3"] and "route" in names and "S1" in names
    assert "planned path" not in names
    r = client.get(f"/api/v1/missions/{mid}/export?format=kml&with_path=true", headers=admin)
    path = [p for p in ET.fromstring(r.text).iterfind(".//k:Placemark", ns)
            if p.findtext("k:name", namespaces=ns) == "planned path"]
    assert len(path) == 1
    coords = path[0].findtext(".//k:coordinates", namespaces=ns).split()
    assert len(coords) > 50


def test_health_names_a_link_that_cannot_come_up(tmp_path: Path) -> None:
    import socket
    import time

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        uri = f"udpin:127.0.0.1:{taken.getsockname()[1]}"
        with TestClient(create_app(Settings(state_dir=tmp_path, links=[uri]))) as c:
            deadline = time.monotonic() + 3
            while True:
                link = c.get("/api/v1/health").json()["links"][0]
                if link["error"] or time.monotonic() > deadline:
                    break
                time.sleep(0.05)
    assert link["uri"] == uri and not link["up"] and "Address already in use" in link["error"]


def test_farm_progress_needs_a_viewer_and_starts_empty(client: TestClient, admin: dict) -> None:
    assert client.get("/api/v1/farm/progress").status_code == 401
    r = client.get("/api/v1/farm/progress", headers=admin)
    assert r.status_code == 200 and r.json() == {"sensors": [], "data_kb": 0.0,
                                                  "collected_kb": 0.0, "complete": 0,
                                                  "fraction": None}
