"""Editing and refusals in real headless Chromium, two SITL vehicles at once: both HUDs and
markers, obstacles (rectangle, circle) and a sensor with its radio range drawn on the map, a
route per vehicle previewed together, a geofence imported from a real QGC file, every refusal
shown to the operator (altitude above the fence, a file item that cannot be flown, a viewer
pressing Arm), the vehicle the editor's clicks belong to (the lowest sysid, then the one the
operator last chose, remembered across a reload; each route labelled with its vehicle), and the
energy planner's typed refusals (a time budget below the minimum, a corridor out of bounds), and
the clearance semantics saved and loaded with the mission."""

from __future__ import annotations

import httpx
import pytest
from shared_data import MISSIONS_DIR

pytestmark = pytest.mark.browser
MISSIONS = MISSIONS_DIR


@pytest.fixture
def two_vehicles(sitl_factory, gcs_factory):  # noqa: ANN001, ANN201
    sitl = sitl_factory(instances=2, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    url = gcs_factory([sitl[0].pymavlink_url, sitl[1].pymavlink_url])
    c = httpx.Client(base_url=url + "/api/v1")
    h = {"Authorization": "Bearer " + c.post("/auth/login", json={
        "username": "admin", "password": "admin"}).json()["access_token"]}
    c.post("/auth/password", headers=h, json={"old_password": "admin",
                                              "new_password": "operator-pass-1"})
    c.post("/users", headers=h, json={"username": "watcher", "password": "viewer-pass",
                                      "role": "viewer"})
    return url


def login(page, user: str, password: str) -> None:  # noqa: ANN001
    page.fill("#login-user", user)
    page.fill("#login-pass", password)
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#login", state="hidden")


def error_toast(page, needle: str) -> str:  # noqa: ANN001
    loc = page.locator(f".toast.error:has-text('{needle}')").first
    loc.wait_for(timeout=15_000)
    return loc.inner_text()


def test_two_vehicles_editing_and_refusals(browser, two_vehicles, artifacts) -> None:  # noqa: ANN001
    page = browser.new_page(viewport={"width": 1600, "height": 960})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(two_vehicles + "/")
    login(page, "admin", "operator-pass-1")
    page.wait_for_function("() => document.querySelectorAll('.vcard').length === 2",
                           timeout=20_000)
    page.wait_for_function("() => document.querySelectorAll('.veh-icon').length === 2",
                           timeout=20_000)
    # nothing chosen yet: the editor is the lowest sysid's, whichever vehicle was heard first
    page.wait_for_function("() => document.querySelector('#m-vehicle').value === '1'"
                           " && !!document.querySelector('.vcard.selected[data-sysid=\"1\"]')",
                           timeout=10_000)
    assert page.locator("#wp-owner").inner_text() == "vehicle 1"

    box = page.locator("#map").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.click("[data-tool=rect]")
    page.mouse.click(cx + 150, cy - 150)
    page.mouse.click(cx + 230, cy - 90)
    page.click("[data-tool=circle]")
    page.mouse.click(cx - 200, cy + 120)
    page.mouse.click(cx - 160, cy + 120)
    page.fill("#sensor-range", "45")
    page.click("[data-tool=sensor]")
    page.mouse.click(cx - 60, cy - 140)
    page.click("[data-tool=waypoint]")
    page.mouse.click(cx + 60, cy - 40)
    page.mouse.click(cx + 90, cy + 60)
    assert page.locator("#feature-list li").count() == 3
    assert page.locator("path.obstacle").count() == 2
    assert page.locator("path.sensor-range").count() == 1

    # drag waypoint 2 on the map: the list follows
    lat_before = page.locator("#wp-body tr[data-i='1'] input[data-f=lat]").input_value()
    wp = page.locator(".wp-icon[data-wp='1']").bounding_box()
    page.mouse.move(wp["x"] + 11, wp["y"] + 11)
    page.mouse.down()
    page.mouse.move(wp["x"] + 11, wp["y"] + 61, steps=5)
    page.mouse.up()
    assert page.locator("#wp-body tr[data-i='1'] input[data-f=lat]").input_value() != lat_before

    # an altitude above the 100 m fence ceiling (below the schema's 120 m): refused, field named
    alt = page.locator("#wp-body tr[data-i='0'] input[data-f=alt_m]")
    alt.fill("110")
    alt.dispatch_event("change")
    page.click("#btn-preview")
    text = error_toast(page, "fence ceiling")
    assert "vehicles[0].waypoints[0].alt_m" in text

    alt.fill("10")
    alt.dispatch_event("change")

    # a route for the second vehicle: select its card, click, preview both
    page.locator(".vcard").nth(1).locator(".vcard-head").click()
    assert page.locator("#m-vehicle").input_value() == "2"
    assert page.locator("#wp-body tr[data-i]").count() == 0
    page.mouse.click(cx - 60, cy + 40)
    page.mouse.click(cx - 100, cy - 40)
    # whose route is whose: a label in the vehicle's colour on each route, the list's owner
    assert page.locator("#wp-owner").inner_text() == "vehicle 2"
    assert page.locator(".route-label.current[data-route='2']").count() == 1
    assert page.locator(".route-label[data-route='1']").count() == 1
    assert page.locator(".wp-icon[data-owner='2']").count() == 2
    # both SITL instances share one home: plan from the first waypoints, not from the vehicles
    page.uncheck("#m-from-vehicle")
    # the editor's test: a fast planner (minenergy takes 20-30 s for two vehicles on 2 busy
    # cores today; it is previewed in test_gcs_flight)
    page.select_option("#m-planner", "minacc")
    page.fill("#m-corridor", "")  # the contract's default for polynomials: no corridor
    page.locator(".toast").evaluate_all("els => els.forEach((e) => e.remove())")
    page.click("#btn-preview")
    try:
        page.wait_for_function(  # the GCS gives up planning after 30 s: then an error toast
            "() => !!document.querySelector('#plan-stats:not([hidden]) [data-stat=totals]')"
            " || !!document.querySelector('.toast.error')", timeout=45_000)
        errs = page.locator(".toast.error").all_inner_texts()
        assert not errs, errs
        assert "2 vehicles" in page.locator("#plan-stats").inner_text()
    finally:
        page.screenshot(path=str(artifacts / "gcs_two_vehicles_preview.png"))
    page.screenshot(path=str(artifacts / "gcs_two_vehicles_preview.png"))

    # a real QGC geofence file: its exclusion polygon becomes an obstacle
    page.set_input_files("#file-input", str(MISSIONS / "qgc_geofence_inclusion_exclusion.plan"))
    page.locator(".toast.info:has-text('1 obstacles')").wait_for(timeout=10_000)
    assert page.locator("path.obstacle").count() == 3
    # ArduPilot's autotest mission: CONDITION_YAW cannot be flown, said so
    ardu = MISSIONS / "ardupilot_autotest_copter_mission.waypoints"
    page.set_input_files("#file-input", str(ardu))
    assert "CONDITION_YAW" in error_toast(page, "item 3")
    page.screenshot(path=str(artifacts / "gcs_editor_errors.png"))

    # the operator chose vehicle 2: after a reload the editor is vehicle 2's again
    page.reload()
    page.wait_for_function("() => document.querySelectorAll('.vcard').length === 2",
                           timeout=20_000)
    page.wait_for_function("() => document.querySelector('#m-vehicle').value === '2'"
                           " && !!document.querySelector('.vcard.selected[data-sysid=\"2\"]')",
                           timeout=10_000)
    page.wait_for_timeout(3500)  # past the wait for a remembered vehicle: still 2
    assert page.locator("#m-vehicle").input_value() == "2"
    assert page.locator("#wp-owner").inner_text() == "vehicle 2"

    # the energy planner's refusals name their cause: a time budget below the minimum time
    assert page.locator("#m-planner").input_value() == "minenergy"
    page.mouse.click(cx - 60, cy + 40)
    page.mouse.click(cx + 100, cy - 40)
    page.fill("#m-budget", "1")
    page.click("#btn-preview")
    text = error_toast(page, "Preview failed")
    assert "time_budget_s" in text and "below the minimum" in text, text
    page.screenshot(path=str(artifacts / "gcs_time_budget_error.png"))
    page.fill("#m-budget", "")
    page.fill("#m-corridor", "-1")  # the schema's bound: a 422 naming corridor_m
    page.click("#btn-preview")
    page.wait_for_selector(".toast.error:has-text('corridor_m')", timeout=15_000)
    page.fill("#m-corridor", "2")

    # the clearance semantics (next to the safety distance) is saved and loaded with the mission
    assert page.locator("#m-clearance").input_value() == "continuous"  # the contract's default
    page.select_option("#m-clearance", "samples")
    page.fill("#m-name", "clearance-at-samples")
    page.click("#btn-save")
    page.locator(".toast.info:has-text('Mission saved')").wait_for(timeout=15_000)
    page.click("#btn-clear")
    page.select_option("#m-clearance", "continuous")
    saved = page.locator("#mission-list li", has_text="clearance-at-samples")
    saved.locator("[data-load]").click()
    assert page.locator("#m-clearance").input_value() == "samples"
    assert page.locator("#m-name").input_value() == "clearance-at-samples"

    # a viewer sees everything and cannot command
    page.click("#logout")
    page.wait_for_selector("#login:not([hidden])")
    login(page, "watcher", "viewer-pass")
    page.wait_for_function("() => document.querySelectorAll('.vcard').length === 2",
                           timeout=20_000)
    page.locator(".vcard").nth(1).locator("button[data-cmd=arm]").click()
    assert "viewer" in error_toast(page, "Arm failed")
    page.screenshot(path=str(artifacts / "gcs_viewer.png"))
    assert not errors, errors
