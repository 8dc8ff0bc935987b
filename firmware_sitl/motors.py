"""Rotors: + mixing (thesis fig. 3.1), speed saturation, first-order motor lag, T = k_F omega^2.

Rotor order (body FRD): 1 front (+x), 2 left (-y), 3 rear (-x), 4 right (+y). With thrusts T_i
and arm l, the body torques are
    tau_x = l (T2 - T4),  tau_y = l (T1 - T3),  tau_z = (k_M / k_F) (T2 + T4 - T1 - T3)
(thesis eq. 3.3 in its z-up frame: l k_F (w2^2 - w4^2), l k_F (w3^2 - w1^2),
k_M (w1^2 - w2^2 + w3^2 - w4^2); the y and z rows change sign going to FRD).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sitl import kernels
from firmware_sitl.airframe import Airframe


@dataclass(frozen=True, slots=True)
class RotorConstants:
    arm_m: float
    k_f: float  # N s^2 / rad^2
    torque_to_thrust_m: float
    omega_min_rad_s: float
    omega_max_rad_s: float
    time_constant_s: float

    @staticmethod
    def of(af: Airframe) -> RotorConstants:
        r = af.rotor
        return RotorConstants(
            af.frame.arm_length_m, r.thrust_coefficient_n_s2, r.torque_to_thrust_m,
            r.min_speed_rad_s, r.max_speed_rad_s, r.time_constant_s,
        )

    @property
    def thrust_min_n(self) -> float:
        return self.k_f * self.omega_min_rad_s**2

    @property
    def thrust_max_n(self) -> float:
        return self.k_f * self.omega_max_rad_s**2


def mix(thrust_n: float, torque_nm: tuple[float, float, float],
        rc: RotorConstants) -> tuple[float, float, float, float]:
    """Rotor thrusts (N) for a collective thrust and body torques, saturated per rotor.

    Priority when saturating: collective thrust and roll/pitch first, yaw is shed first (as
    every multicopter mixer does), then each rotor is clamped to [T_min, T_max].
    """
    tx, ty, tz = torque_nm
    return kernels.mix(thrust_n, tx, ty, tz, rc.arm_m, rc.torque_to_thrust_m, rc.thrust_min_n,
                       rc.thrust_max_n)


def speeds_for_thrusts(thrusts_n: tuple[float, ...], rc: RotorConstants) -> tuple[float, ...]:
    """Commanded rotor speeds (rad/s) that give the thrusts in steady state: sqrt(T / k_F)."""
    t1, t2, t3, t4 = thrusts_n
    return kernels.speeds_for_thrusts(t1, t2, t3, t4, rc.k_f)


def lag_factor(rc: RotorConstants, dt_s: float) -> float:
    """Exact first-order step response over ``dt_s``: 1 - exp(-dt / tau)."""
    return 1.0 - math.exp(-dt_s / rc.time_constant_s)


def lag(speeds: tuple[float, ...], commanded: tuple[float, ...],
        factor: float) -> tuple[float, ...]:
    """First-order motor response toward the commanded speeds (``factor`` from lag_factor)."""
    w1, w2, w3, w4 = speeds
    c1, c2, c3, c4 = commanded
    return kernels.lag(w1, w2, w3, w4, c1, c2, c3, c4, factor)


def wrench(speeds: tuple[float, ...], rc: RotorConstants) -> tuple[float, tuple[float, ...]]:
    """Collective thrust (N) and body torques (N m, FRD) from actual rotor speeds (rad/s)."""
    w1, w2, w3, w4 = speeds
    f, tx, ty, tz = kernels.wrench(w1, w2, w3, w4, rc.k_f, rc.arm_m, rc.torque_to_thrust_m)
    return f, (tx, ty, tz)


def pwm_us(speed_rad_s: float, rc: RotorConstants) -> int:
    """ESC pulse width (us, 1000..2000) of a rotor speed, linear in speed as for a BLDC."""
    return int(round(1000.0 + 1000.0 * max(0.0, min(1.0, speed_rad_s / rc.omega_max_rad_s))))
