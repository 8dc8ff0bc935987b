"""The companion's time base: a monotonic clock that can run faster than the wall clock.

Every loop, timeout and trajectory time in the companion reads ``Clock.now_s()`` (seconds on
the *vehicle's* time scale). In flight ``speedup`` is 1 and this is ``time.monotonic``. Against a
SITL running ``speedup`` times faster than real time, the companion is given the same speed-up,
so a 25 Hz setpoint stream is 25 setpoints per *simulated* second (125 per wall second at 5x),
failsafe-style timeouts (GCS lost 5 s, GUIDED stale 3 s) mean the same as on the vehicle and a
trajectory of 20 s takes 20 simulated seconds. The SITL paces itself on the wall clock too
(firmware_sitl.mavlink.server re-anchors when it falls behind by > 0.5 s); the tracking monitor
maps the vehicle's own timestamps (time_boot_ms) onto this clock, so a SITL that lags shows up
as a measured tracking error, never as a silent one.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Clock:
    """Monotonic seconds since creation, scaled by ``speedup`` (vehicle time)."""

    speedup: float = 1.0
    _wall0: float = field(default_factory=time.monotonic, repr=False)

    def __post_init__(self) -> None:
        if not self.speedup > 0:
            raise ValueError(f"clock speed-up must be > 0, got {self.speedup}")

    def now_s(self) -> float:
        return (time.monotonic() - self._wall0) * self.speedup

    def wall_s(self, duration_s: float) -> float:
        """Wall seconds that ``duration_s`` of vehicle time take."""
        return duration_s / self.speedup

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s / self.speedup)

    def sleep_until(self, t_s: float) -> float:
        """Sleep until vehicle time ``t_s``; returns the lateness (s, vehicle time, ≥ 0)."""
        remaining = t_s - self.now_s()
        if remaining > 0:
            time.sleep(remaining / self.speedup)
        return max(0.0, self.now_s() - t_s)


class Periodic:
    """Deadlines of a fixed-rate loop on a clock: t0 + k·period, never drifting.

    ``wait()`` sleeps until the next deadline and returns its index. A loop that overran by
    more than a whole period skips the missed deadlines (counted in ``skipped``) rather than
    bursting to catch up: setpoints that are late are useless, a burst of them is harmful.
    """

    def __init__(self, clock: Clock, rate_hz: float) -> None:
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"loop rate must be in (0, 1000] Hz, got {rate_hz}")
        self.clock = clock
        self.period_s = 1.0 / rate_hz
        self._t0 = clock.now_s()
        self._k = 0
        self.skipped = 0
        self.late_s: list[float] = []  # lateness of each wake-up (vehicle s), last 10 000

    def wait(self) -> int:
        self._k += 1
        deadline = self._t0 + self._k * self.period_s
        now = self.clock.now_s()
        if now > deadline + self.period_s:
            missed = int((now - deadline) / self.period_s)
            self.skipped += missed
            self._k += missed
            deadline = self._t0 + self._k * self.period_s
        late = self.clock.sleep_until(deadline)
        self.late_s.append(late)
        if len(self.late_s) > 10_000:
            del self.late_s[:5_000]
        return self._k


def raise_thread_priority(nice: int = -10) -> None:
    """Give the calling thread a higher scheduling priority (nice ``nice``) if allowed.

    The streamer, the link readers and the housekeeping loop call this: a companion computer
    runs them above best-effort work, and raising only the streamer would invert priorities
    through the GIL (a reader preempted while holding it). Without permission: no change.
    """
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
