"""State estimation from the sensors: what the controller flies on when noise is on.

Attitude: a Mahony complementary filter. The gyro (less an estimated bias) is integrated as a
quaternion at 250 Hz; at each GPS fix the mean specific force the accelerometer measured over
the fix interval (rotated to NED by the estimate) is compared with the one the GPS velocity
change implies, (v_k - v_k-1)/dt - g, and the rotation between the two corrects roll and pitch
(as ArduPilot's DCM does: a multicopter's accelerometer alone only sees its own thrust, so it
cannot tell tilt; over the same interval both sides are matched, so manoeuvres bias nothing).
The magnetometer heading corrects yaw.

Position and velocity: a third-order complementary filter per NED axis (position, velocity,
accelerometer bias), predicted at 250 Hz from the rotated accelerometer and corrected by GPS
(10 Hz, north/east/down velocity and north/east position) and the barometer (50 Hz, down).
The gains are those of a critically damped filter with time constant tau: k1 = 3/tau,
k2 = 3/tau^2, k3 = 1/tau^3 per second of correction.

The 250 Hz prediction and the Euler angles are compiled with numba (``_predict``,
``_euler_zyx``; no fastmath, so the same IEEE operations as the Python they replaced, bit for
bit): predict + estimate take about half the CPU time of the plain-Python form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from firmware_sitl.airframe import GRAVITY_M_S2
from firmware_sitl.sensors import GpsFix, ImuSample
from firmware_sitl.types import GeoPoint

GROUND_DOWN_M = 0.0  # flat ground at the origin's altitude (the SITL world)
_TAU_XY_S = 3.0
_TAU_Z_S = 3.0
_KP_TILT = 0.5  # 1/s, GPS-matched accelerometer tilt correction
_KI_GYRO = 0.02  # 1/s^2, gyro bias learning
_KP_YAW = 0.5  # 1/s, magnetometer heading correction


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """The estimate the controller uses: NED position/velocity, ZYX attitude, FRD rates."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_frd_rad_s: tuple[float, float, float]


_new = object.__new__
_SET = tuple(getattr(NavEstimate, f).__set__ for f in NavEstimate.__slots__)


def nav_estimate(position_ned_m, velocity_ned_m_s, roll_rad, pitch_rad, yaw_rad,
                 rates_frd_rad_s) -> NavEstimate:
    """``NavEstimate(...)`` for the 250 Hz step: the same frozen object, its slots filled
    directly instead of through the frozen ``__init__``'s six ``object.__setattr__`` calls."""
    e = _new(NavEstimate)
    s0, s1, s2, s3, s4, s5 = _SET
    s0(e, position_ned_m)
    s1(e, velocity_ned_m_s)
    s2(e, roll_rad)
    s3(e, pitch_rad)
    s4(e, yaw_rad)
    s5(e, rates_frd_rad_s)
    return e


# -- the filter's state: one float64 array, so the vehicle's fused step (step_kernels.py) and
# the methods below work on the same numbers in place ----
(E_QW, E_QX, E_QY, E_QZ, E_B0, E_B1, E_B2,  # attitude quaternion body -> NED, gyro bias rad/s
 E_N, E_E, E_D, E_VN, E_VE, E_VD,  # position m and velocity m/s, NED from the origin
 E_AB0, E_AB1, E_AB2,  # accelerometer bias m/s^2, NED
 E_P, E_Q, E_R,  # body rates rad/s (gyro less bias), FRD
 E_SF0, E_SF1, E_SF2, E_SF_T,  # integral of the NED specific force since the last fix, and s
 E_C0, E_C1, E_C2,  # tilt correction rate of the last GPS fix, rad/s NED
 E_HAVE_POS,  # 1.0 once a 3D fix has initialised the position
 E_LAST_TYPE, E_LAST_T, E_LAST_VN, E_LAST_VE, E_LAST_VD,  # last 3D-or-better fix (-1: none)
 ) = range(32)
E_SIZE = 32


