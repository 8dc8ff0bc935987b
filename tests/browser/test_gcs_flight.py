"""The operator's path in real headless Chromium against a SITL vehicle: log in (first-run
password change), click four waypoints, preview the path, fly it, watch the marker move and the
HUD update, return home, find the flight's .tlog and replay it on the map.

The preview is the default planner's, minenergy: per vehicle planned energy (whole flight),
duration, cruise speed and the AUTO estimate side by side, and its speed/power profile plot; while
the mission flies the saved-missions list follows its state and the plots say they show the
flying vehicle; after the flight the measured energy stands next to the planned one.

Flown twice: through the companion (SITL → companion → GCS, the companion streams the planned
trajectory in GUIDED; "Return home" is the companion's return-home), and without a companion
as a plain MAVLink AUTO mission (the vehicle card's RTH button). Screenshots in artifacts/."""

from __future__ import annotations

import re
import time

import pytest
from page_steps import first_log_in

pytestmark = pytest.mark.browser

OFFSETS = [(-120, -80), (120, -90), (130, 80), (-110, 90)]


def hud(page, key: str) -> float:
    text = page.locator(f'.vcard [data-k="{key}"]').first.inner_text()
    m = re.search(r"-?\d+(\.\d+)?", text)
    return float(m.group()) if m else float("nan")


def preview_stats(page, sysid: int) -> dict[str, float]:  # noqa: ANN001
    """The preview's figures of one vehicle (NaN where the page shows "–")."""
    out = {}
    for key in ("length", "energy", "duration", "cruise", "auto-energy", "auto-duration"):
        text = page.locator(f'[data-stat="{key}-{sysid}"]').inner_text()
        out[key] = float("nan") if text.strip() == "–" else float(text.split()[0])
    return out


def marker_xy(page) -> tuple[float, float]:
    box = page.locator(".veh-icon").first.bounding_box()
    return box["x"], box["y"]


@pytest.fixture(params=["companion", "mavlink"])
def setup(request):  # noqa: ANN001, ANN201
    name = "gcs_with_companion" if request.param == "companion" else "gcs_with_sitl"
    return request.param, request.getfixturevalue(name)


