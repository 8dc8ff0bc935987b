"""WebSocket telemetry: ``/api/v1/ws/telemetry`` streams vehicle snapshots as JSON.

The token never travels in the URL (URLs end up in access logs): a browser offers it as a
subprotocol, ``new WebSocket(url, ["ecoswarm.telemetry", "bearer." + token])`` (the server
answers ``ecoswarm.telemetry``, never echoing the token); other clients may send
``Authorization: Bearer <token>`` instead. A foreign ``Origin`` is refused at the handshake
(403); a missing, unknown or expired token is accepted then closed with 4401, a user who must
change the first-run password with 4403; the token is re-checked every ``ws_token_check_s``,
so log-out, a password change elsewhere or expiry closes an open socket with 4401. An admin
disabling or deleting a user, or resetting their password, re-checks that user's sockets at
once (``OpenSockets``, this process; another GCS process on the same database within
``ws_token_check_s``).

Each frame is one message ``{"type": "vehicle", "vehicle": {...}}``, or, when several are
due at once, ``{"type": "batch", "items": [message, ...]}`` in order: one frame instead of
many keeps the per-frame cost off a busy server without delaying an idle one. A client gets
at most ``ws_rate_hz`` snapshots a second of each vehicle, the latest one when several came
meanwhile (gcs.telemetry.subscriber): a slow client or a fast vehicle grows no queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections.abc import AsyncIterator, Callable

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool

from gcs.api.headers import origin_allowed
from gcs.auth import user_for_token

router = APIRouter(tags=["telemetry"])
MAX_BATCH = 64
SUBPROTOCOL = "ecoswarm.telemetry"
TOKEN_PREFIX = "bearer."


class OpenSockets:
    """The open telemetry sockets by user id: ``revoke(user_id)`` (from any thread) makes
    each re-check its token now instead of at its next ``ws_token_check_s``."""

    def __init__(self) -> None:
        self._by_user: dict[int, list[tuple[asyncio.AbstractEventLoop, asyncio.Event]]] = {}
        self._lock = threading.Lock()  # revoke() runs in the threadpool

    def add(self, user_id: int) -> asyncio.Event:
        event = asyncio.Event()
        with self._lock:
            self._by_user.setdefault(user_id, []).append((asyncio.get_running_loop(), event))
        return event

    def remove(self, user_id: int, event: asyncio.Event) -> None:
        with self._lock:
            entries = [e for e in self._by_user.get(user_id, []) if e[1] is not event]
            if entries:
                self._by_user[user_id] = entries
            else:
                self._by_user.pop(user_id, None)

    def revoke(self, user_id: int) -> int:
        """Wake every socket of ``user_id``; how many (thread-safe)."""
        with self._lock:
            entries = list(self._by_user.get(user_id, ()))
        for loop, event in entries:
            loop.call_soon_threadsafe(event.set)
        return len(entries)


def ws_subprotocols(token: str) -> list[str]:
    """What a client offers as ``Sec-WebSocket-Protocol`` to authenticate with ``token``."""
    return [SUBPROTOCOL, TOKEN_PREFIX + token]


def unbatch(text: str) -> list[dict]:
    """A client's view of one WebSocket frame: its messages in order (a batch unpacked)."""
    m = json.loads(text)
    return m["items"] if m["type"] == "batch" else [m]


async def vehicle_snapshots(ws, keep_going: Callable[[], bool]  # noqa: ANN001
                            ) -> AsyncIterator[tuple[float, dict]]:
    """A client's loop on an open telemetry socket: (receive UNIX time s, vehicle snapshot)
    while ``keep_going()`` (checked at least once a second)."""
    while keep_going():
        try:
            text = await asyncio.wait_for(ws.recv(), 1.0)
        except TimeoutError:
            continue
        now = time.time()
        for m in unbatch(text):
            if m.get("type") == "vehicle":
                yield now, m["vehicle"]


def _token(ws: WebSocket) -> str:
    for p in ws.scope.get("subprotocols", []):
        if p.startswith(TOKEN_PREFIX):
            return p.removeprefix(TOKEN_PREFIX)
    scheme, _, cred = ws.headers.get("authorization", "").partition(" ")
    return cred.strip() if scheme.lower() == "bearer" else ""


def _user(sessions, token: str):  # noqa: ANN001, ANN202
    with sessions() as s:
        return user_for_token(s, token)


@router.websocket("/ws/telemetry")
async def telemetry(ws: WebSocket) -> None:
    settings = ws.app.state.settings
    if not origin_allowed(ws.headers.get("origin"), ws.headers.get("host"),
                          settings.cors_origins):
        await ws.close(code=1008)  # before accept: the handshake answers 403
        return
    token = _token(ws)
    user = await run_in_threadpool(_user, ws.app.state.sessions, token) if token else None
    offered = SUBPROTOCOL in ws.scope.get("subprotocols", [])
    # accept, then close with an application code the page can tell apart
    await ws.accept(subprotocol=SUBPROTOCOL if offered else None)
    if user is None:
        await ws.close(code=4401, reason="log in first")
        return
    if user.must_change_password:
        await ws.close(code=4403, reason="change the first-run password first")
        return
    hub = ws.app.state.hub
    sockets: OpenSockets = ws.app.state.open_sockets
    revoked = sockets.add(user.id)
    sub = hub.subscribe(settings.ws_rate_hz)

    async def drain() -> None:
        with contextlib.suppress(WebSocketDisconnect):
            while True:
                await ws.receive_text()

    async def send() -> None:
        while True:
            items = await sub.next_batch()
            for k in range(0, len(items), MAX_BATCH):
                part = items[k:k + MAX_BATCH]
                await ws.send_text(part[0] if len(part) == 1 else
                                   '{"type":"batch","items":[' + ",".join(part) + "]}")

    async def watch() -> None:
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(revoked.wait(), settings.ws_token_check_s)
            revoked.clear()
            if await run_in_threadpool(_user, ws.app.state.sessions, token) is None:
                await ws.close(code=4401, reason="the token expired or was revoked")
                return

    tasks = {asyncio.create_task(drain()), asyncio.create_task(send()),
             asyncio.create_task(watch())}
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hub.unsubscribe(sub)
        sockets.remove(user.id, revoked)
        for t in tasks:
            t.cancel()
        with contextlib.suppress(BaseException):
            await asyncio.gather(*tasks, return_exceptions=True)
