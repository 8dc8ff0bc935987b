"""One WebSocket client's outbox, bounded whatever the telemetry rate and the client's speed.

- Vehicle snapshots: one slot per vehicle holding its latest snapshot; a newer one replaces
  one still waiting (``coalesced`` counts them: each snapshot is the whole state, so only
  intermediate values are skipped). A vehicle's snapshots leave at most ``rate_hz`` per
  second: at least 1 / rate_hz seconds apart (``ws_rate_hz``).
- Other messages: a FIFO of at most SUBSCRIBER_QUEUE, the oldest dropped (``dropped``).

``next_batch`` (async, on the event loop) waits for what is due and returns it in order:
other messages first, then the vehicles in the order their snapshots arrived.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import deque

SUBSCRIBER_QUEUE = 64


class Subscriber:
    def __init__(self, rate_hz: float = math.inf) -> None:
        self.min_interval_s = 1.0 / rate_hz
        self._latest: dict[int, str] = {}  # sysid -> snapshot waiting, in arrival order
        self._sent_s: dict[int, float] = {}  # sysid -> time.monotonic() of its last send
        self._other: deque[str] = deque()
        self._wake = asyncio.Event()
        self.coalesced = 0
        self.dropped = 0

    def __len__(self) -> int:
        return len(self._latest) + len(self._other)

    def put_vehicle(self, sysid: int, text: str) -> None:
        if self._latest.pop(sysid, None) is not None:
            self.coalesced += 1
        self._latest[sysid] = text
        self._wake.set()

    def put(self, text: str) -> None:
        if len(self._other) >= SUBSCRIBER_QUEUE:
            self._other.popleft()
            self.dropped += 1
        self._other.append(text)
        self._wake.set()

    def take_due(self, now_s: float) -> tuple[list[str], float | None]:
        """(what may be sent at ``now_s``, seconds until the next waiting snapshot is due or
        None when nothing waits)."""
        out = list(self._other)
        self._other.clear()
        wait_s: float | None = None
        for sysid in list(self._latest):
            due_s = self._sent_s.get(sysid, -math.inf) + self.min_interval_s
            if due_s <= now_s:
                out.append(self._latest.pop(sysid))
                self._sent_s[sysid] = now_s
            else:
                wait_s = due_s - now_s if wait_s is None else min(wait_s, due_s - now_s)
        return out, wait_s

    def drain(self) -> list[str]:
        """Everything waiting, due or not (tests and fuzzing read the outbox this way)."""
        out = list(self._other) + list(self._latest.values())
        self._other.clear()
        self._latest.clear()
        return out

    async def next_batch(self) -> list[str]:
        """The next messages due (at least one), waiting for them as long as it takes."""
        while True:
            self._wake.clear()
            out, wait_s = self.take_due(time.monotonic())
            if out:
                return out
            with contextlib.suppress(TimeoutError):  # until due, or sooner if a message comes
                await asyncio.wait_for(self._wake.wait(), wait_s)
