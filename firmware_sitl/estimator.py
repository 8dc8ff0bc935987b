"""State estimation from the sensors: what the controller flies on when noise is on.

Attitude: a Mahony complementary filter at 250 Hz. The gyro (less an estimated bias) is
integrated as a quaternion; the accelerometer's specific force is compared with the one expected
from gravity and the GPS-derived acceleration (as ArduPilot's DCM does: a multicopter's
accelerometer alone only sees its own thrust), and the magnetometer heading corrects yaw.

Position and velocity: a third-order complementary filter per NED axis (position, velocity,
accelerometer bias), predicted at 250 Hz from the rotated accelerometer and corrected by GPS
(10 Hz, north/east/down velocity and north/east position) and the barometer (50 Hz, down).
The gains are those of a critically damped filter with time constant tau: k1 = 3/tau,
k2 = 3/tau^2, k3 = 1/tau^3 per second of correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from firmware_sitl.airframe import GRAVITY_M_S2
from firmware_sitl.sensors import GpsFix, ImuSample
from firmware_sitl.types import GeoPoint

_TAU_XY_S = 1.5
_TAU_Z_S = 1.5
_KP_TILT = 0.2  # 1/s, accelerometer tilt correction
_KI_GYRO = 0.01  # 1/s^2, gyro bias learning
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
        self.gps_accel = [0.0, 0.0, 0.0]  # low-passed GPS-derived acceleration, NED
        self._last_gps: GpsFix | None = None
        self.have_position = False

    # -- prediction ----
    def predict(self, imu: ImuSample, heading_rad: float, dt_s: float, on_ground: bool) -> None:
        q = self.q
        fx, fy, fz = imu.specific_force_m_s2
        # expected specific force in the body frame: R^T (a_ned - g_ned)
        an, ae, ad = self.gps_accel if not on_ground else (0.0, 0.0, 0.0)
        en, ee, ed = an, ae, ad - GRAVITY_M_S2
        qw, qx, qy, qz = q
        ex = ((1 - 2 * (qy * qy + qz * qz)) * en + 2 * (qx * qy + qw * qz) * ee
              + 2 * (qx * qz - qw * qy) * ed)
        ey = (2 * (qx * qy - qw * qz) * en + (1 - 2 * (qx * qx + qz * qz)) * ee
              + 2 * (qy * qz + qw * qx) * ed)
        ez = (2 * (qx * qz + qw * qy) * en + 2 * (qy * qz - qw * qx) * ee
              + (1 - 2 * (qx * qx + qy * qy)) * ed)
        nm = math.sqrt(fx * fx + fy * fy + fz * fz) or 1.0
        ne = math.sqrt(ex * ex + ey * ey + ez * ez) or 1.0
        # error = measured x expected (unit vectors): rotates the estimate toward the measurement
        cx = (fy * ez - fz * ey) / (nm * ne)
        cy = (fz * ex - fx * ez) / (nm * ne)
        cz = (fx * ey - fy * ex) / (nm * ne)
        # heading error about NED down, expressed in body axes (third row of R)
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        dyaw = math.remainder(heading_rad - yaw, math.tau)
        dz_b = (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy))
        b = self.gyro_bias
        b[0] -= _KI_GYRO * cx * dt_s
        b[1] -= _KI_GYRO * cy * dt_s
        b[2] -= _KI_GYRO * cz * dt_s
        gx, gy, gz = imu.gyro_rad_s
        p, r_q, r = gx - b[0], gy - b[1], gz - b[2]
        self.rates = (p, r_q, r)
        wx = p + _KP_TILT * cx + _KP_YAW * dyaw * dz_b[0]
        wy = r_q + _KP_TILT * cy + _KP_YAW * dyaw * dz_b[1]
        wz = r + _KP_TILT * cz + _KP_YAW * dyaw * dz_b[2]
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
        pos, vel, ab = self.pos, self.vel, self.acc_bias
        for i in range(3):
            acc = a[i] - ab[i]
            pos[i] += (vel[i] + 0.5 * acc * dt_s) * dt_s
            vel[i] += acc * dt_s
        if on_ground:  # resting on the ground: zero-velocity update, no drift while landed
            vel[0] = vel[1] = vel[2] = 0.0
            pos[2] = min(pos[2], self._ground_down_m)

    _ground_down_m = 0.0

    # -- corrections ----
    def correct_gps(self, fix: GpsFix) -> None:
        if fix.fix_type < 3:
            return
        o = self.origin
        n, e, _ = pymap3d.geodetic2ned(fix.position.latitude_deg, fix.position.longitude_deg,
                                       fix.position.altitude_amsl_m, o.latitude_deg,
                                       o.longitude_deg, o.altitude_amsl_m)
        last, self._last_gps = self._last_gps, fix
        if not self.have_position:
            self.pos[0], self.pos[1] = float(n), float(e)
            self.vel = list(fix.velocity_ned_m_s)
            self.have_position = True
            return
        dt = fix.time_s - last.time_s if last else 0.1
        self._correct(0, float(n), _TAU_XY_S, dt)
        self._correct(1, float(e), _TAU_XY_S, dt)
        kv = min(1.0, 2.0 * dt)
        for i in range(3):
            self.vel[i] += kv * (fix.velocity_ned_m_s[i] - self.vel[i])
        if last is not None and last.fix_type >= 3 and dt > 0:
            k = min(1.0, dt / 0.3)  # 0.3 s low-pass on the GPS-derived acceleration
            for i in range(3):
                raw = (fix.velocity_ned_m_s[i] - last.velocity_ned_m_s[i]) / dt
                self.gps_accel[i] += k * (raw - self.gps_accel[i])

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
