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
with rate_c the time derivative of phi_c, theta_c from the reference jerk (eq. 4.2 keeps
phi_dot_c; Algorithm 2 sets it to 0, which leaves a lag of K_d/K_p = 0.175 s in the tilt).
Differences from the print, on purpose: the thrust is divided by cos phi cos theta (tilt
compensation, ~1 at the thesis's small angles, needed for real manoeuvres); roll/pitch are
rotated by the estimated yaw instead of the desired yaw (identical when yaw tracks, safer when
it does not); the horizontal command is limited in acceleration and tilt and the thrust to the
rotors' range (tilt and thrust limits of the issue). Two model-based feed-forward terms are
added to a_d, from the reference (no sensor noise in them, no effect on stability): the
airframe's quadratic body drag at the reference velocity, −D(v_d)/m with D per body axis
−½ ρ (C_d A)_i |u_i| u_i, u = Rᵀ v_d in the estimated attitude (firmware_sitl/aero.py; the
reference is a ground velocity: the autopilot does not know the wind, its PD takes up the rest),
and the motor lag, tau_m j_d (j_d the reference jerk). The thesis's model has neither drag nor
motor lag; ours has both, and without these terms the soft `linie` altitude gains (K_pz = 1.4)
leave ~5 cm of error on the line and a 15 m/s cruise lags metres behind its reference.

The arithmetic is compiled with numba (firmware_sitl/kernels.py, bit for bit the same IEEE
operations); these functions keep the dataclass API. The vehicle's 4 ms step calls the fused
kernel (``kernels.position_rotor_step``) that runs this cascade and the rotors in one call.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_sitl import kernels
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
    # 1/2 rho (C_d A)_i / m per body axis FRD (1/m): quadratic drag feed-forward; 0 disables
    drag_per_mass_1_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_lag_s: float = 0.0  # tau_m, jerk feed-forward; 0 disables


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """A trajectory setpoint in NED: position, velocity and acceleration feed-forward, yaw."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    jerk_ned_m_s3: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_accel_rad_s2: float = 0.0


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """What the attitude loop tracks: ZYX angles (rad), yaw-rate feed-forward, thrust (N)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    thrust_n: float
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_accel_rad_s2: float = 0.0  # psi_ddot_d feed-forward of eq. 4.4


def commanded_acceleration(est: NavEstimate, target: PositionTarget, g: GainSet,
                           lim: ControlLimits) -> tuple[float, float, float]:
    """PD on position and velocity plus feed-forward, NED m/s^2 (Alg. 2, module docstring)."""
    p, v = est.position_ned_m, est.velocity_ned_m_s
    pd, vd, ad = target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2
    jd = target.jerk_ned_m_s3
    kx, ky, kz = lim.drag_per_mass_1_m
    return kernels.commanded_acceleration(
        p[0], p[1], p[2], v[0], v[1], v[2], est.roll_rad, est.pitch_rad, est.yaw_rad, pd[0],
        pd[1], pd[2], vd[0], vd[1], vd[2], ad[0], ad[1], ad[2], jd[0], jd[1], jd[2], g.kp_x,
        g.kd_x, g.kp_y, g.kd_y, g.kp_z, g.kd_z, lim.motor_lag_s, kx, ky, kz)


def attitude_for_acceleration(est: NavEstimate, accel_ned: tuple[float, float, float],
                              yaw_rad: float, yaw_rate_rad_s: float,
                              lim: ControlLimits) -> AttitudeTarget:
    """Roll, pitch and thrust that produce a commanded NED acceleration (eq. 4.1, Alg. 2)."""
    an, ae, ad = accel_ned
    roll, pitch, thrust = kernels.attitude_for_acceleration(
        an, ae, ad, est.roll_rad, est.pitch_rad, est.yaw_rad, lim.mass_kg, lim.max_tilt_rad,
        lim.max_horizontal_accel_m_s2, lim.min_thrust_n, lim.max_thrust_n)
    return AttitudeTarget(roll, pitch, yaw_rad, yaw_rate_rad_s, thrust)


def position_loop(est: NavEstimate, target: PositionTarget, g: GainSet,
                  lim: ControlLimits) -> AttitudeTarget:
    """Outer loop: trajectory setpoint -> attitude and thrust target (+ tilt-rate feed-forward)."""
    a = commanded_acceleration(est, target, g, lim)
    att = attitude_for_acceleration(est, a, target.yaw_rad, target.yaw_rate_rad_s, lim)
    jn, je, _ = target.jerk_ned_m_s3
    if jn == 0.0 and je == 0.0 and target.yaw_accel_rad_s2 == 0.0:
        return att
    roll_rate, pitch_rate = kernels.tilt_rates(est.yaw_rad, jn, je)
    return AttitudeTarget(att.roll_rad, att.pitch_rad, att.yaw_rad, att.yaw_rate_rad_s,
                          att.thrust_n, roll_rate, pitch_rate, target.yaw_accel_rad_s2)


def attitude_loop(est: NavEstimate, target: AttitudeTarget, g: GainSet,
                  lim: ControlLimits) -> tuple[float, float, float]:
    """Inner loop: body torques (N m, FRD) from the attitude error (eq. 4.2 / 4.8), with
    the yaw error wrapped to [-pi, pi] (math.remainder).

    The commanded rates are fed forward (zero unless the reference carries jerk or yaw rate).
    """
    ixx, iyy, izz = lim.inertia_kg_m2
    p, q, r = est.rates_frd_rad_s
    return kernels.attitude_loop(
        est.roll_rad, est.pitch_rad, est.yaw_rad, p, q, r, target.roll_rad, target.pitch_rad,
        target.yaw_rad, target.yaw_rate_rad_s, target.roll_rate_rad_s, target.pitch_rate_rad_s,
        target.yaw_accel_rad_s2, g.kp_roll, g.kd_roll, g.kp_pitch, g.kd_pitch, g.kp_yaw,
        g.kd_yaw, ixx, iyy, izz)
