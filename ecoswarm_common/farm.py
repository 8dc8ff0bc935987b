"""A farm's ground-sensor network (thesis ch. 1, fig. 1.2): the world the collection flies over.

One definition, read by the SITL (which collects while a vehicle is in range), the planner
(which chooses where to pass and how long to dwell) and the GCS (which shows the progress).

A sensor sits on the ground at (``lat_deg``, ``lon_deg``), at the altitude of the vehicles'
home. Its radio reaches ``range_m`` of *slant* distance: a vehicle flying ``h`` metres above the
sensor is in range inside the horizontal disk of radius ``sqrt(range_m² - h²)``
(``disk_radius_m``). In range, it uploads at ``link_rate_kb_s``, or, with ``falloff =
"linear"``, at a rate falling linearly with slant distance from ``link_rate_kb_s`` at the sensor
to ``edge_rate_fraction × link_rate_kb_s`` at the edge. It holds ``data_kb`` in all.

File (TOML or JSON), unknown keys refused at every level::

    name = "north field"
    [[sensors]]
    name = "S1"            # unique, 1-64 characters
    lat = 43.6045
    lon = 1.4440
    range_m = 50.0         # > 0, ≤ 2000
    data_kb = 400.0        # > 0
    link_rate_kb_s = 25.0  # > 0
    falloff = "none"       # or "linear"
    edge_rate_fraction = 0.2   # (0, 1], only with falloff = "linear"

``load_farm`` raises ``FarmError`` naming the sensor and the field; nothing is partly loaded.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Falloff = Literal["none", "linear"]
FALLOFFS: tuple[str, ...] = ("none", "linear")
MAX_RANGE_M = 2000.0  # a LoRa-class sensor radio at low altitude; beyond is a typo
MAX_SENSORS = 1000


class FarmError(ValueError):
    """A farm file or sensor that cannot be used; ``sensor`` and ``field`` name the cause."""

    def __init__(self, message: str, sensor: str | None = None, field: str | None = None):
        where = " ".join(p for p in (f"sensor {sensor!r}" if sensor else "",
                                     f"field {field!r}" if field else "") if p)
        super().__init__(f"{where}: {message}" if where else message)
        self.sensor, self.field, self.reason = sensor, field, message


@dataclass(frozen=True, slots=True)
class Sensor:
    """One ground sensor: WGS-84 position (deg), radio slant range (m), data (kB), rate (kB/s)."""

    name: str
    lat_deg: float
    lon_deg: float
    range_m: float
    data_kb: float
    link_rate_kb_s: float
    falloff: Falloff = "none"
    edge_rate_fraction: float = 1.0

    def __post_init__(self) -> None:
        validate_sensor(self)

    def rate_kb_s(self, slant_m: float) -> float:
        """Upload rate (kB/s) at slant distance ``slant_m`` (m) from the sensor; 0 out of range."""
        if not slant_m <= self.range_m:
            return 0.0
        if self.falloff == "none":
            return self.link_rate_kb_s
        frac = 1.0 - (1.0 - self.edge_rate_fraction) * (slant_m / self.range_m)
        return self.link_rate_kb_s * frac

    def disk_radius_m(self, height_m: float) -> float:
        """Horizontal radius (m) of the in-range disk at ``height_m`` above the sensor; 0 when
        the vehicle flies higher than the range."""
        return math.sqrt(max(self.range_m**2 - height_m**2, 0.0))

    def upload_time_s(self) -> float:
        """Seconds to upload all the data at the full link rate (a lower bound on the dwell)."""
        return self.data_kb / self.link_rate_kb_s


@dataclass(frozen=True, slots=True)
class Farm:
    """A named set of sensors with unique names."""

    name: str
    sensors: tuple[Sensor, ...]

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for s in self.sensors:
            if s.name in seen:
                raise FarmError("name used twice", s.name, "name")
            seen.add(s.name)
        if len(self.sensors) > MAX_SENSORS:
            raise FarmError(f"{len(self.sensors)} sensors, at most {MAX_SENSORS}",
                            field="sensors")

    def sensor(self, name: str) -> Sensor:
        for s in self.sensors:
            if s.name == name:
                return s
        raise FarmError("no such sensor", name)


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def validate_sensor(s: Sensor) -> None:
    """Raise FarmError naming the sensor and field unless every field is usable."""
    if not isinstance(s.name, str) or not 1 <= len(s.name) <= 64:
        raise FarmError("name must be 1-64 characters", str(s.name), "name")
    checks = (("lat", s.lat_deg, -90.0, 90.0), ("lon", s.lon_deg, -180.0, 180.0))
    for field, value, lo, hi in checks:
        if not _finite(value) or not lo <= value <= hi:
            raise FarmError(f"{value!r} is not in [{lo:g}, {hi:g}] degrees", s.name, field)
    for field, value in (("range_m", s.range_m), ("data_kb", s.data_kb),
                         ("link_rate_kb_s", s.link_rate_kb_s)):
        if not _finite(value) or value <= 0.0:
            raise FarmError(f"{value!r} must be a number > 0", s.name, field)
    if s.range_m > MAX_RANGE_M:
        raise FarmError(f"{s.range_m!r} m is more than {MAX_RANGE_M:g} m", s.name, "range_m")
    if s.falloff not in FALLOFFS:
        raise FarmError(f"{s.falloff!r} is not one of {', '.join(FALLOFFS)}", s.name, "falloff")
    if not _finite(s.edge_rate_fraction) or not 0.0 < s.edge_rate_fraction <= 1.0:
        raise FarmError(f"{s.edge_rate_fraction!r} is not in (0, 1]", s.name,
                        "edge_rate_fraction")


_SENSOR_KEYS = {"name": "name", "lat": "lat_deg", "lon": "lon_deg", "range_m": "range_m",
                "data_kb": "data_kb", "link_rate_kb_s": "link_rate_kb_s", "falloff": "falloff",
                "edge_rate_fraction": "edge_rate_fraction"}
_REQUIRED = ("name", "lat", "lon", "range_m", "data_kb", "link_rate_kb_s")


def sensor_from_mapping(raw: Mapping[str, Any], index: int) -> Sensor:
    """One ``[[sensors]]`` table as a Sensor; FarmError names the sensor (or its index)."""
    label = str(raw.get("name") or f"#{index + 1}") if isinstance(raw, Mapping) else f"#{index + 1}"
    if not isinstance(raw, Mapping):
        raise FarmError("is not a table", label)
    unknown = sorted(set(raw) - set(_SENSOR_KEYS))
    if unknown:
        raise FarmError(f"unknown key; known: {', '.join(_SENSOR_KEYS)}", label, unknown[0])
    for key in _REQUIRED:
        if key not in raw:
            raise FarmError("missing", label, key)
    return Sensor(**{_SENSOR_KEYS[k]: v for k, v in raw.items()})


def farm_from_mapping(raw: Mapping[str, Any]) -> Farm:
    """A parsed farm document as a Farm (see the module docstring for the schema)."""
    if not isinstance(raw, Mapping):
        raise FarmError("a farm is a table with name and [[sensors]]")
    unknown = sorted(set(raw) - {"name", "sensors"})
    if unknown:
        raise FarmError("unknown key; known: name, sensors", field=unknown[0])
    sensors = raw.get("sensors")
    if not isinstance(sensors, Sequence) or isinstance(sensors, str) or not sensors:
        raise FarmError("needs at least one [[sensors]] table", field="sensors")
    return Farm(str(raw.get("name", "farm")),
                tuple(sensor_from_mapping(s, i) for i, s in enumerate(sensors)))


def load_farm(path: str | Path) -> Farm:
    """Read a farm file (``.toml`` or ``.json``); FarmError names the file and the cause."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        raw = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FarmError(f"{p}: cannot read: {exc}") from exc
    try:
        return farm_from_mapping(raw)
    except FarmError as exc:
        raise FarmError(f"{exc.reason} (in {p})", exc.sensor, exc.field) from exc