class Estimator:
    """Fuses IMU, heading, barometer and GPS into a ``NavEstimate`` relative to ``origin``.

    The state lives in ``state`` (layout ``E_*`` above); ``q``, ``pos`` ... read it."""

    def __init__(self, origin: GeoPoint, yaw_rad: float = 0.0) -> None:
        self.origin = origin
        self.state = e = np.zeros(E_SIZE)
        e[E_QW], e[E_QZ] = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
        e[E_LAST_TYPE] = -1.0

    def _read(self, i: int, n: int) -> tuple[float, ...]:
        return tuple(self.state[i:i + n].tolist())

    q = property(lambda self: self._read(E_QW, 4), doc="attitude quaternion (w, x, y, z)")
    gyro_bias = property(lambda self: self._read(E_B0, 3), doc="rad/s, FRD")
    pos = property(lambda self: self._read(E_N, 3), doc="m, NED from the origin")
    vel = property(lambda self: self._read(E_VN, 3), doc="m/s, NED")
    acc_bias = property(lambda self: self._read(E_AB0, 3), doc="m/s^2, NED")
    rates = property(lambda self: self._read(E_P, 3), doc="rad/s, FRD")

    @property
    def have_position(self) -> bool:
        return self.state[E_HAVE_POS] != 0.0

    @have_position.setter
    def have_position(self, value: bool) -> None:
        self.state[E_HAVE_POS] = 1.0 if value else 0.0

    # -- prediction ----
    def predict(self, imu: ImuSample, heading_rad: float, dt_s: float, on_ground: bool) -> None:
        fx, fy, fz = imu.specific_force_m_s2
        gx, gy, gz = imu.gyro_rad_s
        predict_into(self.state, fx, fy, fz, gx, gy, gz, heading_rad, dt_s, on_ground)

    # -- corrections ----
    def correct_gps(self, fix: GpsFix) -> None:
        n, e, _ = fix.position_ned_m  # the receiver's solution in our local frame
        vn, ve, vd = fix.velocity_ned_m_s
        correct_gps_into(self.state, fix.fix_type, fix.time_s, float(n), float(e), vn, ve, vd)

    def correct_baro(self, altitude_amsl_m: float, dt_s: float) -> None:
        correct_baro_into(self.state, self.origin.altitude_amsl_m, altitude_amsl_m, dt_s)

    # -- output ----
    def estimate(self) -> NavEstimate:
        e = self.state
        roll, pitch, yaw = _euler_zyx(e[E_QW], e[E_QX], e[E_QY], e[E_QZ])
        return NavEstimate(self._read(E_N, 3), self._read(E_VN, 3), roll, pitch, yaw,
                           self._read(E_P, 3))


# -- the filter on its state array, compiled (the vehicle's fused step calls these too) ----
@njit(cache=True)
def predict_into(e, fx, fy, fz, gx, gy, gz, heading_rad, dt_s, on_ground):
    """One 250 Hz prediction (``_predict``) of the state array ``e`` in place."""
    (qw, qx, qy, qz, b0, b1, b2, p, q, r, s0, s1, s2, n, ea, d, vn, ve, vd) = _predict(
        e[E_QW], e[E_QX], e[E_QY], e[E_QZ], fx, fy, fz, gx, gy, gz, heading_rad, dt_s,
        e[E_C0], e[E_C1], e[E_C2], e[E_B0], e[E_B1], e[E_B2], e[E_N], e[E_E], e[E_D],
        e[E_VN], e[E_VE], e[E_VD], e[E_AB0], e[E_AB1], e[E_AB2], on_ground)
    e[E_QW], e[E_QX], e[E_QY], e[E_QZ] = qw, qx, qy, qz
    e[E_B0], e[E_B1], e[E_B2] = b0, b1, b2
    e[E_P], e[E_Q], e[E_R] = p, q, r
    e[E_SF0] += s0
    e[E_SF1] += s1
    e[E_SF2] += s2
    e[E_SF_T] += dt_s
    e[E_N], e[E_E], e[E_D] = n, ea, d
    e[E_VN], e[E_VE], e[E_VD] = vn, ve, vd


