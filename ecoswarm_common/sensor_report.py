"""Collected volume per sensor over MAVLink: NAMED_VALUE_FLOAT names, and their fold.

The SITL reports each farm sensor (by its index in the farm file, 0-based) with three
NAMED_VALUE_FLOAT values, kB as float32 (docs/sitl.md, "Farm"):

- ``SD_<i>``: the sensor's data volume (kB);
- ``SC_<i>``: collected so far from it in total, by every vehicle of the SITL process (kB);
- ``SV_<i>``: collected from it by the reporting vehicle (kB).

Readers keep 3 decimals (1 byte); more digits are only the float32's binary expansion.

Names fit the message's 10 characters up to index 999 (``farm.MAX_SENSORS`` is 1000). One
grammar for the three readers: the SITL's encoder, the companion's and the GCS's telemetry.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

KINDS = {"D": "data_kb", "C": "collected_kb", "V": "by_vehicle_kb"}
_NAME = re.compile(r"S([DCV])_(\d{1,3})")
MAX_INDEX = 999


def report_name(kind: str, index: int) -> str:
    """The NAMED_VALUE_FLOAT name of ``kind`` (D, C or V) for sensor ``index``."""
    if kind not in KINDS or not 0 <= index <= MAX_INDEX:
        raise ValueError(f"no report name for kind {kind!r}, sensor index {index}")
    return f"S{kind}_{index}"


def parse_name(name: str | bytes) -> tuple[str, int] | None:
    """(kind, sensor index) of a report name; None for any other NAMED_VALUE_FLOAT."""
    if isinstance(name, bytes):
        name = name.decode("ascii", errors="replace")
    m = _NAME.fullmatch(name.rstrip("\x00"))
    return (m.group(1), int(m.group(2))) if m else None


@dataclass(frozen=True, slots=True)
class SensorReport:
    """What one vehicle last reported about one sensor (kB; None: not heard yet)."""

    index: int
    data_kb: float | None = None
    collected_kb: float | None = None
    by_vehicle_kb: float | None = None

    @property
    def remaining_kb(self) -> float | None:
        if self.data_kb is None or self.collected_kb is None:
            return None
        return round(max(self.data_kb - self.collected_kb, 0.0), 3)

    def as_dict(self) -> dict:
        return {"index": self.index, "data_kb": self.data_kb,
                "collected_kb": self.collected_kb, "remaining_kb": self.remaining_kb,
                "by_vehicle_kb": self.by_vehicle_kb}


class SensorReports:
    """The latest report of every sensor one vehicle has talked about, by index."""

    def __init__(self) -> None:
        self.by_index: dict[int, SensorReport] = {}
        self._version = 0  # counts the folds that changed something
        self._rows: tuple[int, list[dict]] = (-1, [])  # rows() as of a version

    def fold(self, name: str | bytes, value: float) -> bool:
        """Take one NAMED_VALUE_FLOAT; True when it was a sensor report (finite, ≥ 0)."""
        parsed = parse_name(name)
        if parsed is None or not math.isfinite(value) or value < 0.0:
            return False
        kind, index = parsed
        value = round(float(value), 3)  # 1 byte: the rest is the float32's binary expansion
        old = self.by_index.get(index) or SensorReport(index)
        if getattr(old, KINDS[kind]) == value:
            return True  # the round robin repeats what is known: nothing to rebuild
        fields = {f: getattr(old, f) for f in KINDS.values()}
        fields[KINDS[kind]] = value
        self.by_index[index] = SensorReport(index, **fields)
        self._version += 1
        return True

    def reports(self) -> list[SensorReport]:
        """Every reported sensor, by index (a copy: safe while another thread folds)."""
        snapshot = dict(self.by_index)  # one C-level copy under the GIL
        return [snapshot[i] for i in sorted(snapshot)]

    def rows(self) -> list[dict]:
        """Every reported sensor as a dict, by index (built again only after a change; the
        snapshots of a vehicle share the list, so do not modify it)."""
        version, rows = self._rows
        now = self._version  # read first: a fold meanwhile (another thread) leaves it stale
        if version != now:
            rows = [r.as_dict() for r in self.reports()]
            self._rows = (now, rows)
        return rows


def farm_progress(by_sysid: Mapping[int, SensorReports]) -> dict:
    """Every vehicle's reports as one view: per sensor the largest total any vehicle reported
    (vehicles of one SITL process report the same shared total; the largest is the newest),
    what each vehicle says it collected, and the sums over the sensors whose data are known."""
    merged: dict[int, dict] = {}
    for sysid in sorted(by_sysid):
        for r in by_sysid[sysid].reports():
            i = r.index
            row = merged.setdefault(i, {"index": i, "data_kb": None, "collected_kb": None,
                                        "remaining_kb": None, "by_sysid_kb": {}})
            if r.data_kb is not None:
                row["data_kb"] = r.data_kb
            if r.collected_kb is not None:
                row["collected_kb"] = max(row["collected_kb"] or 0.0, r.collected_kb)
            if r.by_vehicle_kb is not None:
                row["by_sysid_kb"][str(sysid)] = r.by_vehicle_kb
    sensors = [merged[i] for i in sorted(merged)]
    data = collected = 0.0
    complete = 0
    for row in sensors:
        if row["data_kb"] is None:
            continue
        got = min(row["collected_kb"] or 0.0, row["data_kb"])
        row["remaining_kb"] = round(row["data_kb"] - got, 3)
        data, collected = data + row["data_kb"], collected + got
        complete += row["remaining_kb"] <= 1e-9 * row["data_kb"]
    return {"sensors": sensors, "data_kb": round(data, 3), "collected_kb": round(collected, 3),
            "complete": complete, "fraction": collected / data if data > 0 else None}
