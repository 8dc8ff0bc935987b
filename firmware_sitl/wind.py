"""Wind as ArduPilot's SITL has it: a mean wind plus seeded turbulence, the air mass's velocity.

Parameters (firmware_sitl/params.py), named and signed as ArduPilot's SITL (SIM_Aircraft.cpp,
``update_wind``): ``SIM_WIND_SPD`` (m/s), ``SIM_WIND_DIR`` (deg, the direction the wind comes
FROM, clockwise from north: 0 is a north wind, blowing south), ``SIM_WIND_DIR_Z`` (deg, > 0 the
air rises) and ``SIM_WIND_TURB`` (m/s, turbulence intensity). The air mass moves at
    w_NED = −SPD (cos DIR cos DIR_Z, sin DIR cos DIR_Z, sin DIR_Z) + g
and the vehicle's airspeed, which drives its drag and its rotors' power, is v − w.

Turbulence g: per axis a first-order Gauss-Markov process (the Dryden spectrum's first-order
form), exactly discretised, g ← a g + σ sqrt(1 − a²) n with a = exp(−dt/τ), n standard normal.
σ = SIM_WIND_TURB horizontally, half of it vertically; τ = 5 s horizontally, 1 s vertically:
the MIL-F-8785C low-altitude Dryden model at ~10 m (σ_w/σ_u = (0.177 + 0.000823 h)^0.4 ≈ 0.5,
L_u ≈ 75 m and L_w ≈ h = 10 m over ~10-15 m/s). ArduPilot's own turbulence is an IIR-filtered
white noise of similar intensity; the Dryden-like form keeps its gusts correlated over seconds.
Deterministic for a seed (its own stream, independent of the sensors'); no gusts on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GUST_TIME_CONSTANT_XY_S = 5.0
GUST_TIME_CONSTANT_Z_S = 1.0
GUST_VERTICAL_RATIO = 0.5  # sigma_w / sigma_u near the ground (module docstring)
_STREAM = 0x57494E44  # "WIND": this generator's stream, apart from the sensors'


@dataclass(frozen=True, slots=True)
class WindSettings:
    """The SIM_WIND_* parameters, in their units."""

    speed_m_s: float = 0.0
    from_direction_deg: float = 0.0
    vertical_direction_deg: float = 0.0
    turbulence_m_s: float = 0.0

    def mean_ned_m_s(self) -> tuple[float, float, float]:
        """The mean air-mass velocity (NED, m/s) the settings describe (module docstring)."""
        d, z = math.radians(self.from_direction_deg), math.radians(self.vertical_direction_deg)
        s = self.speed_m_s
        return (-s * math.cos(d) * math.cos(z), -s * math.sin(d) * math.cos(z),
                -s * math.sin(z))


def settings_for_velocity(air_mass_ned_m_s: tuple[float, float, float],
                          turbulence_m_s: float = 0.0) -> WindSettings:
    """The SIM_WIND_* values whose mean wind is the air-mass velocity ``air_mass_ned_m_s``."""
    n, e, d = air_mass_ned_m_s
    speed = math.sqrt(n * n + e * e + d * d)
    if speed == 0.0:
        return WindSettings(0.0, 0.0, 0.0, turbulence_m_s)
    return WindSettings(speed, math.degrees(math.atan2(-e, -n)) % 360.0,
                        math.degrees(math.asin(max(-1.0, min(1.0, -d / speed)))), turbulence_m_s)


class Wind:
    """The air mass's velocity over time: mean wind plus turbulence, stepped with the vehicle."""

    def __init__(self, seed: int, settings: WindSettings = WindSettings()) -> None:
        self._gen = np.random.default_rng([seed, _STREAM])
        self._normals: list[float] = []
        self._gust = (0.0, 0.0, 0.0)
        self._dt_s = 0.0
        self.configure(settings)

    def configure(self, settings: WindSettings) -> None:
        self.settings = settings
        self._mean = settings.mean_ned_m_s()
        self.velocity_ned_m_s = tuple(m + g for m, g in zip(self._mean, self._gust, strict=True))
        self._dt_s = 0.0  # recompute the filter coefficients at the next step

    def _coefficients(self, dt_s: float) -> None:
        sigma = self.settings.turbulence_m_s
        a_xy = math.exp(-dt_s / GUST_TIME_CONSTANT_XY_S)
        a_z = math.exp(-dt_s / GUST_TIME_CONSTANT_Z_S)
        self._a = (a_xy, a_z)
        self._b = (sigma * math.sqrt(1.0 - a_xy * a_xy),
                   GUST_VERTICAL_RATIO * sigma * math.sqrt(1.0 - a_z * a_z))
        self._dt_s = dt_s

    def step(self, dt_s: float, airborne: bool) -> tuple[float, float, float]:
        """Advance the turbulence by ``dt_s`` (s); returns the air-mass velocity (NED, m/s)."""
        if self.settings.turbulence_m_s <= 0.0:
            return self.velocity_ned_m_s
        if not airborne:  # as ArduPilot: no gusts on the ground
            self._gust = (0.0, 0.0, 0.0)
            self.velocity_ned_m_s = self._mean
            return self._mean
        if dt_s != self._dt_s:
            self._coefficients(dt_s)
        if len(self._normals) < 3:
            self._normals = self._gen.standard_normal(3 * 1365).tolist()
        nz, ne, nn = self._normals.pop(), self._normals.pop(), self._normals.pop()
        (a_xy, a_z), (b_xy, b_z), g = self._a, self._b, self._gust
        self._gust = g = (a_xy * g[0] + b_xy * nn, a_xy * g[1] + b_xy * ne, a_z * g[2] + b_z * nz)
        m = self._mean
        self.velocity_ned_m_s = (m[0] + g[0], m[1] + g[1], m[2] + g[2])
        return self.velocity_ned_m_s
