"""The bench's missions, built in local metres (x east, y north, z up above home) and
converted to GPS waypoints around the SITL's default home (44.418163, 26.086555).

Every mission starts at home (the first waypoint is the take-off point at the mission
altitude), so AUTO's NAV_TAKEOFF and the companion's take-off climb to the same point.
"""

from __future__ import annotations

from dataclasses import dataclass

import pymap3d

from firmware_sitl.testing import THESIS_HOME
from firmware_sitl.types import GeoPoint

ALTITUDE_M = 10.0  # mission altitude above home (m)
Point = tuple[float, float, float]  # x east, y north, z up above home (m)


@dataclass(frozen=True, slots=True)
class Mission:
    name: str
    description: str
    points_m: tuple[Point, ...]

    def waypoints(self, home: GeoPoint = THESIS_HOME) -> list[dict[str, float]]:
        """GPS waypoints: ``{"lat", "lon", "alt_m"}`` with ``alt_m`` above home."""
        out = []
        for x, y, z in self.points_m:
            lat, lon, _ = pymap3d.enu2geodetic(x, y, 0.0, home.latitude_deg,
                                               home.longitude_deg, home.altitude_amsl_m)
            out.append({"lat": float(lat), "lon": float(lon), "alt_m": float(z)})
        return out

    @property
    def length_m(self) -> float:
        p = self.points_m
        return sum(sum((a - b) ** 2 for a, b in zip(p[i], p[i + 1], strict=True)) ** 0.5
                   for i in range(len(p) - 1))


def square(side_m: float, z: float = ALTITUDE_M) -> tuple[Point, ...]:
    return ((0.0, 0.0, z), (side_m, 0.0, z), (side_m, side_m, z), (0.0, side_m, z),
            (0.0, 0.0, z))


def zigzag(rows: int, row_length_m: float, spacing_m: float,
           z: float = ALTITUDE_M) -> tuple[Point, ...]:
    """A lawn-mower survey: ``rows`` lines north-south, 2·rows waypoints."""
    pts: list[Point] = []
    for r in range(rows):
        x = r * spacing_m
        ys = (0.0, row_length_m) if r % 2 == 0 else (row_length_m, 0.0)
        pts += [(x, ys[0], z), (x, ys[1], z)]
    return tuple(pts)


MISSIONS: tuple[Mission, ...] = (
    Mission("square40", "40 m square, 10 m", square(40.0)),
    Mission("square250", "250 m square, 10 m", square(250.0)),
    Mission("L", "L: 120 m east, 80 m north, 10 m", ((0.0, 0.0, ALTITUDE_M),
                                                     (120.0, 0.0, ALTITUDE_M),
                                                     (120.0, 80.0, ALTITUDE_M))),
    Mission("climb3d", "3-D climb 10 -> 30 m over three 60 m legs",
            ((0.0, 0.0, 10.0), (60.0, 0.0, 17.0), (60.0, 60.0, 24.0), (0.0, 60.0, 30.0))),
    Mission("survey20", "20-point zig-zag survey, 10 rows of 80 m, 15 m apart",
            zigzag(10, 80.0, 15.0)),
)
QUICK_MISSIONS = ("square40",)


def by_name(names: list[str] | tuple[str, ...]) -> list[Mission]:
    known = {m.name: m for m in MISSIONS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown mission(s) {unknown}; known: {sorted(known)}")
    return [known[n] for n in names]
