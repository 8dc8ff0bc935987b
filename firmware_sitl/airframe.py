"""The declarative airframe: ``airframes/f450.toml`` loaded into validated frozen dataclasses.

Every key is required (no silent defaults); derived constants (k_F, omega_max, hover thrust) are
computed here once, with the equations they come from.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

AIRFRAME_DIR = Path(__file__).with_name("airframes")
GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True, slots=True)
class Frame:
    mass_kg: float
    arm_length_m: float
    inertia_xx_kg_m2: float
    inertia_yy_kg_m2: float
    inertia_zz_kg_m2: float


@dataclass(frozen=True, slots=True)
class Rotor:
    max_speed_rpm: float
    max_total_thrust_n: float
    min_speed_rpm: float
    torque_to_thrust_m: float
    diameter_m: float
    time_constant_s: float
    spin_direction: tuple[int, int, int, int]

    @property
    def max_speed_rad_s(self) -> float:
        return self.max_speed_rpm * 2.0 * math.pi / 60.0

    @property
    def min_speed_rad_s(self) -> float:
        return self.min_speed_rpm * 2.0 * math.pi / 60.0

    @property
    def thrust_coefficient_n_s2(self) -> float:
        """k_F in T = k_F omega^2 (N s^2 / rad^2), from table 4.1's 30.8 N at 7200 RPM."""
        return self.max_total_thrust_n / 4.0 / self.max_speed_rad_s**2

    @property
    def torque_coefficient_nm_s2(self) -> float:
        """k_M in Q = k_M omega^2 (N m s^2 / rad^2)."""
        return self.torque_to_thrust_m * self.thrust_coefficient_n_s2

    @property
    def disk_area_m2(self) -> float:
        return math.pi * (self.diameter_m / 2.0) ** 2


@dataclass(frozen=True, slots=True)
class Power:
    figure_of_merit: float
    motor_esc_efficiency: float
    avionics_power_w: float
    air_density_kg_m3: float


@dataclass(frozen=True, slots=True)
class Aero:
    """Forward-flight aerodynamics (firmware_sitl.aero): induced-power factor and body drag."""

    induced_power_factor: float  # kappa, induced power over the ideal momentum-theory value
    drag_area_front_m2: float  # C_d A seen along body x
    drag_area_side_m2: float  # along body y
    drag_area_top_m2: float  # along body z


@dataclass(frozen=True, slots=True)
class Battery:
    cells: int
    capacity_mah: float
    max_discharge_c: float
    internal_resistance_ohm: float
    ocv_soc: tuple[float, ...]
    ocv_cell_v: tuple[float, ...]

    @property
    def max_current_a(self) -> float:
        return self.capacity_mah / 1000.0 * self.max_discharge_c


@dataclass(frozen=True, slots=True)
class Sensors:
    gyro_noise_rad_s: float
    gyro_bias_rad_s: float
    accel_noise_m_s2: float
    accel_bias_m_s2: float
    mag_noise_rad: float
    baro_noise_m: float
    baro_rate_hz: float


@dataclass(frozen=True, slots=True)
class GpsReceiver:
    """One GPS receiver the airframe can carry: its error process (``sensors.py``: a slowly
    varying Gauss-Markov error per NED axis plus white noise) and what it reports."""

    rate_hz: float
    horizontal_sigma_m: float  # per axis, 1 sigma, of the slowly varying error
    vertical_sigma_m: float
    correlation_time_s: float
    white_noise_m: float  # per fix, per axis
    velocity_noise_m_s: float
    satellites: int
    fix_type: int  # GPS_FIX_TYPE it reports: 3 3D fix, 5 RTK float, 6 RTK fixed
    accuracy_h_m: float  # the horizontal accuracy it reports (GPS_RAW_INT h_acc, eph)


@dataclass(frozen=True, slots=True)
class Airframe:
    name: str
    frame: Frame
    rotor: Rotor
    power: Power
    aero: Aero
    battery: Battery
    sensors: Sensors
    gps_fitted: str  # the receiver flown unless a vehicle asks for another
    gps_receivers: tuple[tuple[str, GpsReceiver], ...]

    def gps(self, name: str | None = None) -> GpsReceiver:
        """The receiver ``name`` (default: the fitted one); AirframeError names the known ones."""
        name = self.gps_fitted if name is None else name
        for known, receiver in self.gps_receivers:
            if known == name:
                return receiver
        raise AirframeError(f"gps receiver {name!r} is not in airframe {self.name!r}: "
                            f"known {[k for k, _ in self.gps_receivers]}")

    @property
    def weight_n(self) -> float:
        return self.frame.mass_kg * GRAVITY_M_S2

    @property
    def hover_thrust_per_rotor_n(self) -> float:
        return self.weight_n / 4.0


class AirframeError(ValueError):
    """An airframe file that is incomplete or physically impossible; the message says where."""


def _section(cls: type, raw: dict[str, Any], where: str) -> Any:
    names = {f.name for f in fields(cls)}
    missing, extra = names - raw.keys(), raw.keys() - names
    if missing or extra:
        raise AirframeError(f"{where}: missing {sorted(missing)}, unknown {sorted(extra)}")
    values = {}
    for f in fields(cls):
        value = raw[f.name]
        if isinstance(value, list):
            if not all(isinstance(v, int | float) and math.isfinite(v) for v in value):
                raise AirframeError(f"{where}.{f.name}: every entry must be a finite number")
            value = tuple(value)
        elif not (isinstance(value, int | float) and math.isfinite(value)):
            raise AirframeError(f"{where}.{f.name} = {value!r} is not a finite number")
        values[f.name] = value
    return cls(**values)


