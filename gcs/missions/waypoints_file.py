"""QGC WPL 110 ``.waypoints`` files (tab separated; seq 0 = home, AMSL).

Columns: seq, current, frame, command, p1, p2, p3, p4, lat, lon, alt, autocontinue.
The format has no place for obstacles (a fence is a separate upload) nor for the planner's
options: export the .plan for those.
"""

from __future__ import annotations

import math

from gcs.core.errors import InvalidField
from gcs.missions.items import ABS_FRAMES, RawItem, items_to_waypoints, vehicle_items

HEADER = "QGC WPL 110"


def parse_waypoints(text: str, drop_unsupported: bool = False) -> dict:
    lines = [ln for ln in text.replace("\r\n", "\n").split("\n") if ln.strip()]
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise InvalidField("not a QGC WPL file: the first line must be 'QGC WPL 110'",
                           field="content")
    if lines[0].split()[-1] != "110":
        raise InvalidField(f"unsupported version {lines[0].strip()!r} (only QGC WPL 110)",
                           field="content")
    rows: list[RawItem] = []
    home = None
    for n, line in enumerate(lines[1:], start=2):
        cols = line.strip().split("\t") if "\t" in line else line.split()
        where = f"line {n}"
        if len(cols) != 12:
            raise InvalidField(f"{where}: expected 12 columns, found {len(cols)}",
                               field=f"{where}")
        try:
            seq, _cur, frame, cmd = (int(c) for c in cols[:4])
            vals = [float(c) for c in cols[4:11]]
        except ValueError:
            raise InvalidField(f"{where}: a column is not a number", field=where) from None
        if not all(math.isfinite(v) for v in vals[4:7]):
            raise InvalidField(f"{where}: latitude/longitude/altitude must be finite",
                               field=where)
        lat, lon, alt = vals[4:7]
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise InvalidField(f"{where}: latitude {lat} / longitude {lon} out of range",
                               field=f"{where}.lat")
        if seq != n - 2:
            raise InvalidField(f"{where}: sequence number {seq} out of order", field=where)
        if seq == 0:
            home = (lat, lon, alt)
            continue
        rows.append(RawItem(f"item {seq}", cmd, frame, vals[:4], lat, lon, alt))
    imported = items_to_waypoints(rows, home, drop_unsupported)
    if not imported.waypoints:
        raise InvalidField("the file has no waypoint to fly", field="content")
    return {"waypoints": imported.waypoints, "altitude_m": imported.altitude_m,
            "speed_m_s": imported.speed_m_s, "finish": imported.finish,
            "warnings": imported.warnings, "home": home, "obstacles": [], "options": {}}


def export_waypoints(body: dict, sysid: int, home: tuple[float, float, float]) -> str:
    lines = [HEADER]
    for seq, it in enumerate(vehicle_items(body, sysid, home)):
        frame = 0 if it.frame in ABS_FRAMES or seq == 0 else (2 if it.frame == 2 else 3)
        vals = [*it.params, it.lat, it.lon, it.alt]
        lines.append("\t".join([str(seq), "1" if seq == 0 else "0", str(frame), str(it.command),
                                *(f"{v:.8f}" if i in (4, 5) else f"{v:.6f}"
                                  for i, v in enumerate(vals)), str(it.autocontinue)]))
    return "\n".join(lines) + "\n"
