"""The farm's sensors as SITL-side objects: vehicles in range collect their data.

``FarmWorld`` owns one ``ecoswarm_common.farm.SensorProgress`` per sensor. It lives outside the
vehicles and is passed to each (``Vehicle(cfg, farm_world=world)``): every vehicle of one
process (``firmware_sitl.clock.Fleet``, ``ecoswarm sitl -n N``) collects into the same
progress, so a sensor gives its data once in total, whoever collects it. Separate processes
each have their own world (two ``ecoswarm sitl`` processes on one farm collect it twice).

Each vehicle gets a ``FarmCollector`` (``world.collector(origin, sysid)``): the sensors'
positions in that vehicle's local NED frame (pymap3d, the SITL's geodesy, once), on the ground
at the world's ground altitude (the vehicles' home altitude). Its ``step`` takes the vehicle's
true position and a time step and calls ``ecoswarm_common.farm.collect`` with the true slant
distances of the sensors in range. It is cheap: the candidates (sensors not yet complete whose
disk could be within ``REACH_MARGIN_M`` of the vehicle) are chosen with one numpy pass over
every sensor and kept until the vehicle has moved ``REACH_MARGIN_M`` horizontally; only those
few are measured each step, in plain Python (cheaper than numpy calls for a handful).
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from ecoswarm_common.farm import Farm, SensorProgress, collect
from firmware_sitl.types import GeoPoint

REACH_MARGIN_M = 50.0  # candidates: horizontal distance < range + margin; re-chosen after
# the vehicle moves this far (so no sensor in range is missed between re-choices)


class FarmWorld:
    """The sensors and their shared upload progress (kB), for every vehicle of a process."""

    def __init__(self, farm: Farm, ground_alt_amsl_m: float) -> None:
        self.farm = farm
        self.ground_alt_amsl_m = ground_alt_amsl_m
        self.progress: tuple[SensorProgress, ...] = tuple(SensorProgress(s) for s in farm.sensors)
        self._lat_deg = np.array([s.lat_deg for s in farm.sensors])
        self._lon_deg = np.array([s.lon_deg for s in farm.sensors])
        self.range_m = np.array([s.range_m for s in farm.sensors])

    def collector(self, origin: GeoPoint, sysid: int) -> FarmCollector:
        """The collector of the vehicle ``sysid`` whose local NED frame is anchored at
        ``origin``."""
        n, e, d = pymap3d.geodetic2ned(self._lat_deg, self._lon_deg, self.ground_alt_amsl_m,
                                       origin.latitude_deg, origin.longitude_deg,
                                       origin.altitude_amsl_m)
        ned = np.column_stack([np.atleast_1d(n), np.atleast_1d(e), np.atleast_1d(d)])
        return FarmCollector(self, ned.astype(float), sysid)

    def collected_kb(self) -> list[float]:
        """Collected volume (kB) per sensor, in farm order."""
        return [p.collected_kb for p in self.progress]

    @property
    def complete(self) -> bool:
        return all(p.complete for p in self.progress)


class FarmCollector:
    """One vehicle's view of the world: the sensors in its NED frame (m) and its uploads."""

    def __init__(self, world: FarmWorld, sensors_ned_m: np.ndarray, sysid: int) -> None:
        self.world = world
        self.sensors_ned_m = sensors_ned_m  # (n, 3), down positive, ground at home altitude
        self.sysid = sysid
        self._near_at: tuple[float, float] | None = None
        # the candidates as plain tuples (index, north, east, down, range², progress): a few
        # sensors, for which Python arithmetic is cheaper than numpy calls
        self._near: list[tuple[int, float, float, float, float, SensorProgress]] = []
        self.completed: list[int] = []  # sensor indices this vehicle finished (drained)

    def _choose_near(self, north_m: float, east_m: float) -> None:
        """The sensors not yet complete whose disk may come within REACH_MARGIN_M (numpy, over
        every sensor)."""
        d = self.sensors_ned_m[:, :2] - (north_m, east_m)
        horizontal = np.hypot(d[:, 0], d[:, 1])
        progress = self.world.progress
        self._near = [(i, *self.sensors_ned_m[i].tolist(), progress[i].sensor.range_m ** 2,
                       progress[i]) for i in np.flatnonzero(
                           horizontal < self.world.range_m + REACH_MARGIN_M).tolist()
                      if not progress[i].complete]
        self._near_at = (north_m, east_m)

    def slant_m(self, position_ned_m: tuple[float, float, float]) -> np.ndarray:
        """True slant distance (m) from every sensor to ``position_ned_m`` (for tests)."""
        return np.sqrt(((self.sensors_ned_m - position_ned_m) ** 2).sum(axis=1))

    def step(self, position_ned_m: tuple[float, float, float], dt_s: float) -> float:
        """Upload ``dt_s`` seconds at the vehicle's true position; the kB collected."""
        n, e, d = position_ned_m
        at = self._near_at
        if at is None or (n - at[0]) ** 2 + (e - at[1]) ** 2 > REACH_MARGIN_M ** 2:
            self._choose_near(n, e)
        todo: list[tuple[int, SensorProgress]] = []
        slants: list[float] = []
        for i, sn, se, sd, r2, prog in self._near:
            s2 = (n - sn) ** 2 + (e - se) ** 2 + (d - sd) ** 2
            if s2 <= r2 and prog.collected_kb < prog.sensor.data_kb:  # collect() checks the rest
                todo.append((i, prog))
                slants.append(math.sqrt(s2))
        if not todo:
            return 0.0
        got = collect([p for _, p in todo], slants, dt_s, self.sysid)
        self.completed.extend(i for i, p in todo if p.complete)
        return got

    def drain_completed(self) -> list[int]:
        out, self.completed = self.completed, []
        return out