def _gps_section(raw: dict[str, Any]) -> dict[str, Any]:
    """``[gps]``: ``fitted = "NAME"`` and one ``[gps.NAME]`` table per receiver."""
    fitted = raw.get("fitted")
    if not isinstance(fitted, str):
        raise AirframeError("gps.fitted must name the receiver flown, e.g. \"neo_m8\"")
    tables = {k: v for k, v in raw.items() if k != "fitted"}
    if not tables or not all(isinstance(v, dict) for v in tables.values()):
        raise AirframeError("gps: one [gps.NAME] table per receiver, besides fitted")
    receivers = tuple((name, _section(GpsReceiver, table, f"gps.{name}"))
                      for name, table in tables.items())
    return {"gps_fitted": fitted, "gps_receivers": receivers}


def _validate(af: Airframe) -> None:
    positive = [
        ("frame.mass_kg", af.frame.mass_kg),
        ("frame.arm_length_m", af.frame.arm_length_m),
        ("frame.inertia_xx_kg_m2", af.frame.inertia_xx_kg_m2),
        ("frame.inertia_yy_kg_m2", af.frame.inertia_yy_kg_m2),
        ("frame.inertia_zz_kg_m2", af.frame.inertia_zz_kg_m2),
        ("rotor.max_total_thrust_n", af.rotor.max_total_thrust_n),
        ("rotor.time_constant_s", af.rotor.time_constant_s),
        ("battery.capacity_mah", af.battery.capacity_mah),
    ]
    for where, value in positive:
        if value <= 0:
            raise AirframeError(f"{where} must be > 0, got {value}")
    if af.rotor.max_total_thrust_n <= af.weight_n:
        raise AirframeError("rotor.max_total_thrust_n must exceed the weight: it cannot fly")
    if not 0 < af.power.figure_of_merit <= 1 or not 0 < af.power.motor_esc_efficiency <= 1:
        raise AirframeError("power.figure_of_merit and motor_esc_efficiency must be in (0, 1]")
    a = af.aero
    if not 1.0 <= a.induced_power_factor < 1.0 / af.power.figure_of_merit:
        raise AirframeError("aero.induced_power_factor must be in [1, 1/figure_of_merit): the "
                            "hover profile power P_0 = P_ideal (1/FM - kappa) must be > 0")
    if min(a.drag_area_front_m2, a.drag_area_side_m2, a.drag_area_top_m2) <= 0:
        raise AirframeError("aero.drag_area_*_m2 must be > 0")
    soc, ocv = af.battery.ocv_soc, af.battery.ocv_cell_v
    if len(soc) != len(ocv) or len(soc) < 2 or soc[0] != 0.0 or soc[-1] != 1.0:
        raise AirframeError("battery.ocv_soc must run from 0 to 1 and match ocv_cell_v")
    if any(b <= a for a, b in zip(soc, soc[1:], strict=False)) or any(
        b < a for a, b in zip(ocv, ocv[1:], strict=False)
    ):
        raise AirframeError("battery OCV curve must be increasing in state of charge")
    if sorted(af.rotor.spin_direction) != [-1, -1, 1, 1]:
        raise AirframeError("rotor.spin_direction needs two +1 and two -1 entries")
    for name, r in af.gps_receivers:
        if min(r.rate_hz, r.correlation_time_s) <= 0 or min(
                r.horizontal_sigma_m, r.vertical_sigma_m, r.white_noise_m,
                r.velocity_noise_m_s, r.accuracy_h_m) < 0:
            raise AirframeError(f"gps.{name}: rate and correlation time must be > 0, the "
                                "sigmas and the accuracy >= 0")
        if r.fix_type not in (3, 4, 5, 6):
            raise AirframeError(f"gps.{name}.fix_type = {r.fix_type}: a receiver with a fix "
                                "reports 3 (3D), 4 (DGPS), 5 (RTK float) or 6 (RTK fixed)")
    af.gps()  # the fitted receiver is one of them


def load_airframe(name: str = "f450", directory: Path = AIRFRAME_DIR) -> Airframe:
    """Load and validate ``<directory>/<name>.toml``."""
    path = directory / f"{name}.toml"
    with path.open("rb") as f:
        raw = tomllib.load(f)
    expected = {"frame", "rotor", "power", "aero", "battery", "sensors", "gps"}
    if raw.keys() != expected:
        raise AirframeError(f"{path}: sections must be exactly {sorted(expected)}")
    af = Airframe(
        name=name,
        frame=_section(Frame, raw["frame"], "frame"),
        rotor=_section(Rotor, raw["rotor"], "rotor"),
        power=_section(Power, raw["power"], "power"),
        aero=_section(Aero, raw["aero"], "aero"),
        battery=_section(Battery, raw["battery"], "battery"),
        sensors=_section(Sensors, raw["sensors"], "sensors"),
        **_gps_section(raw["gps"]),
    )
    _validate(af)
    return af
