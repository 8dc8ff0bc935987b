"""The page's packages (gcs/api/page.py): with web/node_modules the page and /vendor are
served as they are; without it the GCS warns at start-up naming the directory and the command,
the page carries a banner saying so (written by the server: the page's scripts cannot run) and
/vendor answers 503 with the same sentence."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from gcs.app import create_app
from gcs.core.config import REPO_ROOT, Settings

pytestmark = pytest.mark.unit


def web_copy(tmp_path: Path, with_modules: bool) -> Path:
    web = tmp_path / "web"
    shutil.copytree(REPO_ROOT / "web", web, ignore=shutil.ignore_patterns("node_modules"))
    if with_modules:
        (web / "node_modules" / "leaflet" / "dist").mkdir(parents=True)
        (web / "node_modules" / "leaflet" / "dist" / "leaflet.css").write_text("/* leaflet */")
    return web


def client(tmp_path: Path, web: Path) -> TestClient:
    return TestClient(create_app(Settings(state_dir=tmp_path / "state", links=[], tile_url="",
                                          web_dir=web)))


def test_without_node_modules_the_gcs_says_so_at_start_and_on_the_page(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    web = web_copy(tmp_path, with_modules=False)
    with caplog.at_level(logging.WARNING, logger="gcs"), client(tmp_path, web) as c:
        page = c.get("/")
        vendor = c.get("/vendor/leaflet/dist/leaflet-src.esm.js")
        main_js = c.get("/static/js/main.js")
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any(f"{web / 'node_modules'} is missing" in m and "bash tools/setup_browser.sh" in m
               for m in warned), warned
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    body = page.text
    assert body.index('<div id="setup-banner"') > body.index("<body")
    assert "node_modules is missing" in body and "bash tools/setup_browser.sh" in body
    assert '<script type="module" src="/static/js/main.js">' in body  # the rest unchanged
    assert page.headers["content-security-policy"]  # still under the page's headers
    assert vendor.status_code == 503 and "bash tools/setup_browser.sh" in vendor.text
    assert main_js.status_code == 200


def test_with_node_modules_the_page_is_served_as_it_is(tmp_path: Path,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    web = web_copy(tmp_path, with_modules=True)
    with caplog.at_level(logging.WARNING, logger="gcs"), client(tmp_path, web) as c:
        page = c.get("/")
        css = c.get("/vendor/leaflet/dist/leaflet.css")
    assert not [r for r in caplog.records if "node_modules" in r.getMessage()]
    assert page.text == (web / "index.html").read_text() and "setup-banner" not in page.text
    assert css.status_code == 200 and css.text == "/* leaflet */"
    assert "setup-banner" in (web / "css" / "app.css").read_text()  # the banner is styled
