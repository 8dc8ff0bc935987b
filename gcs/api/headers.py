"""Browser security headers on every HTTP response, and the Origin rule for WebSockets.

The Content-Security-Policy allows exactly what the page in web/ loads: its own scripts and
styles (``/static``, ``/vendor``), inline ``style=`` attributes (progress bars, vehicle icons),
map tiles from the configured tile server, fetch/WebSocket to its own origin; it may not be
framed (``frame-ancestors 'none'``, X-Frame-Options DENY). Over https every response also
carries Strict-Transport-Security (``hsts_max_age_s``; never over plain http, RFC 6797 §7.2).
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send


def tile_source(tile_url: str) -> str:
    """The CSP source of a Leaflet tile template: ``https://{s}.tile.x.org/..`` ->
    ``https://*.tile.x.org``; '' when there is none (offline grid)."""
    parts = urlsplit(tile_url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        return ""
    host = re.sub(r"\{[^}]*\}", "*", parts.netloc)
    if "*" in host.removeprefix("*."):  # a placeholder CSP cannot express: the whole scheme
        return f"{parts.scheme}:"
    return f"{parts.scheme}://{host}"


def content_security_policy(tile_url: str) -> str:
    img = " ".join(x for x in ("'self'", "data:", "blob:", tile_source(tile_url)) if x)
    return "; ".join((
        "default-src 'self'", "script-src 'self'", "style-src 'self' 'unsafe-inline'",
        f"img-src {img}", "connect-src 'self'", "font-src 'self'", "object-src 'none'",
        "base-uri 'none'", "form-action 'self'", "frame-ancestors 'none'"))


class SecurityHeaders:
    """Pure ASGI middleware (streams untouched): adds the headers unless a route set them."""

    def __init__(self, app: ASGIApp, tile_url: str, hsts_max_age_s: int) -> None:
        self.app = app
        self.hsts = (b"strict-transport-security", f"max-age={hsts_max_age_s}".encode())
        self.headers = [
            (b"content-security-policy", content_security_policy(tile_url).encode()),
            (b"x-content-type-options", b"nosniff"),
            (b"x-frame-options", b"DENY"),
            (b"referrer-policy", b"no-referrer"),
            (b"cross-origin-opener-policy", b"same-origin"),
        ]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        headers = [*self.headers, self.hsts] if scope.get("scheme") == "https" else self.headers

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                have = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in headers if k not in have]
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        await self.app(scope, receive, send_with_headers)


def origin_allowed(origin: str | None, host: str | None, allowed: list[str]) -> bool:
    """A WebSocket ``Origin``: none (not a browser), the GCS's own ``Host``, or configured."""
    if not origin:
        return True
    if origin in allowed:
        return True
    parts = urlsplit(origin)
    return bool(host) and parts.scheme in ("http", "https") and parts.netloc == host
