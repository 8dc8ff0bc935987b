"""The vehicle's parameters: every failsafe, limit and gain, with units, range and default.

Names follow ArduCopter where ArduCopter has the same thing (so MAVProxy and QGC users find
them), are at most 16 characters (the MAVLink PARAM_VALUE limit), and carry their unit in the
description. Values are persisted per vehicle (one JSON file per sysid) with an atomic write.

Units are SI throughout (m, m/s, m/s^2, m/s^3, s) where ArduPilot sometimes uses centimetres:
ArduPilot itself stores WPNAV_SPEED, WPNAV_ACCEL, WPNAV_ACCEL_C and WPNAV_RADIUS in cm/s,
cm/s^2 and cm (WPNAV_SPEED 1000 there is WPNAV_SPEED 10 here); WPNAV_JERK is m/s^3 in both.
The WPNAV_* defaults are ArduCopter 4.5's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from ecoswarm_common.durable import write_durably
from ecoswarm_common.guided import GUIDED_CARRY_ON_S
from firmware_sitl.gains import GainSet, load_gains


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    default: float
    minimum: float
    maximum: float
    description: str
    integer: bool = False


class ParamError(ValueError):
    """A parameter name or value that cannot be taken; the message says why."""


def _gain_specs(gains: GainSet) -> list[ParamSpec]:
    """Thesis table 4.2 gains as parameters (defaults: the `linie` set)."""
    rows = [
        ("POS_X_KP", gains.kp_x, "north position P gain (1/s^2), thesis K_px"),
        ("POS_X_KD", gains.kd_x, "north velocity D gain (1/s), thesis K_dx"),
        ("POS_Y_KP", gains.kp_y, "east position P gain (1/s^2), thesis K_py"),
        ("POS_Y_KD", gains.kd_y, "east velocity D gain (1/s), thesis K_dy"),
        ("POS_Z_KP", gains.kp_z, "altitude P gain (1/s^2), thesis K_pz"),
        ("POS_Z_KD", gains.kd_z, "climb-rate D gain (1/s), thesis K_dz"),
        ("ATT_RLL_KP", gains.kp_roll, "roll P gain (1/s^2), thesis K_pphi"),
        ("ATT_RLL_KD", gains.kd_roll, "roll-rate D gain (1/s), thesis K_dphi"),
        ("ATT_PIT_KP", gains.kp_pitch, "pitch P gain (1/s^2), thesis K_ptheta"),
        ("ATT_PIT_KD", gains.kd_pitch, "pitch-rate D gain (1/s), thesis K_dtheta"),
        ("ATT_YAW_KP", gains.kp_yaw, "yaw P gain (1/s^2), thesis K_ppsi"),
        ("ATT_YAW_KD", gains.kd_yaw, "yaw-rate D gain (1/s), thesis K_dpsi"),
    ]
    return [ParamSpec(n, v, 0.0, 1000.0, d) for n, v, d in rows]


def _specs() -> list[ParamSpec]:
    s = ParamSpec
    return [
        s("SYSID_THISMAV", 1, 1, 255, "MAVLink system id of this vehicle", integer=True),
        s("FRAME_CLASS", 1, 1, 1, "frame class: 1 quad (ArduCopter numbering; QGC reads it)",
          integer=True),
        s("FRAME_TYPE", 0, 0, 0, "frame type: 0 plus, thesis fig. 3.1", integer=True),
        s("ARMING_CHECK", 1, 0, 1, "1: refuse to arm unless GPS, battery, landed are ok",
          integer=True),
        # failsafes
        s("FS_GCS_ENABLE", 1, 0, 1, "GCS heartbeat loss failsafe: 0 off, 1 RTL (land if near "
          "home, disarm if landed)", integer=True),
        s("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "GCS heartbeat loss timeout (s)"),
        s("GUID_TIMEOUT", 3.0, 0.5, 60.0, "GUIDED setpoint staleness timeout before LOITER (s)"),
        s("GUID_CARRY_ON", GUIDED_CARRY_ON_S, 0.0, 3.0, "a stalled GUIDED trajectory stream is "
          "flown on along its last setpoint this long, then the vehicle brakes along its "
          "velocity within WPNAV_ACCEL and PSC_JERK_XY and holds where it stopped (s)"),
        s("PSC_JERK_XY", 5.0, 0.5, 50.0, "jerk limit of the stop on a stale GUIDED stream "
          "(m/s^3; ArduCopter's position-controller jerk, same default)"),
        s("BATT_CAPACITY", 3000, 100, 100000, "battery capacity (mAh)", integer=True),
        s("BATT_LOW_VOLT", 10.5, 0.0, 60.0, "battery low voltage, resting (V); 0 disables"),
        s("BATT_CRT_VOLT", 10.2, 0.0, 60.0, "battery critical voltage, resting (V); 0 disables"),
        s("BATT_LOW_MAH", 600, 0, 100000, "remaining capacity that is low (mAh); 0 disables",
          integer=True),
        s("BATT_CRT_MAH", 300, 0, 100000, "remaining capacity that is critical (mAh); 0 "
          "disables", integer=True),
        s("BATT_FS_LOW_ACT", 2, 0, 2, "battery low action: 0 none, 1 LAND, 2 RTL", integer=True),
        s("BATT_FS_CRT_ACT", 1, 0, 2, "battery critical action: 0 none, 1 LAND, 2 RTL",
          integer=True),
        s("BATT_ARM_VOLT", 11.0, 0.0, 60.0, "minimum resting voltage to arm (V)"),
        s("FENCE_ENABLE", 1, 0, 1, "geofence on", integer=True),
        s("FENCE_ALT_MAX", 100.0, 10.0, 1000.0, "fence ceiling above home (m)"),
        s("FENCE_RADIUS", 300.0, 30.0, 10000.0, "fence circle radius around home (m)"),
        s("FENCE_ACTION", 1, 0, 2, "fence breach action: 0 report only, 1 RTL, 2 LAND",
          integer=True),
        # navigation
        s("RTL_ALT_ADD", 20.0, 0.0, 300.0, "RTL climb above take-off altitude (m), thesis 5.3.2"),
        s("RTL_LOIT_TIME", 0.0, 0.0, 60.0, "hover over home before descending (s)"),
        s("WPNAV_SPEED", 10.0, 0.5, 20.0, "horizontal waypoint speed (m/s; ArduPilot: cm/s)"),
        s("WPNAV_SPEED_UP", 2.5, 0.2, 10.0, "climb speed in navigation (m/s)"),
        s("WPNAV_SPEED_DN", 1.5, 0.2, 10.0, "descent speed in navigation (m/s)"),
        s("WPNAV_ACCEL", 2.5, 0.5, 10.0, "navigation acceleration (m/s^2; ArduPilot: cm/s^2)"),
        s("WPNAV_ACCEL_C", 0.0, 0.0, 20.0, "cornering acceleration (m/s^2); 0: 2 x WPNAV_ACCEL"),
        s("WPNAV_JERK", 1.0, 1.0, 20.0, "navigation jerk (m/s^3), the S-curve's limit"),
        s("WPNAV_RADIUS", 2.0, 0.05, 10.0, "waypoint radius (m; ArduPilot: cm): corners are "
          "cut within it, a stop counts within it"),
        s("WP_STOP", 0, 0, 1, "1: stop at every waypoint on straight rest-to-rest legs (the "
          "thesis's AUTO); 0: ArduCopter S-curves that cut corners", integer=True),
        s("CIRCLE_RATE", 20.0, 1.0, 90.0, "NAV_LOITER_TURNS angular rate (deg/s)"),
        s("LAND_SPEED", 0.5, 0.2, 3.0, "final descent speed (m/s)"),
        s("LAND_SPEED_HIGH", 1.5, 0.2, 5.0, "descent speed above 10 m (m/s)"),
        s("PILOT_SPEED_UP", 2.5, 0.5, 10.0, "ALT_HOLD/LOITER full-stick climb rate (m/s)"),
        s("LOIT_SPEED", 5.0, 0.5, 20.0, "LOITER full-stick horizontal speed (m/s)"),
        s("ANGLE_MAX", 35.0, 5.0, 70.0, "maximum tilt (deg)"),
        # the whole command is limited (reference + PD + drag feed-forward): at 5 m/s² the drag
        # of a 14 m/s cruise (3.3 m/s²) left too little to follow a 4 m/s² reference; at 7 the
        # tilt limit binds first (g tan 35° = 6.9 m/s²), as ArduCopter limits by lean angle
        s("ACC_MAX_XY", 7.0, 0.5, 15.0, "maximum commanded horizontal acceleration, drag "
          "feed-forward included (m/s^2)"),
        s("TKOFF_ALT_MAX", 120.0, 1.0, 1000.0, "largest take-off altitude accepted (m)"),
        s("DISARM_DELAY", 2.0, 0.0, 127.0, "disarm after landing (s)"),
        s("SIM_GPS_DISABLE", 0, 0, 1, "simulation: 1 makes the GPS report no fix", integer=True),
        s("SIM_WIND_SPD", 0.0, 0.0, 40.0, "simulation: mean wind speed (m/s), as ArduPilot SITL"),
        s("SIM_WIND_DIR", 0.0, 0.0, 360.0, "simulation: direction the wind comes from (deg, "
          "clockwise from north), as ArduPilot SITL"),
        s("SIM_WIND_DIR_Z", 0.0, -90.0, 90.0, "simulation: wind elevation (deg, > 0 rising air)"),
        s("SIM_WIND_TURB", 0.0, 0.0, 10.0, "simulation: turbulence intensity (m/s, 1 sigma "
          "horizontal; seeded Gauss-Markov gusts, firmware_sitl/wind.py)"),
        s("CTL_FF_DRAG", 1, 0, 1, "feed forward the airframe's quadratic body drag at the "
          "reference (ground) velocity", integer=True),
        s("CTL_FF_LAG", 1, 0, 1, "feed forward the motor lag times the reference jerk",
          integer=True),
    ]


class ParameterStore:
    """Named float parameters with validation, change listeners and per-vehicle persistence."""

    def __init__(self, gains: GainSet | None = None, path: Path | None = None) -> None:
        specs = _specs() + _gain_specs(gains or load_gains("linie"))
        self._specs: dict[str, ParamSpec] = {sp.name: sp for sp in specs}
        for name in self._specs:
            if len(name) > 16:
                raise ParamError(f"parameter name {name!r} is longer than 16 characters")
        self._values: dict[str, float] = {sp.name: float(sp.default) for sp in specs}
        self._listeners: list[Callable[[str, float], None]] = []
        self._persisted: dict[str, float] = {}  # what the file holds: persisted sets only
        self.path = path
        if path is not None and path.exists():
            self._load(path)

    # -- access ----
    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self._values)

    def names(self) -> list[str]:
        """Names in a stable order (their index for PARAM_VALUE)."""
        return list(self._values)

    def items(self) -> Iterator[tuple[str, float]]:
        return iter(self._values.items())

    def index_of(self, name: str) -> int:
        return self.names().index(name)

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def on_change(self, listener: Callable[[str, float], None]) -> None:
        self._listeners.append(listener)

    # -- change ----
    def set(self, name: str, value: float, *, persist: bool = True) -> float:
        """Set a parameter after checking name, finiteness and range; returns the stored value."""
        spec = self.spec(name)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not a finite number")
        if not spec.minimum <= value <= spec.maximum:
            raise ParamError(
                f"{name}: {value:g} is outside [{spec.minimum:g}, {spec.maximum:g}]"
            )
        if spec.integer:
            value = float(round(value))
        self._values[name] = value
        for listener in self._listeners:
            listener(name, value)
        if persist:
            self._persisted[name] = value
            if self.path is not None:
                self.save(self.path)
        return value

    # -- persistence ----
    def save(self, path: Path) -> None:
        """Write the persisted values (not ``persist=False`` overrides), atomically and
        durably (as EEPROM: a power cut leaves the old set or the new one)."""
        changed = {n: v for n, v in self._persisted.items() if v != self._specs[n].default}
        path.parent.mkdir(parents=True, exist_ok=True)
        write_durably(path, json.dumps(changed, indent=1, sort_keys=True).encode())

    def _load(self, path: Path) -> None:
        try:
            stored = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ParamError(f"parameter file {path} is unreadable: {exc}") from exc
        for name, value in stored.items():
            if name in self._specs:
                self.set(name, value, persist=False)
                self._persisted[name] = self._values[name]
