"""The SITL loop: step every vehicle, emit telemetry, service links, keep pace.

Vehicles advance together in service ticks of ``tick_steps`` fixed 4 ms steps (20 ms by
default, so streams up to 50 Hz). After each tick the endpoints queue what is due; queued
frames are written before waiting for the wall clock, or at each poll when flat out. Links are
polled at most every ``poll_interval_s`` of wall time when running flat out, and whenever a
socket becomes readable while waiting for the wall clock at a finite speed-up (the wait is a
``select`` on the sockets, so a command is answered within a millisecond, not a tick).
Flat out, replies are written at the poll that read the request, telemetry every
``flush_interval_s`` of wall time: each TCP write wakes the client, and at 100x real time a
write per poll (500 a second) costs the simulation more than the telemetry itself.

Pacing is done here rather than with ``firmware_sitl.clock.Pacer`` so that the wait can be a
``select`` on the links: sleeping blind would add up to a tick of latency to every reply.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Sequence

from firmware_sitl.mavlink.endpoint import VehicleEndpoint

MAX_LAG_S = 0.5  # wall seconds behind schedule before pacing gives up catching up


class SitlServer:
    """Runs vehicles and their endpoints until stopped."""

    def __init__(
        self,
        endpoints: Sequence[VehicleEndpoint],
        speedup: float | None = 1.0,
        tick_steps: int = 5,
        poll_interval_s: float = 0.002,
        flush_interval_s: float = 0.01,
    ) -> None:
        if speedup is not None and not speedup > 0:
            raise ValueError(f"speed-up must be positive or None (flat out), got {speedup}")
        self.endpoints = list(endpoints)
        self.vehicles = [ep.vehicle for ep in self.endpoints]
        self.speedup = speedup
        self.tick_steps = tick_steps
        self.poll_interval_s = poll_interval_s
        self.flush_interval_s = flush_interval_s
        self.stop_event = threading.Event()
        self.ticks = 0

    @property
    def time_s(self) -> float:
        return float(self.vehicles[0].time_s)  # type: ignore[attr-defined]

    def _fds(self) -> list[int]:
        return [fd for ep in self.endpoints for port in ep.ports for fd in port.fileno_list()]

    def _poll(self, flush: bool = True) -> None:
        for ep in self.endpoints:
            ep.poll(flush)

    def _wait_until(self, wall_deadline: float) -> None:
        """Service links until the wall clock reaches ``wall_deadline``."""
        while True:
            remaining = wall_deadline - time.monotonic()
            if remaining <= 0:
                return
            fds = self._fds()
            if fds:
                try:
                    ready, _, _ = select.select(fds, [], [], remaining)
                except (OSError, ValueError):  # a socket closed under us: poll drops it
                    ready = fds
                if ready:
                    self._poll()
            else:
                time.sleep(remaining)
                self._poll()

    def run(self, until_sim_s: float | None = None) -> None:
        """Run until :meth:`stop` (or until simulation time ``until_sim_s``)."""
        wall0, sim0 = time.monotonic(), self.time_s
        next_poll = next_flush = 0.0
        self._poll()
        while not self.stop_event.is_set():
            for v in self.vehicles:
                v.step(self.tick_steps)  # type: ignore[attr-defined]
            for ep in self.endpoints:
                ep.emit()
            self.ticks += 1
            sim = self.time_s
            if until_sim_s is not None and sim >= until_sim_s:
                break
            now = time.monotonic()
            if self.speedup is not None:
                deadline = wall0 + (sim - sim0) / self.speedup
                if now - deadline > MAX_LAG_S:  # cannot keep up: re-anchor, do not burst
                    wall0, sim0 = now, sim
                    deadline = now
                if deadline > now:
                    for ep in self.endpoints:
                        ep.flush()
                    self._wait_until(deadline)
                    now = time.monotonic()
            if now >= next_poll:  # timers (protocol retries) run even on a silent link
                flush = now >= next_flush
                self._poll(flush)
                next_poll = now + self.poll_interval_s
                if flush:
                    next_flush = now + self.flush_interval_s
        self._poll()

    def stop(self) -> None:
        self.stop_event.set()

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
