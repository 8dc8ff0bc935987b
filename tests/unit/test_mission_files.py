"""Our own mission files round-trip through the GCS API (export → import gives the mission
back: speed, finish, altitudes, obstacles and, in .plan, the planner's options), and MAVSDK's
QGC importer reads our .plan item for item."""

from __future__ import annotations

import copy
import json
import socket
import threading
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from companion.mission.schema import MissionIn
from gcs.app import create_app
from gcs.core.config import Settings
from gcs.missions.items import DO_CHANGE_SPEED, NAV_LAND, NAV_WAYPOINT, RawItem
from gcs.missions.items import items_to_waypoints as fold
from gcs.missions.plan_file import export_plan, parse_plan

pytestmark = pytest.mark.unit
LAT, LON = 44.418163, 26.086555
HOME = (LAT, LON, 81.5)
MISSION = {
    "name": "survey-7", "planner": "minjerk", "limits": {"v_max_m_s": 4.0, "a_max_m_s2": 1.5},
    "safety_distance_m": 1.5, "clearance": "samples", "separation_m": 2.0, "altitude_m": 12.0,
    "finish": "land",
    "setpoint_rate_hz": 20.0, "allocation": "uniform", "dt_s": 0.25,
    "vehicles": [{"sysid": 3, "waypoints": [
        {"lat": 44.4184630, "lon": 26.0865550, "alt_m": 12.0},
        {"lat": 44.4184630, "lon": 26.0869550, "alt_m": 17.5},
        {"lat": 44.4181630, "lon": 26.0869550},  # the mission's altitude
        {"lat": 44.4182630, "lon": 26.0867550, "alt_m": 9.25}]}],
    "obstacles": [{"kind": "circle", "lat": 44.4178, "lon": 26.0866, "radius_m": 4.5},
                  {"kind": "polygon", "vertices": [{"lat": 44.4190, "lon": 26.0860},
                                                   {"lat": 44.4190, "lon": 26.0862},
                                                   {"lat": 44.4192, "lon": 26.0861}]}],
    "sensors": [{"name": "S1", "lat": 44.4183, "lon": 26.0866, "range_m": 40.0}]}


@pytest.fixture
def client(tmp_path: Path):
    with TestClient(create_app(Settings(state_dir=tmp_path, links=[], tile_url=""))) as c:
        h = {"Authorization": "Bearer " + c.post("/api/v1/auth/login", json={
            "username": "admin", "password": "admin"}).json()["access_token"]}
        assert c.post("/api/v1/auth/password", headers=h, json={
            "old_password": "admin", "new_password": "files-pass-1"}).status_code == 200
        c.headers.update(h)
        yield c


def _flown(body: dict) -> dict:
    """The mission as flown: each waypoint's altitude spelled out."""
    out = MissionIn.model_validate(body).model_dump(mode="json")
    for v in out["vehicles"]:
        for w in v["waypoints"]:
            w["alt_m"] = w["alt_m"] if w["alt_m"] is not None else out["altitude_m"]
    return out


def _round_trip(client: TestClient, body: dict, fmt: str) -> tuple[dict, list[str]]:
    mid = client.post("/api/v1/missions", json=body).json()["id"]
    r = client.get(f"/api/v1/missions/{mid}/export?format={fmt}")
    assert r.status_code == 200, r.text
    back = client.post("/api/v1/missions/import", json={
        "filename": f"x.{fmt}", "content": r.text, "sysid": body["vehicles"][0]["sysid"]})
    assert back.status_code == 201, back.text
    parsed = client.post("/api/v1/files/parse", json={"filename": f"x.{fmt}",
                                                      "content": r.text}).json()
    return back.json()["body"], parsed["warnings"]


@pytest.mark.parametrize("finish", ["land", "rtl", "hold"])
def test_plan_file_round_trip_is_lossless(client: TestClient, finish: str) -> None:
    body = {**MISSION, "finish": finish}
    back, warnings = _round_trip(client, body, "plan")
    want = _flown(body)
    # a .plan fence lists polygons before circles: the same obstacles, grouped by kind
    assert sorted(back.pop("obstacles"), key=repr) == sorted(want.pop("obstacles"), key=repr)
    assert back == want
    assert warnings == []


