"""A collect mission on the page, in real headless Chromium: the operator loads a saved collect
mission (two vehicles, eight sensors with data and link rates), sees its type, previews it, and
sees each vehicle's route and the sensors assigned to it drawn in the vehicle's own colour,
with the planned energy per vehicle beside them (issue 13 item 4)."""

from __future__ import annotations

import httpx
import pytest

from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.testing import THESIS_HOME

pytestmark = pytest.mark.browser
SENSORS = [(30.0, -20.0), (45.0, 10.0), (70.0, -35.0), (80.0, 25.0), (100.0, 0.0),
           (55.0, 50.0), (20.0, 40.0), (110.0, -50.0)]  # (north, east) m of home


def test_collect_mission_assignments_in_each_vehicles_colour(browser, gcs_factory,  # noqa: ANN001
                                                              artifacts) -> None:  # noqa: ANN001
    to_geo = NedToGeodetic(THESIS_HOME)

    def at(north: float, east: float) -> dict:
        g = to_geo((north, east, 0.0))
        return {"lat": g.latitude_deg, "lon": g.longitude_deg}

    url = gcs_factory([])
    c = httpx.Client(base_url=url + "/api/v1", timeout=30.0)
    h = {"Authorization": "Bearer " + c.post("/auth/login", json={
        "username": "admin", "password": "admin"}).json()["access_token"]}
    c.post("/auth/password", headers=h, json={"old_password": "admin",
                                              "new_password": "operator-pass-1"})
    body = {"name": "collect", "kind": "collect", "altitude_m": 8, "separation_m": 3,
            "finish": "land", "reserve_pct": 25, "limits": {"v_max_m_s": 8, "a_max_m_s2": 3},
            "auto_estimate": False,
            "vehicles": [{"sysid": s, "battery_wh": 6.0, "waypoints": [at(0.0, 6.0 * (s - 1))]}
                         for s in (1, 2)],
            "sensors": [{"name": f"S{i + 1}", **at(n, e), "range_m": 25.0, "data_kb": 80.0,
                         "link_rate_kb_s": 20.0} for i, (n, e) in enumerate(SENSORS)]}
    r = c.post("/missions", headers=h, json=body)
    assert r.status_code == 201, r.text

    page = browser.new_page(viewport={"width": 1600, "height": 960})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url + "/")
    page.fill("#login-user", "admin")
    page.fill("#login-pass", "operator-pass-1")
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#login", state="hidden")
    page.locator("#mission-list [data-load]").first.click(timeout=20_000)
    page.wait_for_function("() => document.querySelectorAll('path.sensor-range').length === 8",
                           timeout=10_000)
    assert page.locator("#m-kind").input_value() == "collect"
    assert page.locator("#m-reserve").input_value() == "25"
    page.uncheck("#m-from-vehicle")  # no telemetry here: the first waypoints are the homes
    page.click("#btn-preview")
    page.wait_for_function("() => document.querySelectorAll('path.collect-visit').length === 8",
                           timeout=60_000)
    # each vehicle's visits are drawn in its own colour, and they are two different colours
    colours = page.evaluate("""() => [1, 2].map((s) => [...document.querySelectorAll(
        `path.visit-${s}`)].map((e) => e.getAttribute('fill')))""")
    flown = [cs for cs in colours if cs]
    assert sum(len(cs) for cs in flown) == 8, colours
    assert all(len(set(cs)) == 1 for cs in flown), colours
    if len(flown) == 2:
        assert flown[0][0] != flown[1][0], colours
    assert page.locator("path.collect-route").count() == len(flown)
    # the planned energy per vehicle stands in the plan's figures
    for s in (1, 2):
        if colours[s - 1]:
            assert page.locator(f"[data-stat='energy-{s}']").inner_text().endswith("Wh")
    page.screenshot(path=str(artifacts / "gcs_collect_assignments.png"))
    assert not errors, errors