def farm_to_mapping(farm: Farm) -> dict[str, Any]:
    """The farm as the file's document (JSON-serialisable), the inverse of farm_from_mapping."""
    inverse = {v: k for k, v in _SENSOR_KEYS.items()}
    return {"name": farm.name,
            "sensors": [{inverse[f]: getattr(s, f) for f in inverse} for s in farm.sensors]}


@dataclass(slots=True)
class SensorProgress:
    """How much of one sensor's data has been uploaded (kB), and by which vehicles."""

    sensor: Sensor
    collected_kb: float = 0.0
    by_sysid_kb: dict[int, float] | None = None

    @property
    def remaining_kb(self) -> float:
        return max(self.sensor.data_kb - self.collected_kb, 0.0)

    @property
    def complete(self) -> bool:
        return self.remaining_kb <= 1e-9 * self.sensor.data_kb


def collect(progress: Sequence[SensorProgress], slant_m: Sequence[float], dt_s: float,
            sysid: int) -> float:
    """Advance every sensor's upload by ``dt_s`` seconds of vehicle ``sysid`` at the given slant
    distances (m, one per sensor, same order); returns the kB collected in this step. Each
    vehicle in range has its own link at the sensor's rate; a sensor never gives more than
    it holds (the vehicle stepped first takes what is left)."""
    got = 0.0
    for prog, d in zip(progress, slant_m, strict=True):
        if prog.complete:
            continue
        kb = min(prog.sensor.rate_kb_s(d) * dt_s, prog.remaining_kb)
        if kb > 0.0:
            prog.collected_kb += kb
            if prog.by_sysid_kb is None:
                prog.by_sysid_kb = {}
            prog.by_sysid_kb[sysid] = prog.by_sysid_kb.get(sysid, 0.0) + kb
            got += kb
    return got
