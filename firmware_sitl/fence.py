"""Geofence zones in the local NED frame, for the 10 Hz breach check."""

from __future__ import annotations

import math

import pymap3d

from firmware_sitl.types import Fence, GeoPoint

Polygon = tuple[tuple[float, float], ...]  # (north_m, east_m) vertices
Circle = tuple[float, float, float]  # (north_m, east_m, radius_m)


def validate_fence(fence: Fence) -> str | None:
    """Reason a fence cannot be used, or None."""
    for kind, polys in (("inclusion", fence.inclusion_polygons),
                        ("exclusion", fence.exclusion_polygons)):
        for i, poly in enumerate(polys):
            if len(poly.vertices_deg) < 3:
                return f"{kind} polygon {i} has {len(poly.vertices_deg)} vertices (needs >= 3)"
            for lat, lon in poly.vertices_deg:
                if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90
                        and abs(lon) <= 180):
                    return f"{kind} polygon {i} has an invalid vertex ({lat}, {lon})"
    for kind, circles in (("inclusion", fence.inclusion_circles),
                          ("exclusion", fence.exclusion_circles)):
        for i, c in enumerate(circles):
            if not (math.isfinite(c.radius_m) and c.radius_m > 0):
                return f"{kind} circle {i} has radius {c.radius_m} (must be > 0)"
            if not (math.isfinite(c.latitude_deg) and math.isfinite(c.longitude_deg)
                    and abs(c.latitude_deg) <= 90 and abs(c.longitude_deg) <= 180):
                return f"{kind} circle {i} has an invalid centre"
    return None


def point_in_polygon(n: float, e: float, poly: Polygon) -> bool:
    """Even-odd rule ray casting in the north-east plane."""
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        ni, ei = poly[i]
        nj, ej = poly[j]
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


class FenceGeometry:
    """A ``Fence`` converted once to local north/east metres around ``origin``."""

    def __init__(self, fence: Fence, origin: GeoPoint) -> None:
        def ne(lat: float, lon: float) -> tuple[float, float]:
            n, e, _ = pymap3d.geodetic2ned(lat, lon, origin.altitude_amsl_m, origin.latitude_deg,
                                           origin.longitude_deg, origin.altitude_amsl_m)
            return float(n), float(e)

        self.inc_polys = [tuple(ne(*v) for v in p.vertices_deg) for p in fence.inclusion_polygons]
        self.exc_polys = [tuple(ne(*v) for v in p.vertices_deg) for p in fence.exclusion_polygons]
        self.inc_circles = [(*ne(c.latitude_deg, c.longitude_deg), c.radius_m)
                            for c in fence.inclusion_circles]
        self.exc_circles = [(*ne(c.latitude_deg, c.longitude_deg), c.radius_m)
                            for c in fence.exclusion_circles]

    def inside_exclusion(self, p: tuple[float, ...]) -> bool:
        n, e = p[0], p[1]
        return any(point_in_polygon(n, e, poly) for poly in self.exc_polys) or any(
            math.hypot(n - cn, e - ce) < r for cn, ce, r in self.exc_circles)

    def outside_inclusion(self, p: tuple[float, ...]) -> bool:
        """Outside every inclusion zone, when any exists (inclusion zones are a union)."""
        if not self.inc_polys and not self.inc_circles:
            return False
        n, e = p[0], p[1]
        inside = any(point_in_polygon(n, e, poly) for poly in self.inc_polys) or any(
            math.hypot(n - cn, e - ce) <= r for cn, ce, r in self.inc_circles)
        return not inside
