"""Importers against real files written by QGroundControl and ArduPilot's tests, and malformed
ones: refused with a message naming the item, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from shared_data import MISSIONS_DIR

from gcs.app import create_app
from gcs.core.config import Settings
from gcs.core.errors import InvalidField
from gcs.missions.plan_file import parse_plan
from gcs.missions.waypoints_file import parse_waypoints

pytestmark = pytest.mark.unit
DATA = MISSIONS_DIR
ARDU = (DATA / "ardupilot_autotest_copter_mission.waypoints").read_text()
QGC = (DATA / "mavsdk_qgroundcontrol_sample.plan").read_text()
FENCE = (DATA / "qgc_geofence_inclusion_exclusion.plan").read_text()


def test_ardupilot_mission_refuses_condition_yaw_by_default() -> None:
    with pytest.raises(InvalidField) as e:
        parse_waypoints(ARDU)
    assert "item 3" in e.value.message and "CONDITION_YAW" in e.value.message
    assert e.value.field == "item 3.command"


def test_ardupilot_mission_with_unsupported_dropped() -> None:
    p = parse_waypoints(ARDU, drop_unsupported=True)
    assert p["home"] == (-35.362881, 149.165222, 582.0)
    assert p["altitude_m"] == 20.0 and p["finish"] == "rtl"
    wps = [(w["lat"], w["lon"], w["alt_m"]) for w in p["waypoints"]]
    # item 2 keeps the take-off altitude (alt 0 = keep); item 6 climbs to 40; DO_JUMP 8 x1
    assert wps[0] == (-35.364652, 149.163501, 20.0)
    assert (-35.365361, 149.163995, 40.0) in wps
    assert wps[-2:] == [(-35.364652, 149.164531, 20.0), (-35.364652, 149.163995, 20.0)]
    assert len(wps) == 8  # 6 waypoints + the jumped-over pair again
    text = "\n".join(p["warnings"])
    assert "CONDITION_YAW" in text and "LOITER_TIME" in text and "DO_JUMP unrolled" in text


def test_qgc_sample_plan_camera_command() -> None:
    with pytest.raises(InvalidField) as e:
        parse_plan(QGC)
    assert e.value.field == "mission.items[2].command" and "2000" in e.value.message
    p = parse_plan(QGC, drop_unsupported=True)
    assert p["altitude_m"] == 50 and p["finish"] == "rtl" and len(p["waypoints"]) == 3
    assert p["waypoints"][0] == {"lat": 47.39777106, "lon": 8.5466122, "alt_m": 50.0}
    assert p["home"][2] == pytest.approx(488.931, abs=1e-3)


def test_geofence_plan_gives_an_obstacle_and_no_waypoints() -> None:
    p = parse_plan(FENCE)
    assert p["waypoints"] == [] and len(p["obstacles"]) == 1
    assert p["obstacles"][0]["kind"] == "polygon" and len(p["obstacles"][0]["vertices"]) == 4
    assert any("inclusion" in w for w in p["warnings"])


@pytest.fixture
def client(tmp_path: Path, database_url: str):  # SQLite, then PostgreSQL (tests/conftest.py)
    with TestClient(create_app(Settings(state_dir=tmp_path, links=[],
                                        database_url=database_url))) as c:
        h = {"Authorization": "Bearer " + c.post("/api/v1/auth/login", json={
            "username": "admin", "password": "admin"}).json()["access_token"]}
        c.post("/api/v1/auth/password", headers=h,
               json={"old_password": "admin", "new_password": "operator-pass-1"})
        c.headers.update(h)
        yield c


@pytest.mark.parametrize(("filename", "content", "drop", "needle"), [
    ("fence.plan", FENCE, False, "no waypoint"),
    ("qgc.plan", QGC, False, "mission.items[2]"),
    ("ardu.waypoints", ARDU, False, "item 3"),
    ("broken.plan", QGC[:400], False, "not valid JSON"),
    ("x.plan", '{"fileType": "Mission"}', False, "fileType"),
    ("x.plan", '{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem", '
               '"complexItemType": "survey"}]}}', False, "survey"),
    ("x.waypoints", "QGC WPL 120\n", False, "only QGC WPL 110"),
    ("x.waypoints", "hello\n", False, "QGC WPL"),
    ("x.waypoints", ARDU.replace("-35.364652\t149.163501", "-95.0\t149.163501", 1), True,
     "out of range"),
    ("x.waypoints", ARDU.replace("149.165222\t20.000000", "149.165222\tnan", 1), True,
     "finite"),
    ("x.waypoints", ARDU.replace("\t1\n", "\n", 2), True, "12 columns"),
    ("x.waypoints", ARDU.replace("20.000000\t1", "110.000000\t1", 1), True, "fence ceiling"),
    ("x.waypoints", ARDU.replace("20.000000\t1", "500.000000\t1", 1), True, "less than or"),
    ("x.waypoints", ARDU.replace("\n2\t0\t3\t16", "\n7\t0\t3\t16", 1), True, "out of order"),
])
def test_malformed_files_are_422_and_nothing_is_written(client: TestClient, filename: str,
                                                        content: str, drop: bool,
                                                        needle: str) -> None:
    r = client.post("/api/v1/missions/import", json={"filename": filename, "content": content,
                                                     "drop_unsupported": drop})
    assert r.status_code == 422, r.text
    assert needle in r.json()["message"], r.json()
    assert client.get("/api/v1/missions").json() == []


def test_import_real_files(client: TestClient) -> None:
    r = client.post("/api/v1/missions/import", json={
        "filename": "copter_mission.waypoints", "content": ARDU, "drop_unsupported": True})
    assert r.status_code == 201, r.text
    assert r.json()["body"]["altitude_m"] == 20
    r = client.post("/api/v1/files/parse", json={"filename": "fence.plan", "content": FENCE})
    assert r.status_code == 200 and len(r.json()["obstacles"]) == 1
    audit = client.get("/api/v1/audit").json()
    assert audit[0]["action"] == "mission.import"
