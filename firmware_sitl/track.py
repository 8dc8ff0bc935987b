"""Fly a reference trajectory through the SITL vehicle, as the thesis's simulations do (4, 6.4).

The vehicle takes off, settles in hover, then follows ``reference(t) -> (p, v, a, yaw, yaw_rate)``
given
in local NED metres relative to the hover point, streamed as GUIDED setpoints at
``setpoint_rate_hz`` (250 Hz = every 4 ms control step, as the thesis; 25 Hz as the companion).
Records the true trajectory, the tracking error and the electrical energy drawn.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from firmware_sitl.rigid_body import yaw_of
from firmware_sitl.types import FlightMode, GuidedTarget
from firmware_sitl.vehicle import Vehicle, VehicleConfig

Vec3 = tuple[float, float, float]
Reference = Callable[[float], tuple[Vec3, Vec3, Vec3, float, float]]


@dataclass(frozen=True)
class TrackResult:
    """Samples at every 4 ms step: times (s), reference, true and estimated NED positions (m),
    true and reference yaw (rad), electrical power (W); energy drawn over the flight (Wh)."""

    t_s: np.ndarray
    reference_ned_m: np.ndarray
    true_ned_m: np.ndarray
    estimated_ned_m: np.ndarray
    true_yaw_rad: np.ndarray
    reference_yaw_rad: np.ndarray
    power_w: np.ndarray
    energy_wh: float

    @property
    def error_m(self) -> np.ndarray:
        """Distance of the true position from the reference (m) at each step."""
        return np.linalg.norm(self.true_ned_m - self.reference_ned_m, axis=1)

    @property
    def rms_error_m(self) -> float:
        return float(np.sqrt(np.mean(self.error_m**2)))

    @property
    def estimated_rms_error_m(self) -> float:
        """RMS distance of the estimate (what the autopilot reports) from the reference."""
        d = np.linalg.norm(self.estimated_ned_m - self.reference_ned_m, axis=1)
        return float(np.sqrt(np.mean(d**2)))

    @property
    def final_error_m(self) -> float:
        return float(self.error_m[-1])

    @property
    def yaw_error_rad(self) -> np.ndarray:
        return np.abs(np.remainder(self.true_yaw_rad - self.reference_yaw_rad + np.pi,
                                   2 * np.pi) - np.pi)

    @property
    def path_length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.reference_ned_m, axis=0), axis=1)))

    @property
    def mean_power_w(self) -> float:
        return float(np.mean(self.power_w))


def hover_vehicle(cfg: VehicleConfig, altitude_m: float = 10.0, settle_s: float = 8.0,
                  params: Mapping[str, float] | None = None) -> Vehicle:
    """A vehicle armed in GUIDED, hovering at ``altitude_m`` after ``settle_s`` of calm;
    ``params`` (e.g. SIM_WIND_*) are set, not persisted, before it arms."""
    v = Vehicle(cfg)
    for name, value in (params or {}).items():
        v.params.set(name, value, persist=False)
    v.step(int(2.0 / v.STEP_S))  # GPS fix, home
    cmd = v.commands
    for result in (cmd.set_mode(FlightMode.GUIDED), cmd.arm(), cmd.takeoff(altitude_m)):
        if not result.accepted:
            raise RuntimeError(f"could not take off: {result.reason}")
    v.step(int((altitude_m / v.params["WPNAV_SPEED_UP"] + settle_s) / v.STEP_S))
    return v


def fly_reference(v: Vehicle, reference: Reference, duration_s: float,
                  setpoint_rate_hz: float = 250.0, tail_s: float = 2.0) -> TrackResult:
    """Stream ``reference`` (relative to the vehicle's current target point) and record."""
    origin = v.est.position_ned_m
    every = max(1, round(1.0 / (setpoint_rate_hz * v.STEP_S)))
    n = int(round((duration_s + tail_s) / v.STEP_S))
    t0 = v.time_s
    e0 = v.battery.state.energy_used_wh
    cols = np.empty((n, 13))
    for i in range(n):
        t = i * v.STEP_S
        p, vel, acc, yaw, yaw_rate = reference(min(t, duration_s))
        if t > duration_s:
            vel, acc, yaw_rate = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
        ref = (origin[0] + p[0], origin[1] + p[1], origin[2] + p[2])
        if i % every == 0:
            result = v.commands.set_guided_target(GuidedTarget(ref, vel, acc, yaw, yaw_rate))
            if not result.accepted:
                raise RuntimeError(f"setpoint refused at t = {t:.3f} s: {result.reason}")
        v.step()
        x, est, bat = v.x, v.est.position_ned_m, v.battery.state
        cols[i] = (v.time_s - t0, *ref, x[0], x[1], x[2], *est, yaw_of(x), yaw,
                   bat.voltage_v * bat.current_a)
    return TrackResult(cols[:, 0], cols[:, 1:4], cols[:, 4:7], cols[:, 7:10], cols[:, 10],
                       cols[:, 11], cols[:, 12], v.battery.state.energy_used_wh - e0)
