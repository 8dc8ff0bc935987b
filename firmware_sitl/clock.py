"""Simulation clocks: lockstep as fast as possible, at a speed-up factor, or in real time.

The simulation always advances in fixed 4 ms steps (lockstep); a ``Pacer`` only decides how
long to wait on the wall clock between batches of steps. ``speedup=None`` never waits,
``speedup=1`` is real time, ``speedup=20`` runs twenty simulated seconds per wall second.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from firmware_sitl.farm_world import FarmWorld
from firmware_sitl.vehicle import Vehicle, VehicleConfig


class Pacer:
    """Keeps simulated time at ``speedup`` times the wall clock (None: as fast as possible)."""

    def __init__(self, speedup: float | None, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if speedup is not None and not speedup > 0:
            raise ValueError(f"speedup must be > 0 or None, got {speedup!r}")
        self.speedup = speedup
        self._clock, self._sleep = clock, sleep
        self._wall0: float | None = None
        self._sim0 = 0.0

    def start(self, sim_time_s: float) -> None:
        self._wall0, self._sim0 = self._clock(), sim_time_s

    def wall_deadline(self, sim_time_s: float) -> float:
        """Wall-clock time at which ``sim_time_s`` is due."""
        if self._wall0 is None:
            self.start(sim_time_s)
        if self.speedup is None:
            return self._clock()
        return self._wall0 + (sim_time_s - self._sim0) / self.speedup

    def wait_until(self, sim_time_s: float) -> float:
        """Sleep until ``sim_time_s`` is due; returns how far behind schedule we are (s)."""
        delay = self.wall_deadline(sim_time_s) - self._clock()
        if delay > 0:
            self._sleep(delay)
            return 0.0
        return -delay


class Fleet:
    """Several vehicles in one process, stepped in lockstep (same simulated time); those over
    a farm share its ``farm_world`` (each sensor's data collected once, by whoever is first
    in range; within a step, in the order of ``vehicles``)."""

    def __init__(self, vehicles: Sequence[Vehicle], farm_world: FarmWorld | None = None) -> None:
        self.vehicles = list(vehicles)
        self.farm_world = farm_world

    @classmethod
    def of(cls, configs: Sequence[VehicleConfig]) -> Fleet:
        """Vehicles for ``configs``; with a farm (the same in every config), one FarmWorld on
        the ground at the first vehicle's home altitude, shared by all."""
        farms = {c.farm for c in configs}
        if len(farms) > 1:
            raise ValueError("the vehicles of one fleet fly one farm (or none)")
        farm = farms.pop() if farms else None
        world = FarmWorld(farm, configs[0].home.altitude_amsl_m) if farm is not None else None
        return cls([Vehicle(c, farm_world=world) for c in configs], world)

    @property
    def time_s(self) -> float:
        return self.vehicles[0].time_s if self.vehicles else 0.0

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            for v in self.vehicles:
                v.step()

    def run(self, duration_s: float, pacer: Pacer, batch_steps: int = 5) -> None:
        """Run for ``duration_s`` simulated seconds, pacing every ``batch_steps`` steps."""
        end = self.time_s + duration_s
        pacer.start(self.time_s)
        while self.time_s < end - 1e-9:
            self.step(batch_steps)
            pacer.wait_until(self.time_s)