@njit(cache=True)
def _correct(e, axis, measured, tau_s, dt_s):
    """Third-order complementary correction of one axis toward ``measured`` (m)."""
    err = measured - e[E_N + axis]
    gain = 3.0 / tau_s * dt_s
    e[E_N + axis] += (gain if gain < 1.0 else 1.0) * err  # min(1.0, gain) as Python has it
    e[E_VN + axis] += 3.0 / tau_s ** 2 * dt_s * err
    e[E_AB0 + axis] -= 1.0 / tau_s ** 3 * dt_s * err


@njit(cache=True)
def correct_baro_into(e, origin_amsl_m, altitude_amsl_m, dt_s):
    """Barometer correction of the down axis: the altitude AMSL (m) below the origin's."""
    _correct(e, 2, origin_amsl_m - altitude_amsl_m, _TAU_Z_S, dt_s)


@njit(cache=True)
def correct_gps_into(e, fix_type, time_s, n, ea, vn, ve, vd):
    """A GPS fix (local NED position and velocity, m and m/s): the first 3D fix initialises
    the position, later ones correct position, velocity and (from the velocity change over
    the fix interval against the integrated specific force) the tilt."""
    if fix_type < 3:
        return
    last_type, last_t = e[E_LAST_TYPE], e[E_LAST_T]
    lvn, lve, lvd = e[E_LAST_VN], e[E_LAST_VE], e[E_LAST_VD]
    e[E_LAST_TYPE], e[E_LAST_T] = fix_type, time_s
    e[E_LAST_VN], e[E_LAST_VE], e[E_LAST_VD] = vn, ve, vd
    if e[E_HAVE_POS] == 0.0:
        e[E_N], e[E_E] = n, ea
        e[E_VN], e[E_VE], e[E_VD] = vn, ve, vd
        e[E_HAVE_POS] = 1.0
        return
    dt = time_s - last_t if last_type >= 0.0 else 0.1
    _correct(e, 0, n, _TAU_XY_S, dt)
    _correct(e, 1, ea, _TAU_XY_S, dt)
    kv = 0.5 * dt
    kv = kv if kv < 1.0 else 1.0  # min(1.0, 0.5 * dt)
    e[E_VN] += kv * (vn - e[E_VN])
    e[E_VE] += kv * (ve - e[E_VE])
    e[E_VD] += kv * (vd - e[E_VD])
    if last_type >= 3.0 and e[E_SF_T] > 0:
        e[E_C0], e[E_C1], e[E_C2] = _tilt_correction(
            time_s - last_t, vn - lvn, ve - lve, vd - lvd, e[E_SF0], e[E_SF1], e[E_SF2],
            e[E_SF_T])
    e[E_SF0] = e[E_SF1] = e[E_SF2] = 0.0
    e[E_SF_T] = 0.0


@njit(cache=True)
def _tilt_correction(dt, dvn, dve, dvd, sf0, sf1, sf2, sf_time):
    """Rotation rate (NED, rad/s) taking the IMU's mean specific force onto the GPS one."""
    if dt <= 0:
        return (0.0, 0.0, 0.0)
    g0, g1, g2 = dvn / dt, dve / dt, dvd / dt - GRAVITY_M_S2
    m0, m1, m2 = sf0 / sf_time, sf1 / sf_time, sf2 / sf_time
    ng = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    nm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    if ng < 1.0 or nm < 1.0:  # free fall: no direction to compare
        return (0.0, 0.0, 0.0)
    k = _KP_TILT / (ng * nm)
    return (k * (m1 * g2 - m2 * g1), k * (m2 * g0 - m0 * g2), k * (m0 * g1 - m1 * g0))


# -- the 250 Hz arithmetic, compiled (numba, no fastmath: IEEE operations in source order) ----
@njit(cache=True)
def _remainder(x: float, y: float) -> float:
    """``math.remainder`` (IEEE 754 remainder, exact) for finite ``x`` and ``y`` > 0, as
    CPython computes it; numba has no math.remainder."""
    if not (math.isfinite(x) and math.isfinite(y)) or y == 0.0:
        return math.nan if not math.isnan(x) else x
    absx, absy = abs(x), abs(y)
    m = absx % absy  # both >= 0: Python's % is C's fmod, exact
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half-way: the even multiple
        r = m - 2.0 * ((0.5 * (absx - m)) % absy)
    return math.copysign(1.0, x) * r


