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


class Estimator:
    """Fuses IMU, heading, barometer and GPS into a ``NavEstimate`` relative to ``origin``."""

    def __init__(self, origin: GeoPoint, yaw_rad: float = 0.0) -> None:
        self.origin = origin
        self.q = [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)]
        self.gyro_bias = [0.0, 0.0, 0.0]
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.acc_bias = [0.0, 0.0, 0.0]
        self.rates = (0.0, 0.0, 0.0)
        self._sf_sum = [0.0, 0.0, 0.0]  # integral of the NED specific force since the last fix
        self._sf_time = 0.0
        self._tilt_rate_ned = (0.0, 0.0, 0.0)  # rad/s correction from the last GPS fix
        self._last_gps: GpsFix | None = None
        self.have_position = False

    # -- prediction ----
    def predict(self, imu: ImuSample, heading_rad: float, dt_s: float, on_ground: bool) -> None:
        qw, qx, qy, qz = self.q
        fx, fy, fz = imu.specific_force_m_s2
        gx, gy, gz = imu.gyro_rad_s
        cn, ce, cd = self._tilt_rate_ned
        b, pos, vel, ab = self.gyro_bias, self.pos, self.vel, self.acc_bias
        (qw, qx, qy, qz, b0, b1, b2, p, q, r, s0, s1, s2, n, e, d, vn, ve, vd) = _predict(
            qw, qx, qy, qz, fx, fy, fz, gx, gy, gz, heading_rad, dt_s, cn, ce, cd,
            b[0], b[1], b[2], pos[0], pos[1], pos[2], vel[0], vel[1], vel[2],
            ab[0], ab[1], ab[2], on_ground)
        self.q = [qw, qx, qy, qz]
        self.gyro_bias = [b0, b1, b2]
        self.rates = (p, q, r)
        sf = self._sf_sum
        sf[0] += s0
        sf[1] += s1
        sf[2] += s2
        self._sf_time += dt_s
        self.pos = [n, e, d]
        self.vel = [vn, ve, vd]

    # -- corrections ----
    def correct_gps(self, fix: GpsFix) -> None:
        if fix.fix_type < 3:
            return
        n, e, _ = fix.position_ned_m  # the receiver's solution in our local frame
        last, self._last_gps = self._last_gps, fix
        if not self.have_position:
            self.pos[0], self.pos[1] = float(n), float(e)
            self.vel = list(fix.velocity_ned_m_s)
            self.have_position = True
            return
        dt = fix.time_s - last.time_s if last else 0.1
        self._correct(0, float(n), _TAU_XY_S, dt)
        self._correct(1, float(e), _TAU_XY_S, dt)
        kv = min(1.0, 0.5 * dt)
        for i in range(3):
            self.vel[i] += kv * (fix.velocity_ned_m_s[i] - self.vel[i])
        if last is not None and last.fix_type >= 3 and self._sf_time > 0:
            self._tilt_rate_ned = self._tilt_correction(fix, last)
        self._sf_sum = [0.0, 0.0, 0.0]
        self._sf_time = 0.0

    def _tilt_correction(self, fix: GpsFix, last: GpsFix) -> tuple[float, float, float]:
        """Rotation rate (NED, rad/s) taking the IMU's mean specific force onto the GPS one."""
        dt = fix.time_s - last.time_s
        if dt <= 0:
            return (0.0, 0.0, 0.0)
        g = [(fix.velocity_ned_m_s[i] - last.velocity_ned_m_s[i]) / dt for i in range(3)]
        g[2] -= GRAVITY_M_S2
        m = [x / self._sf_time for x in self._sf_sum]
        ng = math.sqrt(sum(x * x for x in g))
        nm = math.sqrt(sum(x * x for x in m))
        if ng < 1.0 or nm < 1.0:  # free fall: no direction to compare
            return (0.0, 0.0, 0.0)
        k = _KP_TILT / (ng * nm)
        return (k * (m[1] * g[2] - m[2] * g[1]), k * (m[2] * g[0] - m[0] * g[2]),
                k * (m[0] * g[1] - m[1] * g[0]))

    def correct_baro(self, altitude_amsl_m: float, dt_s: float) -> None:
        self._correct(2, self.origin.altitude_amsl_m - altitude_amsl_m, _TAU_Z_S, dt_s)

    def _correct(self, axis: int, measured: float, tau_s: float, dt_s: float) -> None:
        err = measured - self.pos[axis]
        self.pos[axis] += min(1.0, 3.0 / tau_s * dt_s) * err
        self.vel[axis] += 3.0 / tau_s**2 * dt_s * err
        self.acc_bias[axis] -= 1.0 / tau_s**3 * dt_s * err

    # -- output ----
    def estimate(self) -> NavEstimate:
        roll, pitch, yaw = _euler_zyx(*self.q)
        return NavEstimate(tuple(self.pos), tuple(self.vel), roll, pitch, yaw, self.rates)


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