def test_login_plan_fly_return_home(browser, setup, artifacts) -> None:  # noqa: ANN001
    via, env = setup
    page = browser.new_page(viewport={"width": 1600, "height": 960})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(env["url"] + "/")

    first_log_in(page)
    page.wait_for_selector(".vcard", timeout=20_000)
    page.wait_for_function(
        "() => document.querySelector('.vcard [data-k=gps]')?.textContent.includes('3D')",
        timeout=20_000)
    page.wait_for_selector(".veh-icon")
    assert page.locator("#map").get_attribute("data-base") == "grid"  # no internet here

    box = page.locator("#map").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    for dx, dy in OFFSETS:
        page.mouse.click(cx + dx, cy + dy)
    assert page.locator("#wp-body tr[data-i]").count() == 4
    assert page.locator(".wp-icon").count() == 4

    assert page.locator("#m-planner").input_value() == "minenergy"  # the default planner
    page.fill("#m-vmax", "10")  # minenergy solves 3 m/s legs in ~10 s here, 10 m/s in ~3 s
    page.fill("#m-amax", "3")
    page.click("#btn-preview")
    page.wait_for_function(  # the plan, or the GCS's refusal (it stops planning after 30 s)
        "() => !!document.querySelector('#plan-stats:not([hidden]) [data-vplan=\"1\"]')"
        " || !!document.querySelector('.toast.error')", timeout=60_000)
    refused = page.locator(".toast.error").all_inner_texts()
    if refused:
        page.screenshot(path=str(artifacts / f"gcs_{via}_preview_refused.png"))
    assert not refused, refused
    assert page.locator("path.plan-path").count() > 10
    stats = preview_stats(page, 1)
    assert 150 < stats["length"] < 1500 and stats["energy"] > 0, stats
    assert stats["duration"] > 0 and 0 < stats["cruise"] <= 10.0 + 1e-6, stats
    page.wait_for_function(  # the profile plot: a uPlot canvas with the path's points
        "() => Number(document.querySelector('[data-profile=\"1\"]')?.dataset.points) > 10"
        " && !!document.querySelector('[data-profile=\"1\"] canvas')")
    page.locator("#plan-stats").screenshot(path=str(artifacts / f"gcs_{via}_preview_panel.png"))
    page.screenshot(path=str(artifacts / f"gcs_{via}_preview.png"))

    page.click("#btn-fly")
    page.wait_for_selector(".toast.info:has-text('Mission started')", timeout=30_000)
    started = page.locator(".toast.info:has-text('Mission started')").inner_text()
    assert ("MAVLink" in started) == (via == "mavlink"), started
    page.wait_for_function(
        "() => parseFloat(document.querySelector('.vcard [data-k=alt]').textContent) > 6",
        timeout=60_000)
    x0, y0 = marker_xy(page)
    deadline, moved, fastest = time.monotonic() + 25, 0.0, 0.0
    while time.monotonic() < deadline and (moved < 20 or fastest < 0.5):
        time.sleep(0.5)
        x1, y1 = marker_xy(page)
        moved = abs(x1 - x0) + abs(y1 - y0)
        fastest = max(fastest, hud(page, "gs"))
    if moved < 20:
        page.screenshot(path=str(artifacts / f"gcs_{via}_stuck.png"))
    assert moved >= 20, (f"the vehicle marker moved only {moved} px; progress: "
                         + page.locator("#mission-progress").inner_text())
    assert fastest >= 0.5, "the HUD ground speed never rose"
    mode = page.locator(".vcard [data-k=mode]").inner_text()
    assert mode == ("AUTO" if via == "mavlink" else "GUIDED")
    assert page.locator(".vcard [data-k=armed]").inner_text() == "ARMED"
    page.wait_for_function(
        "() => (document.querySelector('[data-k=run-state]')?.textContent || '') === 'running'")
    # the saved-missions list follows the flight (no longer "draft"), the plots name the vehicle
    page.wait_for_function(
        "() => (document.querySelector('#mission-list [data-mstate]')?.textContent || '')"
        " === 'running'", timeout=10_000)
    assert "vehicle 1" in page.locator("#plot-alt .u-title").inner_text()
    time.sleep(4)
    page.screenshot(path=str(artifacts / f"gcs_{via}_flight.png"))

    page.click("#btn-home" if via == "companion" else ".vcard button[data-mode=RTL]")
    page.wait_for_function(
        "() => document.querySelector('.vcard [data-k=mode]').textContent === 'RTL'",
        timeout=10_000)
    page.wait_for_function(
        "() => document.querySelector('.vcard [data-k=armed]').textContent === 'DISARMED'",
        timeout=120_000)
    assert hud(page, "alt") < 1.5
    # the flight's measured energy (battery, from arming) next to the planned figure
    page.wait_for_function(
        "() => /Wh/.test(document.querySelector('[data-stat=\"measured-energy-1\"]')"
        "?.textContent || '')", timeout=30_000)
    measured = float(page.locator('[data-stat="measured-energy-1"]').inner_text().split()[0])
    assert measured > 0
    assert page.locator("#mission-list [data-mstate]").first.inner_text() != "draft"
    page.locator("#plan-stats").screenshot(path=str(artifacts / f"gcs_{via}_measured.png"))
    page.wait_for_selector("#flight-list [data-tlog]", timeout=15_000)
    page.click("#flight-list [data-replay]")
    page.wait_for_selector("path[stroke-dasharray='6 5']", timeout=10_000)
    time.sleep(1)
    page.screenshot(path=str(artifacts / f"gcs_{via}_home.png"))

    if via == "mavlink":  # the vehicle goes silent: the operator is told
        env["sitl"].stop()
        page.wait_for_selector(".toast.error:has-text('link lost')", timeout=10_000)
        assert page.locator(".vcard [data-k=mode]").inner_text() == "LINK LOST"
    assert not errors, errors
