"""The vehicle card's signing cell in headless Chromium: a vehicle keyed from the store the
GCS was started with shows "signed" and its key's fingerprint (never the key). Keyed-only: a
spoofer process on sysid 9 next to the keyed vehicle shows as "unknown sysid 9 rejected" with
the count the API gives, never as a vehicle card, and the keyed vehicle's card stays live."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from conftest import REPO, free_port_udp
from page_steps import first_log_in

from ecoswarm_common.keys import KeyStore

pytestmark = pytest.mark.browser


def test_hud_shows_the_vehicle_is_signed(browser, sitl_factory, gcs_factory,  # noqa: ANN001
                                          tmp_path: Path) -> None:
    store = KeyStore(tmp_path / "keys")
    fp = store.generate(1)
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--signing-keys", str(store.root)])
    url = gcs_factory([sitl[0].pymavlink_url, f"--signing-keys={store.root}"])
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(url + "/")
    first_log_in(page)
    page.wait_for_selector(".vcard", timeout=20_000)
    page.wait_for_function(
        f"() => document.querySelector('.vcard [data-k=sig]')?.textContent.includes('{fp}')",
        timeout=20_000)
    text = page.locator(".vcard [data-k=sig]").inner_text()
    assert text.startswith("signed") and store.load(1).hex() not in page.content()
    page.close()


def test_keyed_only_page_shows_the_rejected_sysid_not_a_vehicle(  # noqa: ANN001
        browser, sitl_factory, gcs_factory, tmp_path: Path) -> None:
    store = KeyStore(tmp_path / "keys")
    fp = store.generate(1)
    udp = free_port_udp()
    sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0},
                 extra_args=["--signing-keys", str(store.root), "--udp-out", f"127.0.0.1:{udp}"])
    url = gcs_factory([f"udpin:127.0.0.1:{udp}", f"--signing-keys={store.root}",
                       "--keyed-only"])
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(url + "/")
    first_log_in(page)
    page.wait_for_function(
        f"() => document.querySelector('.vcard [data-k=sig]')?.textContent.includes('{fp}')",
        timeout=20_000)
    out = subprocess.run([sys.executable, "-m", "ecoswarm.reliability.spoofer", "--to",
                          f"127.0.0.1:{udp}", "--sysid", "9", "--rounds", "30"],
                         capture_output=True, text=True, cwd=REPO, timeout=120, check=True)
    total = sum(json.loads(out.stdout).values())
    line = page.locator('.rejected-sysid[data-sysid="9"]')
    line.wait_for(timeout=20_000)
    page.wait_for_function(
        "() => document.querySelector('.rejected-sysid[data-sysid=\"9\"] [data-k=count]')"
        f"?.textContent.startsWith('{total} frames')", timeout=20_000)
    text = line.inner_text()
    assert re.match(rf"unknown sysid 9 rejected {total} frames \(\d+ unsigned, \d+ signed with",
                    text), text
    assert page.locator(".vcard").count() == 1
    assert page.locator('.vcard[data-sysid="9"]').count() == 0
    token = page.evaluate("() => sessionStorage.getItem('ecoswarm.token')")
    view = httpx.get(f"{url}/api/v1/signing", headers={"Authorization": f"Bearer {token}"}
                     ).json()
    assert view["unknown"] == [{"sysid": 9, "rejected": json.loads(out.stdout), "total": total}]
    page.wait_for_function(  # vehicle 1's card keeps its live telemetry
        "() => !document.querySelector('.vcard[data-sysid=\"1\"]').classList.contains('stale')"
        " && document.querySelector('.vcard[data-sysid=\"1\"] [data-k=gps]')"
        ".textContent.startsWith('3D')", timeout=20_000)
    assert "foreign frames rejected" not in page.locator('.vcard [data-k=sig]').inner_text()
    page.close()
