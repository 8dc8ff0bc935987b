"""The parts of a flight the autopilot flies itself: take-off, landing, RTL, on the ground.

A mission's planned energy must cover the whole flight — arming to touchdown — so that it
compares with what the battery measures. The planner's trajectory is only the middle of it;
these are the autopilot's own profiles (firmware_sitl, ArduCopter-like, defaults from the
SITL's parameters), sampled and priced by the same energy estimate as the trajectory
(``companion.planning.energy``, the SITL's aero model):
- take-off: GUIDED NAV_TAKEOFF is a vertical rest-to-rest line at WPNAV_SPEED_UP with
  WPNAV_ACCEL (firmware_sitl.navigation.LineGoal), then the companion's 1 s settle;
- landing: LAND descends at LAND_SPEED_HIGH above 10 m, LAND_SPEED below, changing speed at
  1 m/s² and touching down at that speed (navigation.DescendGoal), then the land detector's
  ~0.5 s and DISARM_DELAY on the ground;
- RTL (the thesis's RTH): climb RTL_ALT_ADD, fly home in a straight line at WPNAV_SPEED with
  WPNAV_ACCEL, land as above.
On the ground (arming to lift-off, touchdown to disarm) the motors idle at their minimum speed.

Frames and units: local ENU metres, seconds; heights above the take-off point.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from companion.planning.energy import TrajectorySamples
from firmware_sitl.aero import AeroConstants, rotor_power_w
from firmware_sitl.airframe import load_airframe
from firmware_sitl.params import ParameterStore

SAMPLE_DT_S = 0.02
TAKEOFF_SETTLE_S = 1.0  # companion.executor waits 1 s at altitude before tracking
END_SETTLE_S = 1.0  # and 1 s at the trajectory's end before the finish (settle_s)
TOUCHDOWN_S = 0.6  # land detector: ~0.5 s at rest on the ground before it says landed
LAND_SLOW_BELOW_M = 10.0  # navigation.DescendGoal: LAND_SPEED below this height
LAND_ACCEL_M_S2 = 1.0  # and its change of descent speed
SPOOL_S = 1.0  # arming to lift-off: GUIDED, arm, take-off command round trips


@dataclass(frozen=True)
class PhaseEnergy:
    """Energy (Wh) and duration (s) of one phase the autopilot flies."""

    name: str
    energy_wh: float
    duration_s: float

    def summary(self) -> dict[str, float | str]:
        return {"phase": self.name, "energy_wh": self.energy_wh, "duration_s": self.duration_s}


@lru_cache(maxsize=1)
def _defaults() -> ParameterStore:
    return ParameterStore()


def _param(name: str) -> float:
    """The SITL's default for ``name`` (the store is built once, not per phase)."""
    return float(_defaults()[name])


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


def hover(seconds: float, height_m: float, name: str) -> PhaseEnergy:
    """At rest ``height_m`` above the take-off point for ``seconds``."""
    p = np.array([0.0, 0.0, height_m])
    return _energy(TrajectorySamples(np.array([0.0, seconds]), np.array([p, p]),
                                     np.zeros((2, 3)), np.zeros((2, 3))), name)


TAKEOFF_PHASES = ("arming", "take-off climb", "take-off settle")  # what ``takeoff`` returns


def takeoff(height_m: float) -> list[PhaseEnergy]:
    """Arming, the vertical climb to ``height_m`` and the settle before the trajectory."""
    top = np.array([0.0, 0.0, height_m])
    climb = _line_samples(np.zeros(3), top, _param("WPNAV_SPEED_UP"), _param("WPNAV_ACCEL"))
    arming, climbing, settle = TAKEOFF_PHASES
    return [ground(SPOOL_S, arming), _energy(climb, climbing),
            hover(TAKEOFF_SETTLE_S, height_m, settle)]


def descent_samples(height_m: float, dt_s: float = SAMPLE_DT_S) -> TrajectorySamples:
    """LAND's vertical law (navigation.DescendGoal): the descent speed moves towards
    LAND_SPEED_HIGH above 10 m, LAND_SPEED below, at 1 m/s²; touchdown at that speed."""
    fast, slow = _param("LAND_SPEED_HIGH"), _param("LAND_SPEED")
    z, speed, t = float(height_m), 0.0, 0.0
    rows = [(t, z, 0.0, 0.0)]
    while z > 0.0:
        want = fast if z > LAND_SLOW_BELOW_M else slow
        change = max(-LAND_ACCEL_M_S2 * dt_s, min(LAND_ACCEL_M_S2 * dt_s, want - speed))
        speed += change
        z -= speed * dt_s
        t += dt_s
        rows.append((t, max(z, 0.0), -speed, -change / dt_s))
    a = np.array(rows)
    zeros = np.zeros(len(a))
    return TrajectorySamples(a[:, 0], np.column_stack((zeros, zeros, a[:, 1])),
                             np.column_stack((zeros, zeros, a[:, 2])),
                             np.column_stack((zeros, zeros, a[:, 3])))


def landing(height_m: float) -> list[PhaseEnergy]:
    """LAND from ``height_m``: the descent, then touchdown and the disarm delay on the ground."""
    return [_energy(descent_samples(height_m), "landing descent"),
            ground(TOUCHDOWN_S + _param("DISARM_DELAY"), "touchdown and disarm")]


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
