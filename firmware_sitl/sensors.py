"""Sensor models: MPU6050 IMU, HMC5883L heading, MS5611 barometer, NEO-M8 GPS over WGS-84.

Noise is seedable (numpy ``default_rng(seed)``, drawn in blocks so the 250 Hz path is cheap)
and can be switched off (``noise=False``): then every
reading is exact, GPS included. GPS error is a slowly varying second-order Gauss-Markov process
(a first-order one of correlation time ``gps_correlation_time_s`` seen through a 20 s lag, so it
is smooth: atmosphere and multipath change the solution gradually) plus a little white noise:
that is how a NEO-M8 wanders, ~2 m horizontal RMS but only decimetres from one minute to the
next, without the step-to-step jumps a first-order process would add at 10 Hz. Geodesy goes
through pymap3d (in ``geodesy.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sitl.airframe import Airframe
from firmware_sitl.types import GeoPoint


@dataclass(frozen=True, slots=True)
class ImuSample:
    gyro_rad_s: tuple[float, float, float]  # body FRD
    specific_force_m_s2: tuple[float, float, float]  # body FRD, what the accelerometer reads


@dataclass(frozen=True, slots=True)
class GpsFix:
    """A receiver solution, kept in the local NED frame of the origin where the model makes
    it; telemetry converts it to WGS-84 when GPS_RAW_INT is due (``Vehicle.ned_to_geodetic``)
    instead of a geodetic round trip at every 10 Hz fix."""

    time_s: float
    fix_type: int  # GPS_FIX_TYPE: 0 no GPS, 1 no fix, 3 3D fix
    satellites: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    eph_m: float
    epv_m: float


GPS_SMOOTHING_S = 20.0  # lag of the second stage of the GPS error process


class _Normals:
    """Standard normal draws from a seeded numpy generator, served from 4096-sample blocks."""

    def __init__(self, seed: int) -> None:
        self._gen = np.random.default_rng(seed)
        self._block: list[float] = []

    def gauss(self, mean: float, sigma: float) -> float:
        if not self._block:
            self._block = self._gen.standard_normal(4096).tolist()
        return mean + sigma * self._block.pop()

    def six(self) -> list[float]:
        """Six standard normals at once (one IMU sample's noise)."""
        if len(self._block) < 6:
            self._block = self._gen.standard_normal(4096).tolist()
        out = self._block[-6:]
        del self._block[-6:]
        return out


class Sensors:
    """Produces sensor readings from the true state at each sensor's own rate."""

    def __init__(self, af: Airframe, origin: GeoPoint, seed: int, noise: bool) -> None:
        s = af.sensors
        self.cfg = s
        self.origin = origin
        self.noise = noise
        self.rng = _Normals(seed)
        g = self.rng.gauss
        self.gyro_bias = tuple(g(0.0, s.gyro_bias_rad_s) if noise else 0.0 for _ in range(3))
        self.accel_bias = tuple(g(0.0, s.accel_bias_m_s2) if noise else 0.0 for _ in range(3))
        self.gps_period_s = 1.0 / s.gps_rate_hz
        self.baro_period_s = 1.0 / s.baro_rate_hz
        self._gps_drive = [g(0.0, s.gps_horizontal_sigma_m), g(0.0, s.gps_horizontal_sigma_m),
                           g(0.0, s.gps_vertical_sigma_m)] if noise else [0.0, 0.0, 0.0]
        self._gps_error = list(self._gps_drive)
        self._next_gps_s = 0.0
        self._next_baro_s = 0.0
        self.gps_enabled = True
        self.gps_first_fix_s = 1.0  # cold-start time to first fix (sim seconds)

    def imu(self, gyro_true: tuple[float, ...], force_true: tuple[float, ...]) -> ImuSample:
        if not self.noise:
            return ImuSample(tuple(gyro_true), tuple(force_true))
        n0, n1, n2, n3, n4, n5 = self.rng.six()
        sg, sa = self.cfg.gyro_noise_rad_s, self.cfg.accel_noise_m_s2
        bg, ba = self.gyro_bias, self.accel_bias
        return ImuSample(
            (gyro_true[0] + bg[0] + sg * n0, gyro_true[1] + bg[1] + sg * n1,
             gyro_true[2] + bg[2] + sg * n2),
            (force_true[0] + ba[0] + sa * n3, force_true[1] + ba[1] + sa * n4,
             force_true[2] + ba[2] + sa * n5),
        )

    def heading(self, yaw_true_rad: float) -> float:
        """Tilt-compensated magnetometer heading (rad, true north; declination applied)."""
        if not self.noise:
            return yaw_true_rad
        return yaw_true_rad + self.rng.gauss(0.0, self.cfg.mag_noise_rad)

    def baro(self, time_s: float, down_m: float) -> float | None:
        """Barometric altitude AMSL (m) when a sample is due, else None."""
        if time_s < self._next_baro_s:
            return None
        self._next_baro_s = time_s + self.baro_period_s
        n = self.rng.gauss(0.0, self.cfg.baro_noise_m) if self.noise else 0.0
        return self.origin.altitude_amsl_m - down_m + n

    def gps(self, time_s: float, ned_m: tuple[float, float, float],
            vel_ned: tuple[float, float, float]) -> GpsFix | None:
        """A GPS fix when one is due (gps_rate_hz), else None."""
        if time_s < self._next_gps_s:
            return None
        self._next_gps_s = time_s + self.gps_period_s
        if not self.gps_enabled:
            return GpsFix(time_s, 0, 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 99.99, 99.99)
        if time_s < self.gps_first_fix_s:
            return GpsFix(time_s, 1, 3, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 99.99, 99.99)
        err, drive, vel = self._gps_error, self._gps_drive, vel_ned
        if self.noise:
            s, g = self.cfg, self.rng.gauss
            a = math.exp(-self.gps_period_s / s.gps_correlation_time_s)
            q = math.sqrt(1.0 - a * a)
            lag = self.gps_period_s / GPS_SMOOTHING_S
            sig = (s.gps_horizontal_sigma_m, s.gps_horizontal_sigma_m, s.gps_vertical_sigma_m)
            for i in range(3):
                drive[i] = a * drive[i] + q * g(0.0, sig[i])
                err[i] += lag * (drive[i] - err[i])
            w, sv = s.gps_white_noise_m, s.gps_velocity_noise_m_s
            n = (ned_m[0] + err[0] + g(0.0, w), ned_m[1] + err[1] + g(0.0, w),
                 ned_m[2] + err[2] + g(0.0, 2.0 * w))
            vel = (vel[0] + g(0.0, sv), vel[1] + g(0.0, sv), vel[2] + g(0.0, 2.0 * sv))
        else:
            n = ned_m
        eph = 0.9 if self.noise else 0.5
        return GpsFix(time_s, 3, self.cfg.gps_satellites, n, vel, eph, 1.5 * eph)
