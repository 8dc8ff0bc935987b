"""WebSocket telemetry: ``/api/v1/ws/telemetry?token=…`` streams vehicle snapshots as JSON.

Each frame is one message ``{"type": "vehicle", "vehicle": {...}}``, or, when several are
waiting for a slow client, ``{"type": "batch", "items": [message, ...]}`` in order: one frame
instead of many keeps the per-frame cost off a busy server without delaying an idle one.
"""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool

from gcs.auth import user_for_token

router = APIRouter(tags=["telemetry"])
MAX_BATCH = 64


def _user(sessions, token: str):  # noqa: ANN001, ANN202
    with sessions() as s:
        return user_for_token(s, token)


@router.websocket("/ws/telemetry")
async def telemetry(ws: WebSocket, token: str = "") -> None:
    user = await run_in_threadpool(_user, ws.app.state.sessions, token) if token else None
    await ws.accept()  # then close with an application code the page can tell apart
    if user is None:
        await ws.close(code=4401, reason="log in first")
        return
    hub = ws.app.state.hub
    sub = hub.subscribe()

    async def drain() -> None:
        with contextlib.suppress(WebSocketDisconnect):
            while True:
                await ws.receive_text()

    async def send() -> None:
        while True:
            first = await sub.queue.get()
            if sub.queue.empty():
                await ws.send_text(first)
                continue
            items = [first]
            while not sub.queue.empty() and len(items) < MAX_BATCH:
                items.append(sub.queue.get_nowait())
            await ws.send_text('{"type":"batch","items":[' + ",".join(items) + "]}")

    tasks = {asyncio.create_task(drain()), asyncio.create_task(send())}
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hub.unsubscribe(sub)
        for t in tasks:
            t.cancel()
        with contextlib.suppress(BaseException):
            await asyncio.gather(*tasks, return_exceptions=True)
