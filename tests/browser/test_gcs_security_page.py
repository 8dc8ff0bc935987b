"""The page under its Content-Security-Policy in real headless Chromium: first log-in, password
change, the telemetry WebSocket opens with the token as a subprotocol (never in its URL),
log-out closes the session; the browser reports no CSP violation on the way."""

from __future__ import annotations

import pytest
from conftest import free_port_udp
from page_steps import first_log_in

pytestmark = pytest.mark.browser

RECORD_VIOLATIONS = """
  window.__csp = [];
  document.addEventListener('securitypolicyviolation',
    (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI}`));
"""


def test_page_works_under_its_csp_and_keeps_the_token_out_of_urls(browser, gcs_factory):  # noqa: ANN001
    url = gcs_factory([f"udpin:127.0.0.1:{free_port_udp()}"])
    page = browser.new_page()
    page.add_init_script(RECORD_VIOLATIONS)
    sockets: list[str] = []
    page.on("websocket", lambda ws: sockets.append(ws.url))
    response = page.goto(url + "/")
    assert "script-src 'self'" in response.headers["content-security-policy"]
    first_log_in(page, "page-pass-123")
    page.wait_for_selector("#link-status:has-text('telemetry live')", timeout=20_000)
    box = page.locator("#map").bounding_box()  # the editor: one waypoint
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_selector("#wp-body tr[data-i]", timeout=10_000)
    token = page.evaluate("sessionStorage.getItem('ecoswarm.token')")
    assert token and sockets and all(token not in u and "token" not in u for u in sockets)
    page.click("#logout")
    page.wait_for_selector("#login", state="visible")
    assert page.evaluate("window.__csp") == []
    page.close()
