"""WebSocket clients for the soak (`ecoswarm.reliability.soak`), run in their own process.

``python -m ecoswarm.reliability.soak_clients URL N T0_MS WINDOW_MS POS_MS OUT`` opens N
telemetry WebSockets to the GCS (the token from ``ECOSWARM_SOAK_TOKEN``, never on the command
line, offered as the GCS's subprotocol) and keeps them until SIGTERM, then writes one JSON list
(one entry per client, see :func:`_summary`) to OUT atomically. Frames are split into vehicle
snapshots by ``gcs.api.routes.ws.vehicle_snapshots``.

Per client and per window of simulated time (window = (time_boot_ms - T0_MS) // WINDOW_MS,
the vehicle's own clock; snapshots from before T0_MS are not counted):
- positions: distinct ``time_boot_ms`` per vehicle (the hub also publishes on HEARTBEAT and
  status changes with the same stamp: those count as snapshots, not positions);
- lost: positions missing between two received ones, from the stream period POS_MS (sim ms);
- latency: GCS publish (the snapshot's ``server_time``) to receive here, wall ms, as a
  histogram with 5 % wide log bins (:class:`Histogram`), plus the exact maximum.
Client 0 also sums the distance each vehicle flew between consecutive positions (m, flat
earth over the few metres between two positions). A connection that closes is counted as a
disconnect and reopened after 1 s.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcs.api.routes.ws import vehicle_snapshots, ws_subprotocols

EARTH_RADIUS_M = 6_371_000.0
BIN_RATIO = 1.05  # histogram bin width: upper edge / lower edge
BIN_BASE_MS = 0.01  # lower edge of bin 0


class Histogram:
    """Log-binned latency counts (bin k covers BIN_BASE_MS * BIN_RATIO**[k, k+1) ms)."""

    def __init__(self, counts: dict[int, int] | None = None) -> None:
        self.counts: dict[int, int] = dict(counts or {})

    def add(self, ms: float) -> None:
        k = 0 if ms <= BIN_BASE_MS else int(math.log(ms / BIN_BASE_MS, BIN_RATIO))
        self.counts[k] = self.counts.get(k, 0) + 1

    def merge(self, other: Histogram) -> None:
        for k, n in other.counts.items():
            self.counts[k] = self.counts.get(k, 0) + n

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def quantile_ms(self, q: float) -> float:
        """Upper edge of the bin holding quantile ``q`` (at most 5 % high); NaN when empty."""
        total = self.total
        if total == 0:
            return float("nan")
        rank, seen = q * total, 0
        for k in sorted(self.counts):
            seen += self.counts[k]
            if seen >= rank:
                return BIN_BASE_MS * BIN_RATIO ** (k + 1)
        return BIN_BASE_MS * BIN_RATIO ** (max(self.counts) + 1)


@dataclass
class Window:
    snapshots: int = 0
    positions: int = 0
    lost: int = 0
    latency: Histogram = field(default_factory=Histogram)
    latency_max_ms: float = 0.0
    first_wall_s: float = math.inf  # time.time() of the first and last snapshot received
    last_wall_s: float = -math.inf


@dataclass
class ClientStats:
    windows: dict[int, Window] = field(default_factory=dict)
    sysids: set[int] = field(default_factory=set)
    disconnects: int = 0
    errors: list[str] = field(default_factory=list)
    last_tb: dict[int, int] = field(default_factory=dict)  # sysid -> time_boot_ms
    last_pos: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    distance_m: dict[int, float] = field(default_factory=dict)


def _step_m(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """Straight-line distance (m) between two (lat deg, lon deg, alt m) a few metres apart."""
    north = math.radians(b[0] - a[0]) * EARTH_RADIUS_M
    east = math.radians(b[1] - a[1]) * EARTH_RADIUS_M * math.cos(math.radians(a[0]))
    return math.sqrt(north * north + east * east + (b[2] - a[2]) ** 2)


def record(stats: ClientStats, v: dict, now_s: float, t0_ms: int, window_ms: int,
           pos_ms: float, track: bool) -> None:
    """Fold one vehicle snapshot received at wall time ``now_s`` (time.time()) in."""
    tb, sysid = v.get("time_boot_ms"), v["sysid"]
    if tb is None or tb < t0_ms:
        return
    stats.sysids.add(sysid)
    w = stats.windows.setdefault((tb - t0_ms) // window_ms, Window())
    w.snapshots += 1
    w.first_wall_s, w.last_wall_s = min(w.first_wall_s, now_s), max(w.last_wall_s, now_s)
    latency_ms = 1000.0 * (now_s - v["server_time"])
    w.latency.add(latency_ms)
    w.latency_max_ms = max(w.latency_max_ms, latency_ms)
    prev = stats.last_tb.get(sysid)
    if prev is not None and tb <= prev:
        return  # the same position again (snapshot on HEARTBEAT or a status change)
    w.positions += 1
    if prev is not None:
        w.lost += max(0, round((tb - prev) / pos_ms) - 1)
    stats.last_tb[sysid] = tb
    if track and v.get("lat") is not None and v.get("alt_amsl_m") is not None:
        pos = (v["lat"], v["lon"], v["alt_amsl_m"])
        if sysid in stats.last_pos:
            stats.distance_m[sysid] = stats.distance_m.get(sysid, 0.0) + \
                _step_m(stats.last_pos[sysid], pos)
        stats.last_pos[sysid] = pos


async def client(url: str, stats: ClientStats, stop: asyncio.Event, t0_ms: int,
                 window_ms: int, pos_ms: float, track: bool) -> None:
    """One WebSocket client until ``stop``; a connection that closes is counted in
    ``stats.disconnects`` and reopened after 1 s."""
    import websockets

    protocols = ws_subprotocols(os.environ["ECOSWARM_SOAK_TOKEN"])
    while not stop.is_set():
        try:
            async with websockets.connect(url, max_queue=None, open_timeout=30,
                                          subprotocols=protocols) as ws:
                async for now, v in vehicle_snapshots(ws, lambda: not stop.is_set()):
                    record(stats, v, now, t0_ms, window_ms, pos_ms, track)
                return
        except (OSError, websockets.exceptions.WebSocketException) as exc:
            if stop.is_set():
                return
            stats.disconnects += 1
            stats.errors.append(f"{time.time():.3f} {type(exc).__name__}: {exc}"[:300])
            await asyncio.sleep(1.0)


def _summary(s: ClientStats) -> dict:
    return {"sysids": sorted(s.sysids), "disconnects": s.disconnects, "errors": s.errors[:20],
            "distance_m": {str(k): v for k, v in s.distance_m.items()},
            "windows": {str(k): {"snapshots": w.snapshots, "positions": w.positions,
                                 "lost": w.lost, "latency": w.latency.counts,
                                 "latency_max_ms": w.latency_max_ms,
                                 "first_wall_s": w.first_wall_s, "last_wall_s": w.last_wall_s}
                        for k, w in sorted(s.windows.items())}}


async def _clients(url: str, n: int, t0_ms: int, window_ms: int,
                   pos_ms: float) -> list[ClientStats]:
    """``n`` clients until SIGTERM or SIGINT."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGTERM, stop.set)
    loop.add_signal_handler(signal.SIGINT, stop.set)
    stats = [ClientStats() for _ in range(n)]
    await asyncio.gather(*(client(url, s, stop, t0_ms, window_ms, pos_ms, i == 0)
                           for i, s in enumerate(stats)))
    return stats


def main(argv: list[str]) -> None:
    url, n, t0_ms, window_ms, pos_ms, out = argv
    stats = asyncio.run(_clients(url, int(n), int(t0_ms), int(window_ms), float(pos_ms)))
    path = Path(out)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps([_summary(s) for s in stats]))
    tmp.replace(path)


if __name__ == "__main__":
    main(sys.argv[1:])
