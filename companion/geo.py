"""Frames at the companion's edges: GPS (WGS-84) ↔ mission frame ↔ each vehicle's local NED.

- Mission frame (what companion.planning sees): a local tangent plane at the mission origin,
  x east, y north (m), z up = altitude above each vehicle's home (take-off point), m.
- Vehicle frame: the autopilot's LOCAL_POSITION_NED, north/east/down from its EKF origin (the
  boot position on the SITL and on ArduPilot). Its geodetic origin is measured from a pair of
  simultaneous GLOBAL_POSITION_INT and LOCAL_POSITION_NED messages (ArduPilot sends
  GPS_GLOBAL_ORIGIN too; the pair works everywhere).
Yaw: planning ENU counter-clockwise from east; NED clockwise from north: ψ_ned = π/2 − ψ_enu.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d


class GeoError(ValueError):
    """A coordinate that is not a place (NaN, out of range); names the field."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field


def check_lat_lon(lat_deg: float, lon_deg: float, field: str) -> None:
    for name, v, lim in (("lat", lat_deg, 90.0), ("lon", lon_deg, 180.0)):
        if not isinstance(v, int | float) or not math.isfinite(v) or abs(v) > lim:
            raise GeoError(f"{field}.{name} = {v!r} is not a {name} in [-{lim:g}, {lim:g}]",
                           f"{field}.{name}")


@dataclass(frozen=True, slots=True)
class GeoPoint:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0


@dataclass(frozen=True, slots=True)
class MissionFrame:
    """Tangent plane at ``origin`` (x east, y north, metres)."""

    origin_lat_deg: float
    origin_lon_deg: float

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, self.origin_lat_deg,
                                       self.origin_lon_deg, 0.0)
        return float(e), float(n)

    def to_geo(self, x_east_m: float, y_north_m: float) -> tuple[float, float]:
        lat, lon, _ = pymap3d.enu2geodetic(x_east_m, y_north_m, 0.0, self.origin_lat_deg,
                                           self.origin_lon_deg, 0.0)
        return float(lat), float(lon)


@dataclass(frozen=True, slots=True)
class VehicleFrame:
    """One vehicle's NED frame placed in the mission frame.

    ``origin_east_m``/``origin_north_m``: its EKF origin in the mission frame; ``home_up_m``:
    height of its home above the EKF origin (so that z = 0 is its take-off ground).
    """

    origin_east_m: float
    origin_north_m: float
    home_up_m: float

    @staticmethod
    def measure(frame: MissionFrame, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                local_ned_m: tuple[float, float, float], home_alt_amsl_m: float) -> VehicleFrame:
        """From one GLOBAL_POSITION_INT and the LOCAL_POSITION_NED of the same instant."""
        lat0, lon0, alt0 = pymap3d.ned2geodetic(-local_ned_m[0], -local_ned_m[1],
                                                -local_ned_m[2], lat_deg, lon_deg, alt_amsl_m)
        e, n = frame.to_local(float(lat0), float(lon0))
        return VehicleFrame(e, n, home_alt_amsl_m - float(alt0))

    def to_ned(self, p_enu: tuple[float, float, float]) -> tuple[float, float, float]:
        """Mission-frame point (x, y, z) → this vehicle's NED (m)."""
        return (p_enu[1] - self.origin_north_m, p_enu[0] - self.origin_east_m,
                -(p_enu[2] + self.home_up_m))

    def to_enu(self, p_ned: tuple[float, float, float]) -> tuple[float, float, float]:
        return (p_ned[1] + self.origin_east_m, p_ned[0] + self.origin_north_m,
                -p_ned[2] - self.home_up_m)


def vec_enu_to_ned(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """A free vector (velocity, acceleration): ENU ↔ NED (its own inverse)."""
    return (v[1], v[0], -v[2])


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    return math.remainder(math.pi / 2.0 - yaw_enu_rad, math.tau)
