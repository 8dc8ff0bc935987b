"""Checks a schema cannot express: the fence ceiling and the mission extent (GCS settings),
measured from the first waypoint (a collect mission without waypoints: its first sensor).

The rest (bounds, one sysid per vehicle) is the shared mission schema's
(``companion.mission.schema``).
"""

from __future__ import annotations

import math

from gcs.core.config import Settings
from gcs.core.errors import InvalidField
from gcs.schemas.mission import MissionIn


def check_mission(m: MissionIn, settings: Settings) -> None:
    ceiling = settings.fence_ceiling_m
    if m.altitude_m > ceiling:
        raise InvalidField(f"altitude_m {m.altitude_m:g} m is above the fence ceiling "
                           f"{ceiling:g} m", field="altitude_m")
    first = m.vehicles[0].waypoints[0] if m.vehicles[0].waypoints else m.sensors[0]
    extent = settings.max_mission_extent_m

    def far(lat: float, lon: float) -> bool:
        north = math.radians(lat - first.lat) * 6_371_000.0
        east = math.radians((lon - first.lon + 540.0) % 360.0 - 180.0) * 6_371_000.0 \
            * math.cos(math.radians(first.lat))
        return math.hypot(north, east) > extent

    for i, s in enumerate(m.sensors):
        if far(s.lat, s.lon):
            raise InvalidField(f"sensor {s.label(i)!r} more than {extent:g} m from the first "
                               "waypoint", field=f"sensors[{i}]")
    for i, o in enumerate(m.obstacles):
        pts = [o] if o.kind == "circle" else o.vertices
        if any(far(p.lat, p.lon) for p in pts):
            raise InvalidField(f"obstacle more than {extent:g} m from the first waypoint",
                               field=f"obstacles[{i}]")
    for i, v in enumerate(m.vehicles):
        for j, w in enumerate(v.waypoints):
            if far(w.lat, w.lon):
                raise InvalidField(f"waypoint more than {extent:g} m from the first waypoint",
                                   field=f"vehicles[{i}].waypoints[{j}]")
            if w.alt_m is not None and w.alt_m > ceiling:
                raise InvalidField(f"altitude {w.alt_m:g} m is above the fence ceiling "
                                   f"{ceiling:g} m", field=f"vehicles[{i}].waypoints[{j}].alt_m")
