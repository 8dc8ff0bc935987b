"""Fence mission items (MAV_MISSION_TYPE_FENCE) to a :class:`~firmware_sitl.types.Fence` and back.

Polygons are runs of vertex items whose param1 is the vertex count; circles carry their
radius (m) in param1. Exclusion zones are how obstacles travel over MAVLink.
"""

from __future__ import annotations

import math

from firmware_sitl.types import Fence, FenceCircle, FencePolygon, MissionItem

RETURN_POINT = 5000
POLY_INCLUSION = 5001
POLY_EXCLUSION = 5002
CIRCLE_INCLUSION = 5003
CIRCLE_EXCLUSION = 5004
FENCE_FRAME = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (altitude unused)


def fence_from_items(items: list[MissionItem]) -> Fence:
    """Group fence items into zones; ValueError with the reason for a malformed list."""
    inc_p: list[FencePolygon] = []
    exc_p: list[FencePolygon] = []
    inc_c: list[FenceCircle] = []
    exc_c: list[FenceCircle] = []
    i = 0
    while i < len(items):
        it = items[i]
        if not (math.isfinite(it.latitude_deg) and math.isfinite(it.longitude_deg)) or not (
            -90 <= it.latitude_deg <= 90 and -180 <= it.longitude_deg <= 180
        ):
            raise ValueError(f"fence item {i}: latitude/longitude out of range")
        if it.command in (POLY_INCLUSION, POLY_EXCLUSION):
            n = int(it.params[0]) if math.isfinite(it.params[0]) else 0
            if n < 3:
                raise ValueError(f"fence item {i}: a polygon needs >= 3 vertices, says {n}")
            run = items[i : i + n]
            if len(run) < n or any(r.command != it.command for r in run):
                raise ValueError(f"fence item {i}: polygon of {n} vertices is cut short")
            poly = FencePolygon(tuple((r.latitude_deg, r.longitude_deg) for r in run))
            (inc_p if it.command == POLY_INCLUSION else exc_p).append(poly)
            i += n
            continue
        if it.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
            radius = it.params[0]
            if not (math.isfinite(radius) and radius > 0):
                raise ValueError(f"fence item {i}: circle radius {radius} m is not positive")
            circle = FenceCircle(it.latitude_deg, it.longitude_deg, float(radius))
            (inc_c if it.command == CIRCLE_INCLUSION else exc_c).append(circle)
        elif it.command != RETURN_POINT:
            raise ValueError(f"fence item {i}: command {it.command} is not a fence item")
        i += 1
    return Fence(tuple(inc_p), tuple(exc_p), tuple(inc_c), tuple(exc_c))


def items_from_fence(fence: Fence) -> tuple[MissionItem, ...]:
    """Fence items in the order inclusion polygons, exclusion polygons, circles."""
    out: list[MissionItem] = []

    def add(command: int, p1: float, lat: float, lon: float) -> None:
        out.append(MissionItem(len(out), command, FENCE_FRAME, (p1, 0.0, 0.0, 0.0), lat, lon, 0.0))

    for cmd, polys in ((POLY_INCLUSION, fence.inclusion_polygons),
                       (POLY_EXCLUSION, fence.exclusion_polygons)):
        for poly in polys:
            for lat, lon in poly.vertices_deg:
                add(cmd, float(len(poly.vertices_deg)), lat, lon)
    for cmd, circles in ((CIRCLE_INCLUSION, fence.inclusion_circles),
                         (CIRCLE_EXCLUSION, fence.exclusion_circles)):
        for c in circles:
            add(cmd, c.radius_m, c.latitude_deg, c.longitude_deg)
    return tuple(out)
