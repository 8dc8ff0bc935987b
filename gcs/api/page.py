"""The page: ``web/index.html`` at ``/``, ``web/`` at ``/static``, its npm packages
(``web/node_modules``: Leaflet, uPlot) at ``/vendor``.

Without ``node_modules`` the page's ES modules cannot load and nothing on it runs. The GCS
then says so three ways: a warning at start-up, a banner written into the page by the server
(it needs no script), and ``/vendor/...`` answering 503 with the same sentence (what the
browser's console shows for the failed imports)."""

from __future__ import annotations

import asyncio
import html
import logging
import re
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse, PlainTextResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

log = logging.getLogger(__name__)
SETUP_COMMAND = "bash tools/setup_browser.sh"


def vendor_missing(web_dir: Path) -> str:
    return (f"{web_dir / 'node_modules'} is missing: the page's scripts (Leaflet, uPlot) cannot "
            f"load, so the map, plots and controls do not work. Run `{SETUP_COMMAND}` (or "
            f"`npm ci` in {web_dir}) and restart the GCS.")


def with_banner(index_html: str, message: str) -> str:
    banner = (f'<div id="setup-banner" class="setup-banner" role="alert"><strong>The page '
              f'cannot run.</strong> {html.escape(message)}</div>')
    return re.sub(r"(<body[^>]*>)", lambda m: m.group(1) + banner, index_html, count=1)


class _Unavailable:
    """An ASGI app answering every request with 503 and ``message``."""

    def __init__(self, message: str) -> None:
        self.message = message

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await PlainTextResponse(self.message, status_code=503)(scope, receive, send)


def mount_page(app: FastAPI, web_dir: Path) -> None:
    if not web_dir.is_dir():
        log.warning("%s is missing: the GCS serves its API only, no page", web_dir)
        return
    index = web_dir / "index.html"
    modules = web_dir / "node_modules"
    missing = None if modules.is_dir() else vendor_missing(web_dir)
    if missing is None:
        app.mount("/vendor", StaticFiles(directory=modules), name="vendor")
    else:
        log.warning(missing)
        app.mount("/vendor", _Unavailable(missing), name="vendor")
    app.mount("/static", StaticFiles(directory=web_dir), name="static")

    @app.get("/", include_in_schema=False, response_model=None)
    async def page() -> FileResponse | HTMLResponse:
        if missing is None:
            return FileResponse(index)
        return HTMLResponse(with_banner(await asyncio.to_thread(index.read_text), missing))
