"""The vehicle card's signing cell in headless Chromium: a vehicle keyed from the store the
GCS was started with shows "signed" and its key's fingerprint (never the key)."""

from __future__ import annotations

from pathlib import Path

import pytest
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
