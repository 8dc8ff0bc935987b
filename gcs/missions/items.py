"""A mission as MAVLink mission items (ArduPilot layout: seq 0 = home), shared by the
.waypoints/.plan exporters and the plain-MAVLink execution path; and the common import step
from items back to waypoints, speed and finish.

Round trip: what ``vehicle_items`` writes, ``items_to_waypoints`` reads back as the same
mission — the speed (DO_CHANGE_SPEED, ground speed = ``limits.v_max_m_s``), the take-off
altitude, each waypoint's altitude, and the finish (RTL; LAND at the last waypoint is
``finish="land"``, not one more waypoint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.core.errors import InvalidField
from gcs.telemetry.commands import MissionItem

NAV_WAYPOINT, NAV_TAKEOFF, NAV_RTL, NAV_LAND = 16, 22, 20, 21
DO_JUMP, DO_CHANGE_SPEED = 177, 178
SPEED_AIR, SPEED_GROUND = 0, 1  # DO_CHANGE_SPEED param1; 2/3 are climb/descent speeds
SAME_PLACE_DEG = 1e-7  # ~1 cm: a LAND this close to the last waypoint lands there
REL, ABS, TERRAIN = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL,
                     M.MAV_FRAME_GLOBAL_TERRAIN_ALT)
REL_FRAMES = {REL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
ABS_FRAMES = {ABS, M.MAV_FRAME_GLOBAL_INT}
MISSION_FRAMES = {M.MAV_FRAME_MISSION, *REL_FRAMES, *ABS_FRAMES}


def command_name(cmd: int) -> str:
    entry = M.enums["MAV_CMD"].get(cmd)
    return entry.name.removeprefix("MAV_CMD_") if entry else f"command {cmd}"


def vehicle_items(body: dict, sysid: int, home: tuple[float, float, float]) -> list[MissionItem]:
    """Mission items for one vehicle: home, take-off, speed, waypoints, finish (relative alt)."""
    vehicle = next((v for v in body["vehicles"] if v["sysid"] == sysid), None)
    if vehicle is None:
        raise InvalidField(f"the mission has no vehicle with sysid {sysid}", field="sysid")
    lat0, lon0, alt0 = home
    items = [MissionItem(NAV_WAYPOINT, lat0, lon0, alt0, frame=M.MAV_FRAME_GLOBAL_INT),
             MissionItem(NAV_TAKEOFF, 0.0, 0.0, float(body["altitude_m"])),
             MissionItem(DO_CHANGE_SPEED, params=(1.0, float(body["limits"]["v_max_m_s"]), -1, 0),
                         frame=M.MAV_FRAME_MISSION)]
    items += [MissionItem(NAV_WAYPOINT, w["lat"], w["lon"], _alt(body, w))
              for w in vehicle["waypoints"]]
    if body["finish"] == "rtl":
        items.append(MissionItem(NAV_RTL))  # relative frame: some autopilots refuse frame 2
    elif body["finish"] == "land":
        items.append(MissionItem(NAV_LAND, *_last(vehicle), 0.0))
    return items


def obstacle_ring(o: dict) -> list[tuple[float, float]]:
    """A polygon's vertices (lat, lon); a box's as the rectangle it stands for (the planners
    keep out of the axis-aligned box around a polygon too, so the keep-out is the same)."""
    pts = [(v["lat"], v["lon"]) for v in o["vertices"]]
    if o["kind"] == "polygon":
        return pts
    lats, lons = [p[0] for p in pts], [p[1] for p in pts]
    s, n, w, e = min(lats), max(lats), min(lons), max(lons)
    return [(s, w), (s, e), (n, e), (n, w)]


def _alt(body: dict, w: dict) -> float:
    return float(w["alt_m"] if w.get("alt_m") is not None else body["altitude_m"])


def _last(vehicle: dict) -> tuple[float, float]:
    w = vehicle["waypoints"][-1]
    return w["lat"], w["lon"]


@dataclass
class RawItem:
    """A mission item as read from a file; ``where`` names it in error messages."""

    where: str
    command: int
    frame: int
    params: list[float]  # p1..p4 (NaN allowed: "unset")
    lat: float
    lon: float
    alt: float


@dataclass
class Imported:
    waypoints: list[dict] = field(default_factory=list)
    altitude_m: float | None = None
    speed_m_s: float | None = None  # the first DO_CHANGE_SPEED (horizontal)
    finish: str = "hold"
    warnings: list[str] = field(default_factory=list)


def _finite(x: float) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def items_to_waypoints(items: list[RawItem], home: tuple[float, float, float] | None,
                       drop_unsupported: bool) -> Imported:
    """Fold mission items into waypoints. DO_JUMP with a finite repeat count is unrolled;
    lat/lon 0 means "here" and altitude 0 "keep" (ArduPilot); what has no meaning for an
    ecoswarm mission is refused, or dropped with a warning when ``drop_unsupported``."""
    out = Imported()
    seq = _unroll_jumps(items, out)
    here: tuple[float, float, float] | None = (home[0], home[1], 0.0) if home else None
    for it in seq:
        if it.command == NAV_RTL:
            out.finish = "rtl"
            break
        if it.frame == TERRAIN or it.frame not in MISSION_FRAMES:
            raise InvalidField(f"{it.where}: frame {it.frame} is not supported (use relative "
                               "or absolute altitude)", field=f"{it.where}.frame")
        if it.command in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND):
            if not all(_finite(x) for x in (it.lat, it.lon, it.alt)):
                raise InvalidField(f"{it.where}: latitude/longitude/altitude must be numbers",
                                   field=f"{it.where}.params")
            alt = it.alt
            if it.frame in ABS_FRAMES and alt != 0.0:
                if home is None:
                    raise InvalidField(f"{it.where}: absolute altitude but no home altitude",
                                       field=f"{it.where}.frame")
                alt -= home[2]
            here_ll = (it.lat, it.lon) if (it.lat, it.lon) != (0.0, 0.0) else \
                (here[:2] if here else None)
            if alt == 0.0 and here is not None and it.command != NAV_LAND:
                alt = here[2]
            if it.command == NAV_TAKEOFF:
                out.altitude_m = alt
                here = (*(here_ll or (0.0, 0.0)), alt) if here_ll else here
                continue
            if it.command == NAV_LAND:
                out.finish = "land"
                last = out.waypoints[-1] if out.waypoints else None
                if (it.lat, it.lon) != (0.0, 0.0) and not (
                        last and abs(last["lat"] - it.lat) < SAME_PLACE_DEG
                        and abs(last["lon"] - it.lon) < SAME_PLACE_DEG):
                    out.waypoints.append({"lat": it.lat, "lon": it.lon,
                                          "alt_m": here[2] if here else alt})
                break
            if here_ll is None:
                raise InvalidField(f"{it.where}: waypoint at 'current position' with no "
                                   "position before it", field=f"{it.where}.params")
            if _finite(it.params[0]) and it.params[0] > 0:
                out.warnings.append(f"{it.where}: hold time {it.params[0]:g} s not kept")
            wp = {"lat": here_ll[0], "lon": here_ll[1], "alt_m": alt}
            if out.waypoints and out.waypoints[-1] == wp:
                out.warnings.append(f"{it.where}: same place as the previous waypoint, merged")
            elif alt <= 0.0:
                raise InvalidField(f"{it.where}: altitude {alt:g} m is not above home",
                                   field=f"{it.where}.alt")
            else:
                out.waypoints.append(wp)
            here = (here_ll[0], here_ll[1], alt)
            continue
        if it.command == DO_CHANGE_SPEED:
            _speed(it, out)
            continue
        text = f"{it.where}: {command_name(it.command)} ({it.command}) cannot be flown by an " \
               "ecoswarm mission"
        if not drop_unsupported:
            raise InvalidField(text + "; import again with drop_unsupported to leave it out",
                               field=f"{it.where}.command")
        out.warnings.append(text + ": left out")
    return out


def _speed(it: RawItem, out: Imported) -> None:
    """DO_CHANGE_SPEED: param1 speed type, param2 speed (m/s, -1 = no change)."""
    kind, speed = it.params[0], it.params[1]
    if not _finite(speed) or speed <= 0:
        return
    if _finite(kind) and int(kind) not in (SPEED_AIR, SPEED_GROUND):
        out.warnings.append(f"{it.where}: climb/descent speed {speed:g} m/s not kept")
    elif out.speed_m_s is None:
        out.speed_m_s = float(speed)
    elif speed != out.speed_m_s:
        out.warnings.append(f"{it.where}: speed change to {speed:g} m/s not kept (the mission "
                            f"flies at one speed limit, {out.speed_m_s:g} m/s)")


def _unroll_jumps(items: list[RawItem], out: Imported, limit: int = 2000) -> list[RawItem]:
    """Follow DO_JUMP (param1 = target mission seq, home = 0; param2 = repeat count)."""
    counts: dict[int, int] = {}
    seq: list[RawItem] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command != DO_JUMP:
            seq.append(it)
            i += 1
        else:
            target, repeat = it.params[0], it.params[1]
            if not (_finite(target) and _finite(repeat)) or repeat < 0:
                raise InvalidField(f"{it.where}: DO_JUMP repeating forever cannot be planned",
                                   field=f"{it.where}.params")
            done = counts.get(i, 0)
            index = int(target) - 1  # mission seq (home = 0) -> index into items
            if done < repeat and 0 <= index < len(items):
                counts[i] = done + 1
                i = index
                out.warnings.append(f"{it.where}: DO_JUMP unrolled")
            else:
                i += 1
        if len(seq) > limit:
            raise InvalidField("mission: DO_JUMP loops expand to too many items", field="mission")
    return seq
