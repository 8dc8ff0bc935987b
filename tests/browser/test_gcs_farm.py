"""The farm's collection on the page, in real headless Chromium: a SITL process flies a farm
(`ecoswarm sitl --farm`), its vehicle sits on the ground in range of one sensor and collects
it; the operator loads a mission whose sensors are the farm's, and sees each range circle
labelled with its collected/data volume and the collection's progress bar."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

from ecoswarm_common.farm import Farm, Sensor, farm_to_mapping
from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.testing import THESIS_HOME

pytestmark = pytest.mark.browser


def test_sensor_progress_on_the_map(browser, sitl_factory, gcs_factory, tmp_path: Path,
                                    artifacts) -> None:  # noqa: ANN001
    to_geo = NedToGeodetic(THESIS_HOME)
    near, far = to_geo((0.0, 10.0, 0.0)), to_geo((120.0, -60.0, 0.0))
    farm = Farm("page", (Sensor("near", near.latitude_deg, near.longitude_deg, 30.0, 300.0, 20.0),
                         Sensor("far", far.latitude_deg, far.longitude_deg, 30.0, 200.0, 20.0)))
    path = tmp_path / "farm.json"
    path.write_text(json.dumps(farm_to_mapping(farm)))
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(path)])
    url = gcs_factory([sitl[0].pymavlink_url])
    c = httpx.Client(base_url=url + "/api/v1")
    h = {"Authorization": "Bearer " + c.post("/auth/login", json={
        "username": "admin", "password": "admin"}).json()["access_token"]}
    c.post("/auth/password", headers=h, json={"old_password": "admin",
                                              "new_password": "operator-pass-1"})
    lat, lon = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg
    r = c.post("/missions", headers=h, json={
        "name": "farm", "planner": "minsnap", "altitude_m": 10, "finish": "rtl",
        "vehicles": [{"sysid": 1, "waypoints": [{"lat": lat + 0.0003, "lon": lon, "alt_m": 10},
                                                {"lat": lat, "lon": lon + 0.0004, "alt_m": 10}]}],
        "sensors": [{"name": s.name, "lat": s.lat_deg, "lon": s.lon_deg, "range_m": s.range_m}
                    for s in farm.sensors]})
    assert r.status_code in (200, 201), r.text

    page = browser.new_page(viewport={"width": 1600, "height": 960})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url + "/")
    page.fill("#login-user", "admin")
    page.fill("#login-pass", "operator-pass-1")
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#login", state="hidden")
    page.locator("#mission-list [data-load]").first.click(timeout=20_000)
    page.wait_for_function("() => document.querySelectorAll('path.sensor-range').length === 2",
                           timeout=10_000)
    # the near sensor's 300 kB take 15 s of simulated time (3 s at 5x) once heard
    page.wait_for_function(
        "() => [...document.querySelectorAll('.sensor-progress')].map((e) => e.textContent)"
        ".join('|') === '300/300 kB|0/200 kB'", timeout=30_000)
    assert page.locator("path.sensor-collected").count() == 2
    page.wait_for_function("() => !document.querySelector('#farm-progress').hidden",
                           timeout=5_000)
    text = page.locator("#farm-text").inner_text()
    assert text == "1/2 sensors · 300 kB of 500 kB (60 %)", text
    assert page.locator("#farm-bar").get_attribute("style") == "width: 60%;"
    page.screenshot(path=str(artifacts / "gcs_farm_progress.png"))
    assert not errors, errors
