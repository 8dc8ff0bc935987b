"""The PD cascade and the rotors compiled with numba: plain floats in, plain float tuples out.

``control.py`` and ``motors.py`` keep their dataclass API and call these kernels; the vehicle's
4 ms step calls one fused kernel per setpoint kind (``position_rotor_step`` and its siblings):
estimate + setpoint -> PD cascade -> mixer -> commanded speeds -> motor lag -> wrench, in one
call. No fastmath, and the operations are those of the plain Python they replaced, in the same
order, so the results are bit for bit the same. Three CPython built-ins are reproduced exactly
instead of using numba's versions, whose results or NaN handling differ:
``py_min``/``py_max`` (the built-ins' comparison order: ``min(a, b)`` is ``b if b < a else a``,
so a NaN argument behaves as in Python), ``py_hypot`` (CPython >= 3.11's ``math.hypot``
algorithm, error-free squaring and a differential correction; libm's hypot differs in the last
bit in ~0.2 % of cases) and ``py_remainder`` (CPython's ``math.remainder``, exact). The one
operation left to Python is ``w ** 2`` (libm's pow, which differs from ``w * w`` in the last bit
now and then) in the vehicle's per-rotor thrusts.

Constants: the fused kernels read the gains, control limits and rotor constants from one float64
array (``CONSTANTS`` layout below, built by ``pack_constants``), which numba unboxes far faster
than thirty separate arguments.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_sitl.aero import drag_accel_ned_euler
from firmware_sitl.airframe import GRAVITY_M_S2

_TAU = math.tau
_SPLIT = 134217729.0  # Veltkamp's constant 2**27 + 1

# -- CPython's built-ins, bit for bit ----


@njit(cache=True)
def py_min(a, b):
    """``min(a, b)`` as CPython evaluates it (NaN and signed zeros included)."""
    return b if b < a else a


@njit(cache=True)
def py_max(a, b):
    """``max(a, b)`` as CPython evaluates it."""
    return b if b > a else a


@njit(cache=True)
def _dl_mul(x, y):
    """Exact product as a double-length (hi, lo) pair (Dekker; CPython uses fma, same pair)."""
    t = x * _SPLIT
    xh = t - (t - x)
    xl = x - xh
    t = y * _SPLIT
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    zz = p - z + q + xl * yl
    return z, zz


@njit(cache=True)
def py_hypot(x, y):
    """``math.hypot(x, y)`` of CPython 3.11+ (Modules/mathmodule.c ``vector_norm``, n = 2)."""
    ax, ay = abs(x), abs(y)
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    mx = 0.0
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if mx == 0.0:
        return mx
    max_e = math.frexp(mx)[1]
    if max_e < -1023:  # subnormal inputs: scale them up first, as CPython does
        dbl_min = 2.2250738585072014e-308
        return dbl_min * py_hypot(x / dbl_min, y / dbl_min)
    scale = math.ldexp(1.0, -max_e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        v = v * scale
        hi, lo = _dl_mul(v, v)
        s = csum + hi  # fast two-sum, |csum| >= |hi|
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    v = csum - 1.0 + (frac1 + frac2)
    h += v / (2.0 * h)
    return h / scale


@njit(cache=True)
def py_remainder(x, y):
    """``math.remainder(x, y)`` (CPython's ``m_remainder``; NaN where Python would raise)."""
    if math.isfinite(x) and math.isfinite(y):
        if y == 0.0:
            return math.nan
        absx, absy = abs(x), abs(y)
        m = np.fmod(absx, absy)
        c = absy - m
        if m < c:
            r = m
        elif m > c:
            r = -c
        else:
            r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
        return math.copysign(1.0, x) * r
    if math.isnan(x):
        return x
    if math.isnan(y):
        return y
    if math.isinf(x):
        return math.nan
    return x


# -- the PD cascade (control.py) ----


@njit(cache=True)
def commanded_acceleration(pn, pe, pd, vn, ve, vd, roll, pitch, yaw, tpn, tpe, tpd, tvn, tve,
                           tvd, tan, tae, tad, tjn, tje, tjd, kp_x, kd_x, kp_y, kd_y, kp_z,
                           kd_z, tau, kx, ky, kz):
    """PD on position and velocity plus feed-forward, NED m/s^2 (control.py)."""
    if (tvn != 0.0 or tve != 0.0 or tvd != 0.0) and (kx > 0.0 or ky > 0.0 or kz > 0.0):
        dn, de, dd = drag_accel_ned_euler(tvn, tve, tvd, roll, pitch, yaw, kx, ky, kz)
    else:
        dn = de = dd = 0.0
    return (
        tan - dn + tau * tjn + kd_x * (tvn - vn) + kp_x * (tpn - pn),
        tae - de + tau * tje + kd_y * (tve - ve) + kp_y * (tpe - pe),
        tad - dd + tau * tjd + kd_z * (tvd - vd) + kp_z * (tpd - pd),
    )


@njit(cache=True)
def attitude_for_acceleration(an, ae, ad, roll, pitch, yaw, mass, max_tilt, max_h_accel,
                              min_thrust, max_thrust):
    """(roll_c, pitch_c, thrust) for a commanded NED acceleration (control.py)."""
    h = py_hypot(an, ae)
    if h > max_h_accel:
        s = max_h_accel / h
        an, ae = an * s, ae * s
    c, s = math.cos(yaw), math.sin(yaw)
    roll_c = (ae * c - an * s) / GRAVITY_M_S2
    pitch_c = -(an * c + ae * s) / GRAVITY_M_S2
    tilt = py_hypot(roll_c, pitch_c)
    if tilt > max_tilt:
        k = max_tilt / tilt
        roll_c, pitch_c = roll_c * k, pitch_c * k
    thrust = mass * (GRAVITY_M_S2 - ad) / py_max(0.5, math.cos(roll) * math.cos(pitch))
    thrust = py_min(max_thrust, py_max(min_thrust, thrust))
    return roll_c, pitch_c, thrust


@njit(cache=True)
def tilt_rates(yaw, tjn, tje):
    """Roll and pitch rate feed-forward of the reference jerk (control.position_loop)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (tje * c - tjn * s) / GRAVITY_M_S2, -(tjn * c + tje * s) / GRAVITY_M_S2


@njit(cache=True)
def attitude_loop(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c, roll_rate_c,
                  pitch_rate_c, yaw_accel_c, kp_roll, kd_roll, kp_pitch, kd_pitch, kp_yaw, kd_yaw,
                  ixx, iyy, izz):
    """Body torques (N m, FRD) from the attitude error (control.py)."""
    yaw_err = py_remainder(yaw_c - yaw, _TAU)
    return (
        ixx * (kp_roll * (roll_c - roll) + kd_roll * (roll_rate_c - p)),
        iyy * (kp_pitch * (pitch_c - pitch) + kd_pitch * (pitch_rate_c - q)),
        izz * (yaw_accel_c + kp_yaw * yaw_err + kd_yaw * (yaw_rate_c - r)),
    )


# -- the rotors (motors.py) ----


@njit(cache=True)
def mix(thrust_n, tx, ty, tz, arm, torque_to_thrust, t_min, t_max):
    """Saturated rotor thrusts (N) for a collective thrust and body torques (motors.py)."""
    base = thrust_n * 0.25
    half_l = 0.5 / arm
    roll, pitch = tx * half_l, ty * half_l
    yaw = tz * 0.25 / torque_to_thrust
    lo = py_min(base + pitch, base - pitch) - t_min
    hi = t_max - py_max(base + roll, base - roll)
    lo2 = py_min(base + roll, base - roll) - t_min
    hi2 = t_max - py_max(base + pitch, base - pitch)
    room = py_max(0.0, py_min(py_min(py_min(lo, hi), lo2), hi2))
    yaw = py_max(-room, py_min(room, yaw))
    t1 = base + pitch - yaw
    t2 = base + roll + yaw
    t3 = base - pitch - yaw
    t4 = base - roll + yaw
    return (py_min(t_max, py_max(t_min, t1)), py_min(t_max, py_max(t_min, t2)),
            py_min(t_max, py_max(t_min, t3)), py_min(t_max, py_max(t_min, t4)))


@njit(cache=True)
def speeds_for_thrusts(t1, t2, t3, t4, k_f):
    """Steady-state rotor speeds (rad/s) of the thrusts: sqrt(T / k_F) (motors.py)."""
    k = 1.0 / k_f
    return math.sqrt(t1 * k), math.sqrt(t2 * k), math.sqrt(t3 * k), math.sqrt(t4 * k)


@njit(cache=True)
def lag(w1, w2, w3, w4, c1, c2, c3, c4, factor):
    """First-order motor response toward the commanded speeds (motors.py)."""
    return (w1 + factor * (c1 - w1), w2 + factor * (c2 - w2), w3 + factor * (c3 - w3),
            w4 + factor * (c4 - w4))


@njit(cache=True)
def wrench(w1, w2, w3, w4, k_f, arm, torque_to_thrust):
    """(collective thrust, tau_x, tau_y, tau_z) from rotor speeds (motors.py)."""
    t1, t2, t3, t4 = k_f * w1 * w1, k_f * w2 * w2, k_f * w3 * w3, k_f * w4 * w4
    return (t1 + t2 + t3 + t4, arm * (t2 - t4), arm * (t1 - t3),
            torque_to_thrust * (t2 + t4 - t1 - t3))


# -- the fused 4 ms chain (vehicle.py) ----

# index of each constant in the array the fused kernels read
(KP_X, KD_X, KP_Y, KD_Y, KP_Z, KD_Z, KP_ROLL, KD_ROLL, KP_PITCH, KD_PITCH, KP_YAW, KD_YAW,
 MASS, IXX, IYY, IZZ, MAX_TILT, MAX_H_ACCEL, MIN_THRUST, MAX_THRUST, DRAG_X, DRAG_Y, DRAG_Z,
 MOTOR_LAG, ARM, K_F, TORQUE_TO_THRUST, ROTOR_T_MIN, ROTOR_T_MAX, LAG_FACTOR) = range(30)
CONSTANTS = 30


def pack_constants(g, lim, rc, lag_factor: float) -> np.ndarray:
    """The float64 array of gains (GainSet), limits (ControlLimits) and rotor constants
    (RotorConstants) the fused kernels read, in the index order above."""
    return np.array((
        g.kp_x, g.kd_x, g.kp_y, g.kd_y, g.kp_z, g.kd_z, g.kp_roll, g.kd_roll, g.kp_pitch,
        g.kd_pitch, g.kp_yaw, g.kd_yaw, lim.mass_kg, *lim.inertia_kg_m2, lim.max_tilt_rad,
        lim.max_horizontal_accel_m_s2, lim.min_thrust_n, lim.max_thrust_n,
        *lim.drag_per_mass_1_m, lim.motor_lag_s, rc.arm_m, rc.k_f, rc.torque_to_thrust_m,
        rc.thrust_min_n, rc.thrust_max_n, lag_factor), dtype=np.float64)


@njit(cache=True)
def _torques_to_rotors(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c, thrust,
                       roll_rate_c, pitch_rate_c, yaw_accel_c, k, w1, w2, w3, w4):
    """Attitude loop -> mixer -> speeds -> lag -> wrench. Returns (ok, thrust command, w1..w4,
    collective thrust, tau_x, tau_y, tau_z); ok False (non-finite mix): the speeds held."""
    tx, ty, tz = attitude_loop(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c,
                               roll_rate_c, pitch_rate_c, yaw_accel_c, k[KP_ROLL], k[KD_ROLL],
                               k[KP_PITCH], k[KD_PITCH], k[KP_YAW], k[KD_YAW], k[IXX], k[IYY],
                               k[IZZ])
    t1, t2, t3, t4 = mix(thrust, tx, ty, tz, k[ARM], k[TORQUE_TO_THRUST], k[ROTOR_T_MIN],
                         k[ROTOR_T_MAX])
    ok = math.isfinite(t1 + t2 + t3 + t4)
    if ok:
        c1, c2, c3, c4 = speeds_for_thrusts(t1, t2, t3, t4, k[K_F])
    else:
        c1, c2, c3, c4 = w1, w2, w3, w4
    w1, w2, w3, w4 = lag(w1, w2, w3, w4, c1, c2, c3, c4, k[LAG_FACTOR])
    f, tx, ty, tz = wrench(w1, w2, w3, w4, k[K_F], k[ARM], k[TORQUE_TO_THRUST])
    return ok, thrust, w1, w2, w3, w4, f, tx, ty, tz


@njit(cache=True)
def position_rotor_step(pn, pe, pd, vn, ve, vd, roll, pitch, yaw, p, q, r, tpn, tpe, tpd, tvn,
                        tve, tvd, tan, tae, tad, yaw_c, yaw_rate_c, tjn, tje, tjd, yaw_accel_c,
                        k, w1, w2, w3, w4):
    """A PositionTarget through the whole cascade to the rotors (control.position_loop,
    attitude_loop, motors.mix ... wrench); returns as ``_torques_to_rotors``."""
    an, ae, ad = commanded_acceleration(
        pn, pe, pd, vn, ve, vd, roll, pitch, yaw, tpn, tpe, tpd, tvn, tve, tvd, tan, tae, tad,
        tjn, tje, tjd, k[KP_X], k[KD_X], k[KP_Y], k[KD_Y], k[KP_Z], k[KD_Z], k[MOTOR_LAG],
        k[DRAG_X], k[DRAG_Y], k[DRAG_Z])
    roll_c, pitch_c, thrust = attitude_for_acceleration(
        an, ae, ad, roll, pitch, yaw, k[MASS], k[MAX_TILT], k[MAX_H_ACCEL], k[MIN_THRUST],
        k[MAX_THRUST])
    if tjn == 0.0 and tje == 0.0 and yaw_accel_c == 0.0:
        roll_rate_c = pitch_rate_c = yaw_accel_c = 0.0
    else:
        roll_rate_c, pitch_rate_c = tilt_rates(yaw, tjn, tje)
    return _torques_to_rotors(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c,
                              thrust, roll_rate_c, pitch_rate_c, yaw_accel_c, k, w1, w2, w3, w4)


@njit(cache=True)
def alt_hold_rotor_step(pd, vd, roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c,
                        v_down_c, down_c, k, w1, w2, w3, w4):
    """An AltHoldSetpoint (sticks' roll and pitch, PD on the height) to the rotors."""
    a_down = k[KD_Z] * (v_down_c - vd) + k[KP_Z] * (down_c - pd)
    thrust = attitude_for_acceleration(0.0, 0.0, a_down, roll, pitch, yaw, k[MASS], k[MAX_TILT],
                                       k[MAX_H_ACCEL], k[MIN_THRUST], k[MAX_THRUST])[2]
    return _torques_to_rotors(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c,
                              thrust, 0.0, 0.0, 0.0, k, w1, w2, w3, w4)


@njit(cache=True)
def attitude_rotor_step(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c, thrust,
                        roll_rate_c, pitch_rate_c, yaw_accel_c, k, w1, w2, w3, w4):
    """An AttitudeTarget to the rotors."""
    return _torques_to_rotors(roll, pitch, yaw, p, q, r, roll_c, pitch_c, yaw_c, yaw_rate_c,
                              thrust, roll_rate_c, pitch_rate_c, yaw_accel_c, k, w1, w2, w3, w4)


@njit(cache=True)
def fixed_rotor_step(c, k, w1, w2, w3, w4):
    """All four rotors commanded to ``c`` rad/s (disarmed: 0, spin-idle: omega_min)."""
    w1, w2, w3, w4 = lag(w1, w2, w3, w4, c, c, c, c, k[LAG_FACTOR])
    f, tx, ty, tz = wrench(w1, w2, w3, w4, k[K_F], k[ARM], k[TORQUE_TO_THRUST])
    return w1, w2, w3, w4, f, tx, ty, tz
