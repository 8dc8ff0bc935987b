"""Collect missions in the one mission contract (issue 13 items 3-4): the schema's typed errors,
the plan through the collection planner, the GCS preview's 422s naming the sensor and the
cause, the in-flight replan that hands a vehicle's sensors to the others, and the watch's
fold of the vehicles' real sensor reports."""

from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from companion.collect_watch import CollectWatch
from companion.mission.collect import plan_collect, replan_collection
from companion.mission.schema import MissionIn
from companion.planner import mission_frame
from ecoswarm_common.sensor_report import SensorReports, report_name
from gcs.app import create_app as gcs_app
from gcs.core.config import Settings

pytestmark = pytest.mark.unit
LAT, LON = 44.418163, 26.086555
M_DEG = 1.0 / 111_320.0  # ~1 m of latitude


def _at(north_m: float, east_m: float) -> dict:
    return {"lat": LAT + north_m * M_DEG, "lon": LON + east_m * M_DEG / 0.7135}


def _farm(n: int = 30, seed: int = 4) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [{"name": f"S{i + 1}", **_at(*rng.uniform([15, -50], [110, 70])), "range_m": 25.0,
             "data_kb": 60.0, "link_rate_kb_s": 20.0} for i in range(n)]


COLLECT = {"name": "field", "kind": "collect", "limits": {"v_max_m_s": 8, "a_max_m_s2": 3},
           "altitude_m": 8, "separation_m": 3, "safety_distance_m": 1, "finish": "land",
           "reserve_pct": 20, "auto_estimate": False,
           "vehicles": [{"sysid": s, "battery_wh": 11.1, "waypoints": [_at(0, 6 * (s - 1))]}
                        for s in (1, 2, 3)],
           "sensors": _farm()}


def _plan(body: dict = COLLECT):
    spec = MissionIn.model_validate(body).to_spec()
    frame = mission_frame(spec)
    return spec, plan_collect(spec, frame, {}, {})


def test_a_waypoint_mission_is_unchanged_and_still_needs_its_waypoints() -> None:
    wp = {"vehicles": [{"sysid": 1, "waypoints": [_at(0, 0)]}]}
    m = MissionIn.model_validate(wp)
    assert m.kind == "waypoints" and m.to_spec().sensors == ()
    with pytest.raises(ValidationError, match=r"a waypoint mission needs") as err:
        MissionIn.model_validate({"vehicles": [{"sysid": 1}]})
    assert err.value.errors()[0]["loc"] == ("vehicles", 0, "waypoints")


@pytest.mark.parametrize(("change", "match"), [
    (lambda b: b["sensors"][3].update(range_m=0), r"sensor 'S4': range_m 0 must be > 0"),
    (lambda b: b["sensors"][5].pop("data_kb"), r"sensor 'S6' field 'data_kb'"),
    (lambda b: b["sensors"][7].update(name="S1"), r"sensor 'S1': name used twice"),
    (lambda b: b.update(sensors=[]), r"a collect mission needs ≥ 1 sensor"),
])
def test_bad_collect_input_is_refused_naming_the_sensor(change, match: str) -> None:
    body = copy.deepcopy(COLLECT)
    change(body)
    with pytest.raises(ValidationError, match=match):
        MissionIn.model_validate(body)


def test_thirty_sensors_three_vehicles_every_sensor_once_home_to_home() -> None:
    spec, plan = _plan()
    visits = plan.info["visits"]
    assert sorted(v.sensor_index for vs in visits.values() for v in vs) == list(range(30))
    layers = []
    for vp in plan.vehicles:
        home = plan.info["homes"][vp.sysid]
        start, end = vp.waypoints_m[0], vp.waypoints_m[-1]
        assert np.allclose(start[:2], home) and np.allclose(end[:2], home)
        layers.append(start[2])
        assert vp.energy_wh <= 11.1 * 0.8  # the reserve kept, as planned
    assert len(set(layers)) == len(layers)  # one altitude layer each
    assert plan.min_separation_m is not None and plan.min_separation_m >= 3.0


def test_a_vehicle_leaving_hands_its_sensors_to_the_others() -> None:
    _, plan = _plan()
    gone = max(plan.vehicles, key=lambda v: len(plan.info["visits"][v.sysid])).sysid
    t = 15.0  # trajectory s: some sensors done, the rest still to collect
    here = {v.sysid: np.asarray(v.reference.sample(t).position_m) for v in plan.vehicles
            if v.sysid != gone}
    remaining = {v.sensor_index: 0.0 if v.leave_s < t else 60.0
                 for vs in plan.info["visits"].values() for v in vs}
    left = {i for i, kb in remaining.items() if kb > 0}
    new = replan_collection(plan, here, remaining, {s: 9.5 for s in here})
    assert {v.sysid for v in new.vehicles} == set(here)
    got = {v.sensor_index for vs in new.info["visits"].values() for v in vs}
    assert got == left  # every incomplete sensor, the one that left included, and no other
    for vp in new.vehicles:
        assert np.allclose(vp.waypoints_m[0], here[vp.sysid])  # from where it is
        assert np.allclose(vp.waypoints_m[-1][:2], plan.info["homes"][vp.sysid])  # home
        assert vp.waypoints_m[-1][2] == pytest.approx(here[vp.sysid][2])  # its own layer


