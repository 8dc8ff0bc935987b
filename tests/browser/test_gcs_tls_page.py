"""The page over https in headless Chromium: `ecoswarm gcs --tls-self-signed` serves the
certificate whose SHA-256 fingerprint it printed (checked with Python's ssl, as a client pinning
it would), the browser trusts it by `ignore_https_errors` only after that check, logs in, and
the telemetry WebSocket runs on wss: and delivers the vehicle's telemetry; responses carry HSTS.
Without web/node_modules the page shows the banner naming the fix."""

from __future__ import annotations

import hashlib
import re
import shutil
import ssl
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from conftest import REPO, free_port_udp, start_gcs, stop_process
from page_steps import first_log_in

pytestmark = pytest.mark.browser


def served_fingerprint(url: str) -> str:
    """SHA-256 of the certificate the server presents (no verification: it is self-signed)."""
    parts = urlsplit(url)
    pem = ssl.get_server_certificate((parts.hostname, parts.port), timeout=10)
    digest = hashlib.sha256(ssl.PEM_cert_to_DER_cert(pem)).hexdigest().upper()
    return ":".join(digest[i:i + 2] for i in range(0, 64, 2))


def printed_fingerprint(log: Path) -> str:
    m = re.search(r"TLS SHA-256 fingerprint: ((?:[0-9A-F]{2}:){31}[0-9A-F]{2})", log.read_text())
    assert m, log.read_text()[-2000:]
    return m.group(1)


def test_page_over_https_logs_in_and_streams_telemetry_over_wss(
        browser, sitl_factory, tmp_path: Path) -> None:  # noqa: ANN001
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0})
    proc, url = start_gcs([sitl[0].pymavlink_url, "--tls-self-signed"], tmp_path)
    try:
        assert url.startswith("https://")
        pinned = printed_fingerprint(tmp_path / "gcs.log")
        assert served_fingerprint(url) == pinned  # the check that makes ignoring errors safe
        trust = ssl.create_default_context(cafile=tmp_path / "tls" / "cert.pem")
        health = httpx.get(url + "/api/v1/health", verify=trust)
        assert health.json()["tls"]["fingerprint_sha256"] == pinned  # verified with the cert
        context = browser.new_context(ignore_https_errors=True,
                                      viewport={"width": 1400, "height": 900})
        page = context.new_page()
        sockets: list[str] = []
        frames: list[str] = []

        def on_socket(ws) -> None:  # noqa: ANN001
            sockets.append(ws.url)
            ws.on("framereceived", lambda payload: frames.append(
                payload if isinstance(payload, str) else payload.decode()))

        page.on("websocket", on_socket)
        response = page.goto(url + "/")
        assert response.ok and response.headers["strict-transport-security"].startswith(
            "max-age=")
        assert page.evaluate("() => location.protocol") == "https:"
        first_log_in(page, "tls-pass-123")
        page.wait_for_selector("#link-status:has-text('telemetry live')", timeout=20_000)
        page.wait_for_selector(".vcard", timeout=20_000)  # a vehicle card from the WebSocket
        for _ in range(100):  # Playwright hands the frame events over while the page waits
            if any('"type":"vehicle"' in f and '"sysid":1' in f for f in frames):
                break
            page.wait_for_timeout(100)
        assert any('"type":"vehicle"' in f and '"sysid":1' in f for f in frames), frames[:3]
        assert sockets and all(u.startswith("wss://127.0.0.1:") for u in sockets), sockets
        context.close()
    finally:
        stop_process(proc)


def test_page_without_node_modules_shows_what_is_missing(browser, tmp_path: Path) -> None:  # noqa: ANN001
    web = tmp_path / "web"
    shutil.copytree(REPO / "web", web, ignore=shutil.ignore_patterns("node_modules"))
    proc, url = start_gcs([f"udpin:127.0.0.1:{free_port_udp()}"], tmp_path,
                          env={"ECOSWARM_GCS_WEB_DIR": str(web)})
    try:
        log = (tmp_path / "gcs.log").read_text()
        assert f"{web / 'node_modules'} is missing" in log and "tools/setup_browser.sh" in log
        page = browser.new_page()
        page.goto(url + "/")
        banner = page.locator("#setup-banner")
        banner.wait_for(state="visible", timeout=10_000)
        text = banner.inner_text()
        assert "The page cannot run" in text and "bash tools/setup_browser.sh" in text
        box = banner.bounding_box()
        assert box and box["y"] == 0 and box["height"] > 10  # on top, not under the log-in
        assert page.evaluate("() => document.elementFromPoint(20, 10)?.closest"
                             "('#setup-banner') !== null")
        page.close()
    finally:
        stop_process(proc)
