"""Log-in rate limit: failures counted per user name and per client address in a sliding
window; at the limit the key is locked until its oldest failure leaves the window.

Bounded in memory: at most ``max_keys`` keys (least recently failed evicted first), each
holding at most its limit of timestamps. Times are ``time.monotonic()`` seconds. Not shared
between processes (one GCS process serves the API).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass

from gcs.core.errors import GcsError


class LoginLocked(GcsError):
    """Too many failed log-ins for this user name or from this address: try again later."""

    status_code = 429
    cause = "too_many_attempts"

    def __init__(self, message: str, *, retry_after_s: float) -> None:
        super().__init__(message, field="username")
        self.retry_after_s = retry_after_s

    @property
    def headers(self) -> dict[str, str]:
        return {"Retry-After": str(max(1, int(self.retry_after_s + 0.999)))}


@dataclass(frozen=True)
class LimitConfig:
    max_failures_per_user: int  # failures within window_s that lock the user name
    max_failures_per_address: int  # failures within window_s that lock the client address
    window_s: float
    max_keys: int = 10_000  # memory bound: keys tracked at once


class LoginLimiter:
    """Thread-safe (log-in runs in FastAPI's thread pool)."""

    def __init__(self, config: LimitConfig, clock: Callable[[], float] = time.monotonic) -> None:
        self.config, self._clock = config, clock
        self._fails: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def _keys(self, username: str, address: str) -> tuple[tuple[str, int], tuple[str, int]]:
        c = self.config
        return (f"user:{username}", c.max_failures_per_user), \
            (f"addr:{address}", c.max_failures_per_address)

    def _retry_after_s(self, key: str, limit: int, now: float) -> float:
        q = self._fails.get(key)
        if q is None:
            return 0.0
        while q and q[0] <= now - self.config.window_s:
            q.popleft()
        if len(q) < limit:
            return 0.0
        return q[0] + self.config.window_s - now

    def check(self, username: str, address: str) -> None:
        """Raise LoginLocked if either key is locked (before the password is even looked at)."""
        now = self._clock()
        with self._lock:
            for key, limit in self._keys(username, address):
                wait = self._retry_after_s(key, limit, now)
                if wait > 0:
                    what = "this user name" if key.startswith("user:") else "this address"
                    raise LoginLocked(f"too many failed log-ins for {what}: try again in "
                                      f"{wait:.0f} s", retry_after_s=wait)

    def fail(self, username: str, address: str) -> list[str]:
        """Count one failure; returns the keys this failure locked (for the audit log)."""
        now = self._clock()
        locked: list[str] = []
        with self._lock:
            for key, limit in self._keys(username, address):
                q = self._fails.pop(key, None) or deque(maxlen=limit)
                q.append(now)
                self._fails[key] = q  # most recent at the end
                if self._retry_after_s(key, limit, now) > 0:
                    locked.append(key)
            while len(self._fails) > self.config.max_keys:
                self._fails.popitem(last=False)
        return locked

    def succeed(self, username: str) -> None:
        """A correct password clears the user name's failures (not the address's)."""
        with self._lock:
            self._fails.pop(f"user:{username}", None)

    def __len__(self) -> int:
        return len(self._fails)
