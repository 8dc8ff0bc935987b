"""The thesis PD cascade as pure functions (eq. 4.1-4.8, Algorithm 2, table 4.2 gains).

Position loop (outer) -> desired roll, pitch and collective thrust; attitude loop (inner) ->
body torques. Both run at 250 Hz (every 4 ms step), as the thesis's attitude loop.

Frames: NED positions, FRD body rates, ZYX Euler angles. The thesis writes the laws in a z-up
world with ZXY angles; for small angles the same laws in NED read
    a_cmd   = a_d + K_d (v_d - v) + K_p (p_d - p)                  per axis   (4.1, Alg. 2)
    u_F     = m (g - a_cmd,down) / (cos phi cos theta)                         (4.1)
    phi_c   = ( a_cmd,e cos psi - a_cmd,n sin psi) / g                         (Alg. 2)
    theta_c = -(a_cmd,n cos psi + a_cmd,e sin psi) / g                         (Alg. 2)
    u_M     = I (K_p (angle_c - angle) + K_d (rate_c - rate))                  (4.2, 4.8)
Differences from the print, on purpose: the thrust is divided by cos phi cos theta (tilt
compensation, ~1 at the thesis's small angles, needed for real manoeuvres); roll/pitch are
rotated by the estimated yaw instead of the desired yaw (identical when yaw tracks, safer when
it does not); the horizontal command is limited in acceleration and tilt and the thrust to the
rotors' range (tilt and thrust limits of the issue).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sitl.airframe import GRAVITY_M_S2
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.gains import GainSet


@dataclass(frozen=True, slots=True)
class ControlLimits:
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    max_tilt_rad: float
    max_horizontal_accel_m_s2: float
    min_thrust_n: float
    max_thrust_n: float


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """A trajectory setpoint in NED: position, velocity and acceleration feed-forward, yaw."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """What the attitude loop tracks: ZYX angles (rad), yaw-rate feed-forward, thrust (N)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    thrust_n: float


def commanded_acceleration(est: NavEstimate, target: PositionTarget,
                           g: GainSet) -> tuple[float, float, float]:
    """PD on position and velocity plus acceleration feed-forward, NED m/s^2 (Alg. 2)."""
    p, v = est.position_ned_m, est.velocity_ned_m_s
    pd, vd, ad = target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2
    return (
        ad[0] + g.kd_x * (vd[0] - v[0]) + g.kp_x * (pd[0] - p[0]),
        ad[1] + g.kd_y * (vd[1] - v[1]) + g.kp_y * (pd[1] - p[1]),
        ad[2] + g.kd_z * (vd[2] - v[2]) + g.kp_z * (pd[2] - p[2]),
    )


def attitude_for_acceleration(est: NavEstimate, accel_ned: tuple[float, float, float],
                              yaw_rad: float, yaw_rate_rad_s: float,
                              lim: ControlLimits) -> AttitudeTarget:
    """Roll, pitch and thrust that produce a commanded NED acceleration (eq. 4.1, Alg. 2)."""
    an, ae, ad = accel_ned
    h = math.hypot(an, ae)
    if h > lim.max_horizontal_accel_m_s2:
        s = lim.max_horizontal_accel_m_s2 / h
        an, ae = an * s, ae * s
    c, s = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
    roll = (ae * c - an * s) / GRAVITY_M_S2
    pitch = -(an * c + ae * s) / GRAVITY_M_S2
    tilt = math.hypot(roll, pitch)
    if tilt > lim.max_tilt_rad:
        k = lim.max_tilt_rad / tilt
        roll, pitch = roll * k, pitch * k
    thrust = lim.mass_kg * (GRAVITY_M_S2 - ad) / max(0.5, math.cos(est.roll_rad)
                                                      * math.cos(est.pitch_rad))
    thrust = min(lim.max_thrust_n, max(lim.min_thrust_n, thrust))
    return AttitudeTarget(roll, pitch, yaw_rad, yaw_rate_rad_s, thrust)


def position_loop(est: NavEstimate, target: PositionTarget, g: GainSet,
                  lim: ControlLimits) -> AttitudeTarget:
    """Outer loop: trajectory setpoint -> attitude and thrust target."""
    a = commanded_acceleration(est, target, g)
    return attitude_for_acceleration(est, a, target.yaw_rad, target.yaw_rate_rad_s, lim)


def attitude_loop(est: NavEstimate, target: AttitudeTarget, g: GainSet,
                  lim: ControlLimits) -> tuple[float, float, float]:
    """Inner loop: body torques (N m, FRD) from the attitude error (eq. 4.2 / 4.8).

    The commanded roll and pitch rates are zero as in Algorithm 2; the yaw rate is fed forward.
    """
    ixx, iyy, izz = lim.inertia_kg_m2
    p, q, r = est.rates_frd_rad_s
    yaw_err = math.remainder(target.yaw_rad - est.yaw_rad, math.tau)
    return (
        ixx * (g.kp_roll * (target.roll_rad - est.roll_rad) - g.kd_roll * p),
        iyy * (g.kp_pitch * (target.pitch_rad - est.pitch_rad) - g.kd_pitch * q),
        izz * (g.kp_yaw * yaw_err + g.kd_yaw * (target.yaw_rate_rad_s - r)),
    )