@njit(cache=True)
def _predict(qw, qx, qy, qz, fx, fy, fz, gx, gy, gz, heading_rad, dt_s, cn, ce, cd,
             b0, b1, b2, n, e, d, vn, ve, vd, ab0, ab1, ab2, on_ground):
    """One prediction step: attitude (gyro less bias, GPS tilt and heading corrections),
    then position and velocity from the rotated accelerometer. Returns the new quaternion,
    gyro bias, body rates, the specific-force increment and the new position and velocity."""
    # R (body -> NED) of the current attitude
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    r11, r21 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy + wz)
    # heading error about NED down, expressed in body axes (third row of R)
    yaw = math.atan2(r21, r11)
    dyaw = _remainder(heading_rad - yaw, 2.0 * math.pi)
    r31, r32 = 2.0 * (xz - wy), 2.0 * (yz + wx)
    r33 = 1.0 - 2.0 * (xx + yy)
    # the tilt correction of the last GPS fix, NED -> body: R^T c
    cx = r11 * cn + r21 * ce + r31 * cd
    cy = 2.0 * (xy - wz) * cn + (1.0 - 2.0 * (xx + zz)) * ce + r32 * cd
    cz = 2.0 * (xz + wy) * cn + 2.0 * (yz - wx) * ce + r33 * cd
    ki = _KI_GYRO / _KP_TILT * dt_s
    b0, b1, b2 = b0 - ki * cx, b1 - ki * cy, b2 - ki * cz
    p, q, r = gx - b0, gy - b1, gz - b2
    ky = _KP_YAW * dyaw
    ox = p + cx + ky * r31
    oy = q + cy + ky * r32
    oz = r + cz + ky * r33
    h = 0.5 * dt_s
    nw = qw - h * (qx * ox + qy * oy + qz * oz)
    nx = qx + h * (qw * ox + qy * oz - qz * oy)
    ny = qy + h * (qw * oy - qx * oz + qz * ox)
    nz = qz + h * (qw * oz + qx * oy - qy * ox)
    k = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    qw, qx, qy, qz = nw * k, nx * k, ny * k, nz * k
    # translation: a_ned = R f + g, less the learned bias
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    a0 = (1.0 - 2.0 * (yy + zz)) * fx + 2.0 * (xy - wz) * fy + 2.0 * (xz + wy) * fz
    a1 = 2.0 * (xy + wz) * fx + (1.0 - 2.0 * (xx + zz)) * fy + 2.0 * (yz - wx) * fz
    a2 = 2.0 * (xz - wy) * fx + 2.0 * (yz + wx) * fy + (1.0 - 2.0 * (xx + yy)) * fz \
        + GRAVITY_M_S2
    acc0, acc1, acc2 = a0 - ab0, a1 - ab1, a2 - ab2
    n += (vn + 0.5 * acc0 * dt_s) * dt_s
    e += (ve + 0.5 * acc1 * dt_s) * dt_s
    d += (vd + 0.5 * acc2 * dt_s) * dt_s
    if on_ground:  # resting on the ground: zero-velocity update, no drift while landed
        vn = ve = vd = 0.0
        d = GROUND_DOWN_M if d > GROUND_DOWN_M else d  # min(d, GROUND_DOWN_M), NaN kept
    else:
        vn, ve, vd = vn + acc0 * dt_s, ve + acc1 * dt_s, vd + acc2 * dt_s
    return (qw, qx, qy, qz, b0, b1, b2, p, q, r, a0 * dt_s, a1 * dt_s,
            (a2 - GRAVITY_M_S2) * dt_s, n, e, d, vn, ve, vd)


@njit(cache=True)
def _euler_zyx(qw, qx, qy, qz):
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    s = s if s < 1.0 else 1.0  # max(-1.0, min(1.0, s)) as Python evaluates it, NaN included
    pitch = math.asin(s if s > -1.0 else -1.0)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw
