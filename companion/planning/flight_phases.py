"""The parts of a flight the autopilot flies itself: take-off, landing, RTL, on the ground.

A mission's planned energy must cover the whole flight — arming to touchdown — so that it
compares with what the battery measures. The planner's trajectory is only the middle of it;
these are the autopilot's own profiles (firmware_sitl, ArduCopter-like, defaults from the
SITL's parameters), sampled and priced by the same energy estimate as the trajectory
(``companion.planning.energy``, the SITL's aero model):
- take-off: GUIDED NAV_TAKEOFF is a vertical rest-to-rest line at WPNAV_SPEED_UP with
  WPNAV_ACCEL (firmware_sitl.navigation.LineGoal), then the companion's 1 s settle;
- landing: LAND descends at LAND_SPEED_HIGH above 10 m, LAND_SPEED below, changing speed at
  1 m/s² (navigation.DescendGoal), then ~1 s of touchdown and DISARM_DELAY on the ground;
- RTL (the thesis's RTH): climb RTL_ALT_ADD, fly home in a straight line at WPNAV_SPEED with
  WPNAV_ACCEL, land as above.
On the ground (arming to lift-off, touchdown to disarm) the motors idle at their minimum speed.

Frames and units: local ENU metres, seconds; heights above the take-off point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.energy import TrajectorySamples
from firmware_sitl.aero import AeroConstants, rotor_power_w
from firmware_sitl.airframe import load_airframe
from firmware_sitl.params import ParameterStore

SAMPLE_DT_S = 0.02
TAKEOFF_SETTLE_S = 1.0  # companion.executor waits 1 s at altitude before tracking
TOUCHDOWN_S = 1.0  # land detector: ~1 s at rest on the ground
SPOOL_S = 1.0  # arming to lift-off: GUIDED, arm, take-off command round trips


@dataclass(frozen=True)
class PhaseEnergy:
    """Energy (Wh) and duration (s) of one phase the autopilot flies."""

    name: str
    energy_wh: float
    duration_s: float

    def summary(self) -> dict[str, float | str]:
        return {"phase": self.name, "energy_wh": self.energy_wh, "duration_s": self.duration_s}


def _param(name: str) -> float:
    return float(ParameterStore()[name])


def trapezoid(distance_m: float, speed_m_s: float, accel_m_s2: float,
              dt_s: float = SAMPLE_DT_S) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest move along a line: (t, s, ṡ, s̈) with |ṡ| <= speed and |s̈| = accel."""
    d = max(float(distance_m), 0.0)
    v = min(speed_m_s, np.sqrt(d * accel_m_s2))
    t_acc = v / accel_m_s2 if v > 0 else 0.0
    total = (d / v + t_acc) if v > 0 else 0.0
    t = np.append(np.arange(0.0, total, dt_s), total)
    s_dot = np.minimum.reduce([accel_m_s2 * t, np.full_like(t, v), accel_m_s2 * (total - t)])
    s_dot = np.maximum(s_dot, 0.0)
    s = np.concatenate(([0.0], np.cumsum(0.5 * (s_dot[1:] + s_dot[:-1]) * np.diff(t))))
    if s[-1] > 0:
        s *= d / s[-1]
    s_ddot = np.gradient(s_dot, t) if t.size > 1 else np.zeros_like(t)
    return t, s, s_dot, s_ddot


def _line_samples(start: np.ndarray, end: np.ndarray, speed: float, accel: float,
                  ) -> TrajectorySamples:
    direction = end - start
    length = float(np.linalg.norm(direction))
    u = direction / length if length > 0 else np.zeros(3)
    t, s, sd, sdd = trapezoid(length, speed, accel)
    return TrajectorySamples(t, start + s[:, None] * u, sd[:, None] * u, sdd[:, None] * u)


def _energy(samples: TrajectorySamples, name: str) -> PhaseEnergy:
    if samples.t_s.size < 2:
        return PhaseEnergy(name, 0.0, 0.0)
    est = samples.fast()
    return PhaseEnergy(name, est.energy_wh, est.duration_s)


def idle_power_w() -> float:
    """Electrical power (W) armed on the ground: four rotors at their minimum speed."""
    af = load_airframe()
    k = AeroConstants.of(af)
    thrust = af.rotor.thrust_coefficient_n_s2 * af.rotor.min_speed_rad_s ** 2
    return k.avionics_w + 4.0 * rotor_power_w(thrust, 0.0, 0.0, *k.rotor_args)


def ground(seconds: float, name: str) -> PhaseEnergy:
    return PhaseEnergy(name, idle_power_w() * seconds / 3600.0, seconds)


def takeoff(height_m: float) -> list[PhaseEnergy]:
    """Arming, the vertical climb to ``height_m`` and the settle before the trajectory."""
    top = np.array([0.0, 0.0, height_m])
    climb = _line_samples(np.zeros(3), top, _param("WPNAV_SPEED_UP"), _param("WPNAV_ACCEL"))
    settle = TrajectorySamples(np.array([0.0, TAKEOFF_SETTLE_S]), np.array([top, top]),
                               np.zeros((2, 3)), np.zeros((2, 3)))
    return [ground(SPOOL_S, "arming"), _energy(climb, "take-off climb"),
            _energy(settle, "take-off settle")]


def landing(height_m: float) -> list[PhaseEnergy]:
    """LAND from ``height_m``: fast above 10 m, slow below, touchdown and disarm delay."""
    fast, slow, slow_below = (_param("LAND_SPEED_HIGH"), _param("LAND_SPEED"), 10.0)
    parts = []
    if height_m > slow_below:
        parts.append(_line_samples(np.array([0.0, 0.0, height_m]),
                                   np.array([0.0, 0.0, slow_below]), fast, 1.0))
    low = min(height_m, slow_below)
    parts.append(_line_samples(np.array([0.0, 0.0, low]), np.zeros(3), slow, 1.0))
    energy = [_energy(p, "landing descent") for p in parts]
    descent = PhaseEnergy("landing descent", sum(e.energy_wh for e in energy),
                          sum(e.duration_s for e in energy))
    return [descent, ground(TOUCHDOWN_S + _param("DISARM_DELAY"), "touchdown and disarm")]


def rtl(from_enu_m: np.ndarray, home_enu_m: np.ndarray) -> list[PhaseEnergy]:
    """The SITL's RTL from a hover at ``from_enu_m``: climb RTL_ALT_ADD above the take-off
    altitude (never below where it is), fly home, land."""
    here = np.asarray(from_enu_m, dtype=float)
    home = np.asarray(home_enu_m, dtype=float)
    top = max(here[2], home[2] + _param("RTL_ALT_ADD"))
    climb_to = np.array([here[0], here[1], top])
    over_home = np.array([home[0], home[1], top])
    up = _line_samples(here, climb_to, _param("WPNAV_SPEED_UP"), _param("WPNAV_ACCEL"))
    back = _line_samples(climb_to, over_home, _param("WPNAV_SPEED"), _param("WPNAV_ACCEL"))
    return [_energy(up, "RTL climb"), _energy(back, "RTL return"),
            *landing(float(top - home[2]))]


def total_wh(phases: list[PhaseEnergy]) -> float:
    return float(sum(p.energy_wh for p in phases))