@pytest.mark.parametrize("finish", ["land", "rtl", "hold"])
def test_waypoints_file_round_trip_keeps_speed_finish_altitudes(client: TestClient,
                                                                finish: str) -> None:
    body = {**MISSION, "finish": finish}
    back, warnings = _round_trip(client, body, "waypoints")
    want = _flown(body)
    assert back["vehicles"] == want["vehicles"]  # no sixth waypoint from the LAND
    assert back["limits"]["v_max_m_s"] == 4.0  # DO_CHANGE_SPEED, not the 3 m/s default
    assert (back["finish"], back["altitude_m"]) == (finish, 12.0)
    # QGC WPL 110 has no place for a fence or the planner's options: defaults come back
    assert back["obstacles"] == [] and back["planner"] == "minenergy"
    assert warnings == []


def test_box_obstacle_comes_back_as_the_same_keep_out(client: TestClient) -> None:
    box = {"kind": "box", "vertices": [{"lat": 44.4190, "lon": 26.0860},
                                       {"lat": 44.4192, "lon": 26.0863}]}
    back, _ = _round_trip(client, {**MISSION, "obstacles": [box]}, "plan")
    (poly,) = back["obstacles"]
    assert poly["kind"] == "polygon"
    assert {(v["lat"], v["lon"]) for v in poly["vertices"]} == {
        (44.4190, 26.0860), (44.4190, 26.0863), (44.4192, 26.0863), (44.4192, 26.0860)}


def _item(cmd: int, lat: float = 0.0, lon: float = 0.0, alt: float = 0.0,
          params: tuple = (0.0, 0.0, 0.0, 0.0), where: str = "item") -> RawItem:
    return RawItem(where, cmd, 3, list(params), lat, lon, alt)


def test_land_elsewhere_is_still_flown_to_and_one_speed_is_kept() -> None:
    items = [_item(DO_CHANGE_SPEED, params=(1, 5.0, -1, 0)),
             _item(NAV_WAYPOINT, 44.4, 26.0, 10.0),
             _item(DO_CHANGE_SPEED, params=(1, 7.0, -1, 0), where="item 3"),
             _item(NAV_LAND, 44.401, 26.0)]
    out = fold(items, None, drop_unsupported=False)
    assert out.speed_m_s == 5.0 and out.finish == "land"
    assert [w["lat"] for w in out.waypoints] == [44.4, 44.401]  # a LAND somewhere else
    assert any("item 3" in w and "7" in w for w in out.warnings)


def test_speed_above_the_bound_is_flown_at_the_bound(client: TestClient) -> None:
    body = _flown(MISSION)
    doc = json.loads(export_plan(body, 3, HOME))
    (speed,) = [it for it in doc["mission"]["items"] if it["command"] == DO_CHANGE_SPEED]
    speed["params"][1] = 35.0
    text = json.dumps(doc)
    assert parse_plan(text)["speed_m_s"] == 35.0
    r = client.post("/api/v1/missions/import", json={"filename": "f.plan", "content": text,
                                                     "sysid": 3})
    assert r.status_code == 201, r.text
    assert r.json()["body"]["limits"]["v_max_m_s"] == 20.0


def test_mavsdk_reads_our_plan_item_for_item(tmp_path: Path) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionRaw
    from pymavlink import mavutil

    from gcs.missions.items import vehicle_items

    body = copy.deepcopy(_flown(MISSION))
    path = tmp_path / "ours.plan"
    path.write_text(export_plan(body, 3, HOME))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.COMPANION_COMPUTER))
    sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    stop = threading.Event()

    def heartbeats() -> None:  # an autopilot for MAVSDK to attach the plugin to
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=3,
                                       source_component=1)
        while not stop.is_set():
            m.mav.heartbeat_send(2, 3, 1, 0, 3)
            time.sleep(0.1)
        m.close()

    beat = threading.Thread(target=heartbeats, daemon=True)
    beat.start()
    try:
        system = sdk.first_autopilot(10.0)
        assert system is not None
        data = MissionRaw(system).import_qgroundcontrol_mission(str(path))
    finally:
        stop.set()
        beat.join(2.0)
    ours = vehicle_items(body, 3, HOME)
    got = data.mission_items
    assert len(got) == len(ours)  # seq 0: the planned home, as ArduPilot numbers it
    for k, (g, o) in enumerate(zip(got, ours, strict=True)):
        assert g.seq == k and g.command == o.command, (k, g.command, o.command)
        assert [g.param1, g.param2, g.param3, g.param4] == pytest.approx(list(o.params)), k
        assert (g.x, g.y) == (round(o.lat * 1e7), round(o.lon * 1e7)), k
        assert g.z == pytest.approx(o.alt), k
    fence = data.geofence_items
    assert [f.command for f in fence] == [5002, 5002, 5002, 5004]  # polygon, then circle
    assert fence[3].param1 == pytest.approx(4.5)
    assert (fence[3].x, fence[3].y) == (444178000, 260866000)
