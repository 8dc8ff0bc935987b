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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        # heading error about NED down, expressed in body axes (third row of R)
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        dyaw = math.remainder(heading_rad - yaw, math.tau)
        r31, r32 = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx)
        r33 = 1 - 2 * (qx * qx + qy * qy)
        # the tilt correction of the last GPS fix, NED -> body: R^T c
        cn, ce, cd = self._tilt_rate_ned
        cx = (1 - 2 * (qy * qy + qz * qz)) * cn + 2 * (qx * qy + qw * qz) * ce + r31 * cd
        cy = 2 * (qx * qy - qw * qz) * cn + (1 - 2 * (qx * qx + qz * qz)) * ce + r32 * cd
        cz = 2 * (qx * qz + qw * qy) * cn + 2 * (qy * qz - qw * qx) * ce + r33 * cd
        b = self.gyro_bias
        ki = _KI_GYRO / _KP_TILT * dt_s
        b[0] -= ki * cx
        b[1] -= ki * cy
        b[2] -= ki * cz
        gx, gy, gz = imu.gyro_rad_s
        p, r_q, r = gx - b[0], gy - b[1], gz - b[2]
        self.rates = (p, r_q, r)
        wx = p + cx + _KP_YAW * dyaw * r31
        wy = r_q + cy + _KP_YAW * dyaw * r32
        wz = r + cz + _KP_YAW * dyaw * r33
        h = 0.5 * dt_s
        nw = qw - h * (qx * wx + qy * wy + qz * wz)
        nx = qx + h * (qw * wx + qy * wz - qz * wy)
        ny = qy + h * (qw * wy - qx * wz + qz * wx)
        nz = qz + h * (qw * wz + qx * wy - qy * wx)
        n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self.q = [nw * n, nx * n, ny * n, nz * n]
        # translation: a_ned = R f + g, less the learned bias
        qw, qx, qy, qz = self.q
        a = (
            (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy - qw * qz) * fy
            + 2 * (qx * qz + qw * qy) * fz,
            2 * (qx * qy + qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy
            + 2 * (qy * qz - qw * qx) * fz,
            2 * (qx * qz - qw * qy) * fx + 2 * (qy * qz + qw * qx) * fy
            + (1 - 2 * (qx * qx + qy * qy)) * fz + GRAVITY_M_S2,
        )
        sf = self._sf_sum
        sf[0] += a[0] * dt_s
        sf[1] += a[1] * dt_s
        sf[2] += (a[2] - GRAVITY_M_S2) * dt_s
        self._sf_time += dt_s
        pos, vel, ab = self.pos, self.vel, self.acc_bias
        for i in range(3):
            acc = a[i] - ab[i]
            pos[i] += (vel[i] + 0.5 * acc * dt_s) * dt_s
            vel[i] += acc * dt_s
        if on_ground:  # resting on the ground: zero-velocity update, no drift while landed
            vel[0] = vel[1] = vel[2] = 0.0
            pos[2] = min(pos[2], GROUND_DOWN_M)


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
        qw, qx, qy, qz = self.q
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return NavEstimate(tuple(self.pos), tuple(self.vel), roll, pitch, yaw, self.rates)
