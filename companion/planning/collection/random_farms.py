"""Seeded random farms for the benchmark and the tests (issue 13: 20-200 sensors over 0.5-5 km²,
ranges 20-80 m, 1-5 vehicles).

A farm is a square field of the drawn area with the mission frame's origin at its south-west
corner; the vehicles' homes stand ``HOME_SPACING_M`` apart on a line at that corner (a
formation on its launch pad). Sensors are uniform in the field; each has a range uniform in
[20, 80] m, data uniform in ``DATA_KB`` = [50, 250] kB, a link rate uniform in [20, 60]
kB/s (no falloff).
The vehicles carry ``BATTERY_WH`` usable, keep a 20 % reserve, cruise at most 15 m/s, fly
layers from ``ALTITUDE_M`` up, 5 m apart. The
draw of (sensors, area, vehicles) is rejected and redrawn (same generator, so still seeded)
until the baseline's rough tour (``_fits``), then its plan, fit every vehicle's battery less
its reserve: a farm the simple operator could not fly at all would not compare anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.geo import MissionFrame
from companion.planning.collection.baseline import plan_baseline
from companion.planning.collection.problem import CollectionProblem, CollectionVehicle, Reserve
from ecoswarm_common.farm import Farm, Sensor

ORIGIN_DEG = (44.418163, 26.086555)  # the SITL's default home (thesis table 5.1)
HOME_SPACING_M = 8.0
BATTERY_WH = 30.0  # of the f450's 3 Ah 3S pack (33 Wh nominal)
RESERVE_FRACTION = 0.2
ALTITUDE_M = 5.0  # the lowest layer; 5 m apart (CollectionProblem.separation_m)
DATA_KB = (50.0, 250.0)


@dataclass(frozen=True, slots=True)
class FarmDraw:
    seed: int
    sensors: int
    area_km2: float
    vehicles: int


def make_problem(draw: FarmDraw, rng: np.random.Generator, **options) -> CollectionProblem:
    frame = MissionFrame(*ORIGIN_DEG)
    side = math.sqrt(draw.area_km2) * 1000.0
    xy = rng.uniform(0.0, side, size=(draw.sensors, 2))
    sensors = []
    for i, (x, y) in enumerate(xy):
        lat, lon = frame.to_geo(float(x), float(y))
        sensors.append(Sensor(f"S{i + 1}", lat, lon, float(rng.uniform(20.0, 80.0)),
                              float(rng.uniform(*DATA_KB)), float(rng.uniform(20.0, 60.0))))
    vehicles = tuple(CollectionVehicle(k + 1, -10.0 - HOME_SPACING_M * k, -10.0, BATTERY_WH)
                     for k in range(draw.vehicles))
    options.setdefault("altitude_m", ALTITUDE_M)
    return CollectionProblem(Farm(f"random-{draw.seed}", tuple(sensors)), frame, vehicles,
                             Reserve(RESERVE_FRACTION), **options)


def _fits(n: int, area_km2: float, k: int) -> bool:
    """The baseline's rough energy per vehicle within 80 % of the usable battery: a
    nearest-neighbour tour ≈ 0.92 √(n A) m at 14 m/s and 165 W, 10 s of hover per sensor."""
    tour_m = 0.92 * math.sqrt(n * area_km2 * 1e6) + 2 * math.sqrt(area_km2 * 1e6)
    wh = (165.0 * tour_m / 14.0 + 194.0 * 10.0 * n) / 3600.0 / k + 2.0
    return wh < 0.8 * BATTERY_WH * (1 - RESERVE_FRACTION)


def random_problem(seed: int, sensors: tuple[int, int] = (20, 200),
                   area_km2: tuple[float, float] = (0.5, 5.0),
                   vehicles: tuple[int, int] = (1, 5), **options
                   ) -> tuple[FarmDraw, CollectionProblem]:
    rng = np.random.default_rng(seed)
    for _ in range(10_000):
        n = int(rng.integers(sensors[0], sensors[1] + 1))
        a = float(rng.uniform(*area_km2))
        k = int(rng.integers(vehicles[0], vehicles[1] + 1))
        if _fits(n, a, k):
            draw = FarmDraw(seed, n, a, k)
            problem = make_problem(draw, rng, **options)
            if all(v.energy_wh <= v.battery_wh - v.reserve_wh
                   for v in plan_baseline(problem).vehicles):
                return draw, problem
    raise ValueError(f"seed {seed}: no farm within the batteries in the ranges given")
