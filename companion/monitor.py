"""Live tracking error, from the vehicles' own position reports.

Each LOCAL_POSITION_NED carries the vehicle's time (time_boot_ms). The streamer logs, per
vehicle, (vehicle time, τ) for every setpoint it sends, so a sample is compared with the
reference at the instant it was *measured* on the vehicle, not when it arrived here.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

from companion.autopilot import PositionSample

STALL_RECOVERY_S = 1.0  # samples this long after a stall still carry its error


@dataclass
class TrackingStats:
    count: int = 0
    sum_sq_m2: float = 0.0
    max_m: float = 0.0
    last_m: float = 0.0

    def add(self, err_m: float) -> None:
        self.count += 1
        self.sum_sq_m2 += err_m * err_m
        self.max_m = max(self.max_m, err_m)
        self.last_m = err_m

    @property
    def rms_m(self) -> float | None:
        return math.sqrt(self.sum_sq_m2 / self.count) if self.count else None


class VehicleMonitor:
    """Receives samples on the reader thread; ``drain`` hands them to the executor thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: list[PositionSample] = []
        self.latest: PositionSample | None = None
        self._log_t: list[float] = []
        self._log_tau: list[float] = []
        self.stats = TrackingStats()
        self.unstalled = TrackingStats()  # the same, without samples near a streamer stall
        self._stalls: list[tuple[float, float]] = []  # vehicle-time windows
        self.trace: deque[tuple[float, float, float]] = deque(maxlen=20_000)  # (t, τ, err)

    def on_sample(self, s: PositionSample) -> None:
        with self._lock:
            self._pending.append(s)
            self.latest = s

    def drain(self) -> list[PositionSample]:
        with self._lock:
            out, self._pending = self._pending, []
        return out

    def log(self, t_s: float, tau_s: float) -> None:
        """Setpoint for trajectory time ``tau_s`` sent at vehicle time ``t_s``."""
        if self._log_t and t_s <= self._log_t[-1]:
            return
        self._log_t.append(t_s)
        self._log_tau.append(tau_s)
        if len(self._log_t) > 4096:  # ~2.7 min at 25 Hz: far more than any message delay
            del self._log_t[:2048], self._log_tau[:2048]

    def tau_at(self, t_s: float) -> float | None:
        """Trajectory time at vehicle time ``t_s`` (interpolated in the streamer's log)."""
        ts = self._log_t
        if not ts or t_s < ts[0]:
            return None
        i = bisect.bisect_right(ts, t_s)
        if i >= len(ts):
            return self._log_tau[-1]
        t0, t1 = ts[i - 1], ts[i]
        w = (t_s - t0) / (t1 - t0) if t1 > t0 else 0.0
        return self._log_tau[i - 1] + w * (self._log_tau[i] - self._log_tau[i - 1])

    def mark_stall(self, start_s: float, end_s: float) -> None:
        """The streamer was held up (host scheduling) between these vehicle times."""
        self._stalls.append((start_s, end_s + STALL_RECOVERY_S))
        del self._stalls[:-50]

    @property
    def stalls(self) -> int:
        return len(self._stalls)

    def near_stall(self, measured_s: float) -> bool:
        """Whether vehicle time ``measured_s`` lies in a stall window (or its recovery)."""
        return any(a <= measured_s <= b for a, b in self._stalls)

    def add_error(self, err_m: float, near_stall: bool) -> None:
        """One tracking error (m); ``near_stall`` as ``near_stall`` said for its sample."""
        self.stats.add(err_m)
        if not near_stall:
            self.unstalled.add(err_m)

    def reset_log(self) -> None:
        self._log_t.clear()
        self._log_tau.clear()


def formation_stats(monitors: Iterable[VehicleMonitor], min_sep_m: float,
                    min_clear_m: float) -> dict:
    """Tracking RMS over every vehicle's samples, worst error, separation and clearance; the
    RMS without the samples within STALL_RECOVERY_S of a streamer stall (a diagnostic: how
    much of the error the host's scheduling caused) and the number of stalls."""
    monitors = list(monitors)
    stats = [m.stats for m in monitors if m.stats.count]
    clean = [m.unstalled for m in monitors if m.unstalled.count]
    n, nc = sum(s.count for s in stats), sum(s.count for s in clean)
    return {"tracking_rms_m": math.sqrt(sum(s.sum_sq_m2 for s in stats) / n) if n else None,
            "tracking_rms_unstalled_m":
                math.sqrt(sum(s.sum_sq_m2 for s in clean) / nc) if nc else None,
            "streamer_stalls": sum(m.stalls for m in monitors),
            "tracking_max_m": max((s.max_m for s in stats), default=None),
            "min_separation_m": None if math.isinf(min_sep_m) else min_sep_m,
            "min_clearance_m": None if math.isinf(min_clear_m) else min_clear_m}
