"""QGroundControl ``.plan`` files (JSON: mission.items, geoFence, rallyPoints,
plannedHomePosition [lat, lon, alt AMSL]).

Exclusion polygons and circles of the geofence become obstacles; inclusion zones and rally
points are not part of an ecoswarm mission and are reported in the warnings. Our own export
adds an ``ecoswarm`` object (planner, limits, safety, separation, ...: what mission items
cannot say) that other tools ignore and our import reads back, so export → import is lossless.
"""

from __future__ import annotations

import json
import math

from gcs.core.errors import InvalidField
from gcs.missions.items import (
    NAV_TAKEOFF,
    RawItem,
    items_to_waypoints,
    obstacle_ring,
    vehicle_items,
)

# the mission's fields mission items cannot carry, kept in a key QGC and MAVSDK ignore
OPTIONS_KEY = "ecoswarm"
OPTION_FIELDS = ("name", "planner", "limits", "safety_distance_m", "clearance", "separation_m",
                 "setpoint_rate_hz", "allocation", "dt_s", "sensors")


def _num(x: object) -> float:
    """QGC writes unset params as null (NaN)."""
    if x is None:
        return math.nan
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise TypeError
    return float(x)


def _finite(x: object) -> bool:
    """A JSON number that is a finite float (a 400-digit integer is not: float() overflows)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _list(x: object, where: str) -> list:
    """An optional JSON list (null or missing: empty)."""
    if x is None:
        return []
    if not isinstance(x, list):
        raise InvalidField(f"{where} must be a list", field=where)
    return x


def _latlon(p: object, where: str) -> dict:
    ok = isinstance(p, list) and len(p) >= 2 and all(_finite(c) for c in p[:2])
    if not ok or not (-90 <= p[0] <= 90 and -180 <= p[1] <= 180):  # type: ignore[index]
        raise InvalidField(f"{where}: expected [latitude, longitude] in range, got {p!r}",
                           field=where)
    return {"lat": float(p[0]), "lon": float(p[1])}  # type: ignore[index]


def _fence(fence: object, warnings: list[str]) -> list[dict]:
    if fence is None:
        return []
    if not isinstance(fence, dict):
        raise InvalidField("geoFence must be an object", field="geoFence")
    obstacles = []
    for i, poly in enumerate(_list(fence.get("polygons"), "geoFence.polygons")):
        where = f"geoFence.polygons[{i}]"
        if not isinstance(poly, dict) or not isinstance(poly.get("polygon"), list):
            raise InvalidField(f"{where}: expected an object with 'polygon'", field=where)
        vertices = [_latlon(p, f"{where}.polygon[{j}]") for j, p in enumerate(poly["polygon"])]
        if poly.get("inclusion", True):
            warnings.append(f"{where}: inclusion zone not imported (the vehicle's fence)")
        elif len(vertices) < 3:
            raise InvalidField(f"{where}: a polygon needs 3 vertices", field=where)
        else:
            obstacles.append({"kind": "polygon", "vertices": vertices})
    for i, c in enumerate(_list(fence.get("circles"), "geoFence.circles")):
        where = f"geoFence.circles[{i}]"
        circle = c.get("circle") if isinstance(c, dict) else None
        if not isinstance(circle, dict):
            raise InvalidField(f"{where}: expected an object with 'circle'", field=where)
        centre = _latlon(circle.get("center"), f"{where}.circle.center")
        radius = circle.get("radius")
        if not _finite(radius) or not 0 < radius <= 5000:
            raise InvalidField(f"{where}: radius must be in (0, 5000] m", field=f"{where}.radius")
        if c.get("inclusion", True):
            warnings.append(f"{where}: inclusion zone not imported (the vehicle's fence)")
        else:
            obstacles.append({"kind": "circle", **centre, "radius_m": float(radius)})
    return obstacles


def parse_plan(text: str, drop_unsupported: bool = False) -> dict:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidField(f"not valid JSON: {exc}", field="content") from None
    except RecursionError:
        raise InvalidField("not valid JSON: nested too deeply", field="content") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise InvalidField("not a QGC plan: fileType must be 'Plan'", field="fileType")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise InvalidField("missing mission.items", field="mission.items")
    home = None
    php = mission.get("plannedHomePosition")
    if php is not None:
        ll = _latlon(php, "mission.plannedHomePosition")
        alt = php[2] if len(php) > 2 and php[2] is not None else 0.0
        if not _finite(alt):
            raise InvalidField(f"mission.plannedHomePosition: altitude {alt!r} is not a finite "
                               "number", field="mission.plannedHomePosition")
        home = (ll["lat"], ll["lon"], float(alt))
    warnings: list[str] = []
    rows: list[RawItem] = []
    for i, it in enumerate(mission["items"]):
        where = f"mission.items[{i}]"
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type")) if isinstance(it, dict) else it
            raise InvalidField(f"{where}: {kind!r} items (surveys, corridors) are not supported",
                               field=f"{where}.type")
        params = it.get("params")
        try:
            cmd, frame = int(it["command"]), int(it.get("frame", 3))
            if not isinstance(params, list) or len(params) != 7:
                raise TypeError
            vals = [_num(p) for p in params]
        except (KeyError, TypeError, ValueError, OverflowError):
            raise InvalidField(f"{where}: needs 'command' and 7 'params'",
                               field=f"{where}.params") from None
        lat, lon, alt = (0.0 if math.isnan(v) else v for v in vals[4:7])
        if cmd == NAV_TAKEOFF and _finite(it.get("Altitude")):
            alt = float(it["Altitude"])
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise InvalidField(f"{where}: latitude {lat} / longitude {lon} out of range",
                               field=f"{where}.params")
        rows.append(RawItem(where, cmd, frame, vals[:4], lat, lon, alt))
    obstacles = _fence(doc.get("geoFence"), warnings)
    rally_doc = doc.get("rallyPoints") or {}
    if not isinstance(rally_doc, dict):
        raise InvalidField("rallyPoints must be an object", field="rallyPoints")
    rally = _list(rally_doc.get("points"), "rallyPoints.points")
    if rally:
        warnings.append(f"rallyPoints: {len(rally)} rally points not imported")
    imported = items_to_waypoints(rows, home, drop_unsupported)
    return {"waypoints": imported.waypoints, "altitude_m": imported.altitude_m,
            "speed_m_s": imported.speed_m_s, "finish": imported.finish,
            "warnings": warnings + imported.warnings, "home": home, "obstacles": obstacles,
            "options": _options(doc.get(OPTIONS_KEY))}


def _options(block: object) -> dict:
    """The ecoswarm options an exported file carries (what mission items cannot say)."""
    if not isinstance(block, dict) or not isinstance(block.get("mission"), dict):
        return {}
    return {k: v for k, v in block["mission"].items() if k in OPTION_FIELDS}


def export_plan(body: dict, sysid: int, home: tuple[float, float, float]) -> str:
    items = []
    for seq, it in enumerate(vehicle_items(body, sysid, home)[1:], start=1):
        params = [*it.params, it.lat, it.lon, it.alt]
        frame = 2 if it.frame == 2 else 3
        items.append({"type": "SimpleItem", "command": it.command, "frame": frame,
                      "doJumpId": seq, "autoContinue": True, "AltitudeMode": 1,
                      "Altitude": it.alt, "AMSLAltAboveTerrain": None,
                      "params": [None if isinstance(p, float) and math.isnan(p) else p
                                 for p in params]})
    polygons, circles = [], []
    for o in body.get("obstacles", []):
        if o["kind"] in ("polygon", "box"):
            polygons.append({"inclusion": False, "version": 1,
                             "polygon": [list(p) for p in obstacle_ring(o)]})
        else:
            circles.append({"inclusion": False, "version": 1,
                            "circle": {"center": [o["lat"], o["lon"]], "radius": o["radius_m"]}})
    doc = {"fileType": "Plan", "groundStation": "ecoswarm", "version": 1,
           "geoFence": {"version": 2, "polygons": polygons, "circles": circles},
           "rallyPoints": {"version": 2, "points": []},
           "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2,
                       "cruiseSpeed": 15, "hoverSpeed": body["limits"]["v_max_m_s"],
                       "globalPlanAltitudeMode": 1, "items": items,
                       "plannedHomePosition": list(home)}}
    doc[OPTIONS_KEY] = {"version": 1, "mission": {
        k: body[k] for k in OPTION_FIELDS if k in body}}
    return json.dumps(doc, indent=4)