def test_the_watch_folds_the_vehicles_reports_into_what_is_left() -> None:
    spec, _ = _plan()
    reports = {s: SensorReports() for s in (1, 2)}
    reports[1].fold(report_name("D", 0), 60.0)
    reports[1].fold(report_name("C", 0), 60.0)
    reports[2].fold(report_name("C", 1), 25.0)  # the shared total, told by another vehicle
    aps = {s: SimpleNamespace(sensors=r) for s, r in reports.items()}
    watch = CollectWatch(spec, aps)  # type: ignore[arg-type]
    left = watch.remaining_kb()
    assert left[0] == 0.0 and left[1] == pytest.approx(35.0) and left[2] == 60.0
    assert not watch.all_collected()


@pytest.fixture
def gcs(tmp_path: Path):
    with TestClient(gcs_app(Settings(state_dir=tmp_path / "gcs", links=[], tile_url=""))) as c:
        h = {"Authorization": "Bearer " + c.post("/api/v1/auth/login", json={
            "username": "admin", "password": "admin"}).json()["access_token"]}
        assert c.post("/api/v1/auth/password", headers=h, json={
            "old_password": "admin", "new_password": "collect-pass-1"}).status_code == 200
        c.headers.update(h)
        yield c


def test_the_gcs_previews_a_collect_mission_and_names_what_it_refuses(gcs: TestClient) -> None:
    r = gcs.post("/api/v1/plans?from_vehicle=false", json=COLLECT)
    assert r.status_code == 200, r.text
    p = r.json()
    assert sorted(x["index"] for v in p["vehicles"] for x in v["visits"]) == list(range(30))
    inside = copy.deepcopy(COLLECT)  # an obstacle over sensor S5
    inside["obstacles"] = [{"kind": "circle", "lat": inside["sensors"][4]["lat"],
                            "lon": inside["sensors"][4]["lon"], "radius_m": 4}]
    r = gcs.post("/api/v1/plans?from_vehicle=false", json=inside)
    assert r.status_code == 422 and "sensor 'S5'" in r.text and "obstacle" in r.text, r.text
    small = copy.deepcopy(COLLECT)  # batteries that cannot carry the field
    for v in small["vehicles"]:
        v["battery_wh"] = 1.5
    r = gcs.post("/api/v1/plans?from_vehicle=false", json=small)
    assert r.status_code == 422 and "batter" in r.text, r.text
    r = gcs.post("/api/v1/plans?from_vehicle=false", json={**COLLECT, "sensors": [
        {**COLLECT["sensors"][0], "range_m": -2}]})
    assert r.status_code == 422 and "sensor 'S1': range_m -2 must be > 0" in r.text, r.text
    r = gcs.post("/api/v1/missions", json=COLLECT)  # saved as the operator wrote it
    assert r.status_code == 201, r.text
    assert r.json()["body"]["kind"] == "collect" and len(r.json()["body"]["sensors"]) == 30


def test_a_collect_mission_has_no_waypoint_file_to_export(gcs: TestClient) -> None:
    body = copy.deepcopy(COLLECT)
    for v in body["vehicles"]:
        v["waypoints"] = []
    r = gcs.post("/api/v1/missions", json=body)
    assert r.status_code == 201, r.text
    r = gcs.get(f"/api/v1/missions/{r.json()['id']}/export?format=plan")
    assert r.status_code == 422 and "no waypoints to export" in r.text, r.text


def test_what_the_batteries_cannot_carry_is_left_out_and_named() -> None:
    _, plan = _plan()
    gone = plan.vehicles[0].sysid
    here = {v.sysid: np.asarray(v.reference.sample(2.0).position_m) for v in plan.vehicles
            if v.sysid != gone}
    remaining = {i: 60.0 for i in range(30)}  # nothing collected yet, one vehicle less
    new = replan_collection(plan, here, remaining, {s: 5.0 for s in here})
    left_out = set(new.info["uncollected"])
    got = {v.sensor for vs in new.info["visits"].values() for v in vs}
    assert left_out and got and not left_out & got
    assert left_out | got == {f"S{i + 1}" for i in range(30)}


def test_a_sensor_left_incomplete_after_its_pass_asks_for_one_replan() -> None:
    spec, plan = _plan()
    sysid, visits = next(iter(plan.info["visits"].items()))
    v = visits[0]
    reports = SensorReports()
    for j in range(30):  # every other sensor complete
        reports.fold(report_name("D", j), 60.0)
        reports.fold(report_name("C", j), 60.0)
    reports.fold(report_name("C", v.sensor_index), 45.0)  # 15 kB short
    watch = CollectWatch(spec, {sysid: SimpleNamespace(sensors=reports)})  # type: ignore[dict-item]
    assert v.done_s >= v.leave_s
    assert watch.incomplete(plan, v.done_s) is None  # still crossing its disk: not judged
    why = watch.incomplete(plan, v.done_s + 3.5)
    assert why == f"sensor {v.sensor!r}: 15.0 kB left after sysid {sysid}'s pass"
    assert watch.incomplete(plan, v.done_s + 3.5) is None  # once per sensor and plan


def test_the_watch_replans_in_a_process_of_its_own() -> None:
    spec, plan = _plan()
    watch = CollectWatch(spec, {})  # no reports: every sensor still holds all its data
    try:
        here = {v.sysid: np.asarray(v.reference.sample(1.0).position_m)
                for v in plan.vehicles}
        new = watch.replan(plan, here, {})
    finally:
        watch.shutdown()
    got = {v.sensor_index for vs in new.info["visits"].values() for v in vs}
    assert got | {spec.sensors.index(s) for s in spec.sensors
                  if s.name in new.info["uncollected"]} == set(range(30))
