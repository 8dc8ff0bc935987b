"""Controller gains, thesis table 4.2, loaded and validated from ``gains.toml``."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

GAINS_FILE = Path(__file__).with_name("gains.toml")


@dataclass(frozen=True, slots=True)
class GainSet:
    """PD gains of the cascade: kp in 1/s^2, kd in 1/s (they command accelerations)."""

    kp_x: float
    kd_x: float
    kp_y: float
    kd_y: float
    kp_z: float
    kd_z: float
    kp_roll: float
    kd_roll: float
    kp_pitch: float
    kd_pitch: float
    kp_yaw: float
    kd_yaw: float


def load_gains(name: str, path: Path = GAINS_FILE) -> GainSet:
    """Load gain set ``name`` ("linie" or "spirala"); every field required, finite, >= 0."""
    with path.open("rb") as f:
        table = tomllib.load(f)
    if name not in table:
        raise KeyError(f"gain set {name!r} not in {path} (have: {', '.join(table)})")
    raw = table[name]
    names = {f.name for f in fields(GainSet)}
    missing, extra = names - raw.keys(), raw.keys() - names
    if missing or extra:
        raise ValueError(f"gain set {name!r}: missing {sorted(missing)}, unknown {sorted(extra)}")
    for key, value in raw.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ValueError(f"gain set {name!r}: {key} = {value!r} must be a finite number >= 0")
    return GainSet(**{k: float(v) for k, v in raw.items()})
