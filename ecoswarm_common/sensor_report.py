"""Collected volume per sensor over MAVLink: NAMED_VALUE_FLOAT names, and their fold.

The SITL reports each farm sensor (by its index in the farm file, 0-based) with three
NAMED_VALUE_FLOAT values, kB as float32 (docs/sitl.md, "Farm"):

- ``SD_<i>``: the sensor's data volume (kB);
- ``SC_<i>``: collected so far from it in total, by every vehicle of the SITL process (kB);
- ``SV_<i>``: collected from it by the reporting vehicle (kB).

Names fit the message's 10 characters up to index 999 (``farm.MAX_SENSORS`` is 1000). One
grammar for the three readers: the SITL's encoder, the companion's and the GCS's telemetry.
"""

from __future__ import annotations

import math
import re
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
        return max(self.data_kb - self.collected_kb, 0.0)

    def as_dict(self) -> dict:
        return {"index": self.index, "data_kb": self.data_kb,
                "collected_kb": self.collected_kb, "remaining_kb": self.remaining_kb,
                "by_vehicle_kb": self.by_vehicle_kb}


class SensorReports:
    """The latest report of every sensor one vehicle has talked about, by index."""

    def __init__(self) -> None:
        self.by_index: dict[int, SensorReport] = {}

    def fold(self, name: str | bytes, value: float) -> bool:
        """Take one NAMED_VALUE_FLOAT; True when it was a sensor report (finite, ≥ 0)."""
        parsed = parse_name(name)
        if parsed is None or not math.isfinite(value) or value < 0.0:
            return False
        kind, index = parsed
        old = self.by_index.get(index) or SensorReport(index)
        fields = {f: getattr(old, f) for f in KINDS.values()}
        fields[KINDS[kind]] = float(value)
        self.by_index[index] = SensorReport(index, **fields)
        return True

    def rows(self) -> list[dict]:
        """Every reported sensor as a dict, by index."""
        return [self.by_index[i].as_dict() for i in sorted(self.by_index)]
