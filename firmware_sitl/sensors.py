"""Sensor models: MPU6050 IMU, HMC5883L heading, MS5611 barometer, the airframe's GPS receiver
(NEO-M8 by default, a ZED-F9P with RTK as the option) over WGS-84.

Noise is seedable (numpy ``default_rng(seed)``, drawn in blocks so the 250 Hz path is cheap)
and can be switched off (``noise=False``): then every
reading is exact, GPS included. GPS error is a slowly varying second-order Gauss-Markov process
(a first-order one of correlation time ``gps_correlation_time_s`` seen through a 20 s lag, so it
is smooth: atmosphere and multipath change the solution gradually) plus a little white noise:
that is how a NEO-M8 wanders, ~2 m horizontal RMS but only decimetres from one minute to the
next, without the step-to-step jumps a first-order process would add at 10 Hz; the RTK receiver
the same process at centimetres. Geodesy goes
through pymap3d (in ``geodesy.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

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
    fix_type: int  # GPS_FIX_TYPE: 0 no GPS, 1 no fix, 3 3D fix, 6 RTK fixed
    satellites: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    eph_m: float
    epv_m: float


GPS_SMOOTHING_S = 20.0  # lag of the second stage of the GPS error process


NORMALS_BLOCK = 4096  # standard normals drawn at a time

# the sensors' numbers in one float64 array (``Sensors.k``) for the compiled readings below
(S_GYRO_BIAS_X, S_GYRO_BIAS_Y, S_GYRO_BIAS_Z,  # rad/s, FRD
 S_ACCEL_BIAS_X, S_ACCEL_BIAS_Y, S_ACCEL_BIAS_Z,  # m/s^2, FRD
 S_GYRO_SIGMA, S_ACCEL_SIGMA, S_MAG_SIGMA, S_BARO_SIGMA,  # rad/s, m/s^2, rad, m
 S_ORIGIN_AMSL, S_BARO_PERIOD, S_NEXT_BARO,  # m; s; the next barometer sample is due at (s)
 S_NOISE,  # 1.0: noisy readings, 0.0: exact
 ) = range(14)
S_SIZE = 14


class _Normals:
    """Standard normal draws from a seeded numpy generator, served from the end of
    4096-sample blocks (the order a list's ``pop`` gives). ``block``, ``next_block`` (drawn
    ahead: the generator's sequence is the same) and ``state`` (samples left in ``block``, and
    1.0 when compiled code moved ``next_block`` in) are shared with the compiled step, which
    draws through ``draw``/``draw_six``; ``after_compiled`` then draws the next block."""

    def __init__(self, seed: int) -> None:
        self._gen = np.random.default_rng(seed)
        self.block = np.zeros(NORMALS_BLOCK)
        self.next_block = self._gen.standard_normal(NORMALS_BLOCK)
        self.state = np.zeros(2)

    def after_compiled(self) -> None:
        """Draw the next block if compiled code started the one drawn ahead."""
        if self.state[1] != 0.0:
            self._gen.standard_normal(NORMALS_BLOCK, out=self.next_block)
            self.state[1] = 0.0

    def gauss(self, mean: float, sigma: float) -> float:
        x = draw(self.block, self.next_block, self.state)
        self.after_compiled()
        return mean + sigma * x

    def six(self) -> list[float]:
        """Six standard normals at once (one IMU sample's noise)."""
        out = list(draw_six(self.block, self.next_block, self.state))
        self.after_compiled()
        return out


@njit(cache=True)
def _refill(block, next_block, state):
    block[:] = next_block
    state[0] = NORMALS_BLOCK
    state[1] = 1.0


@njit(cache=True)
def draw(block, next_block, state):
    """One standard normal (``_Normals``: the last of the block; an empty block refills)."""
    if state[0] == 0.0:
        _refill(block, next_block, state)
    n = int(state[0]) - 1
    state[0] = n
    return block[n]


@njit(cache=True)
def draw_six(block, next_block, state):
    """Six standard normals in block order; fewer than six left: a fresh block (the rest of
    the old one is never used, as the list-based generator had it)."""
    if state[0] < 6.0:
        _refill(block, next_block, state)
    n = int(state[0]) - 6
    state[0] = n
    return block[n], block[n + 1], block[n + 2], block[n + 3], block[n + 4], block[n + 5]


@njit(cache=True)
def imu_reading(k, block, next_block, state, p, q, r, fx, fy, fz):
    """(gyro FRD rad/s, specific force FRD m/s^2) as six floats from the true ones."""
    if k[S_NOISE] == 0.0:
        return p, q, r, fx, fy, fz
    n0, n1, n2, n3, n4, n5 = draw_six(block, next_block, state)
    sg, sa = k[S_GYRO_SIGMA], k[S_ACCEL_SIGMA]
    return (p + k[S_GYRO_BIAS_X] + sg * n0, q + k[S_GYRO_BIAS_Y] + sg * n1,
            r + k[S_GYRO_BIAS_Z] + sg * n2, fx + k[S_ACCEL_BIAS_X] + sa * n3,
            fy + k[S_ACCEL_BIAS_Y] + sa * n4, fz + k[S_ACCEL_BIAS_Z] + sa * n5)


@njit(cache=True)
def heading_reading(k, block, next_block, state, yaw_true_rad):
    """Magnetometer heading (rad) from the true yaw."""
    if k[S_NOISE] == 0.0:
        return yaw_true_rad
    return yaw_true_rad + (0.0 + k[S_MAG_SIGMA] * draw(block, next_block, state))


@njit(cache=True)
def baro_reading(k, block, next_block, state, time_s, down_m):
    """(due, barometric altitude AMSL in m): due False between samples (baro_rate_hz)."""
    if time_s < k[S_NEXT_BARO]:
        return False, 0.0
    k[S_NEXT_BARO] = time_s + k[S_BARO_PERIOD]
    n = 0.0 + k[S_BARO_SIGMA] * draw(block, next_block, state) if k[S_NOISE] != 0.0 else 0.0
    return True, k[S_ORIGIN_AMSL] - down_m + n


@njit(cache=True)
def gps_error(block, next_block, state, drive, err, a, q, lag, sigma_h, sigma_v, white_m,
              vel_sigma_m_s, n, e, d, vn, ve, vd):
    """One fix's receiver solution (NED m, m/s) from the true position and velocity: the
    Gauss-Markov drive (``a``, ``q``) seen through the smoothing lag (``lag``) updates ``drive``
    and ``err`` in place, plus white noise (module docstring)."""
    for i in range(3):
        sig = sigma_v if i == 2 else sigma_h
        drive[i] = a * drive[i] + q * (0.0 + sig * draw(block, next_block, state))
        err[i] += lag * (drive[i] - err[i])
    n = n + err[0] + (0.0 + white_m * draw(block, next_block, state))
    e = e + err[1] + (0.0 + white_m * draw(block, next_block, state))
    d = d + err[2] + (0.0 + 2.0 * white_m * draw(block, next_block, state))
    vn = vn + (0.0 + vel_sigma_m_s * draw(block, next_block, state))
    ve = ve + (0.0 + vel_sigma_m_s * draw(block, next_block, state))
    vd = vd + (0.0 + 2.0 * vel_sigma_m_s * draw(block, next_block, state))
    return n, e, d, vn, ve, vd


class Sensors:
    """Produces sensor readings from the true state at each sensor's own rate."""

    def __init__(self, af: Airframe, origin: GeoPoint, seed: int, noise: bool,
                 gps_receiver: str | None = None) -> None:
        s = af.sensors
        self.cfg = s
        self.gps_receiver = gr = af.gps(gps_receiver)
        self.origin = origin
        self.noise = noise
        self.rng = _Normals(seed)
        g = self.rng.gauss
        self.gyro_bias = tuple(g(0.0, s.gyro_bias_rad_s) if noise else 0.0 for _ in range(3))
        self.accel_bias = tuple(g(0.0, s.accel_bias_m_s2) if noise else 0.0 for _ in range(3))
        self.gps_period_s = 1.0 / gr.rate_hz
        self.baro_period_s = 1.0 / s.baro_rate_hz
        self._gps_drive = np.array(
            [g(0.0, gr.horizontal_sigma_m), g(0.0, gr.horizontal_sigma_m),
             g(0.0, gr.vertical_sigma_m)] if noise else [0.0, 0.0, 0.0])  # m, NED
        self._gps_error = self._gps_drive.copy()  # m, NED
        self._next_gps_s = 0.0
        self.gps_enabled = True
        self.gps_first_fix_s = 1.0  # cold-start time to first fix (sim seconds)
        self.k = np.array((*self.gyro_bias, *self.accel_bias, s.gyro_noise_rad_s,
                           s.accel_noise_m_s2, s.mag_noise_rad, s.baro_noise_m,
                           origin.altitude_amsl_m, self.baro_period_s, 0.0, float(noise)))

    def imu(self, gyro_true: tuple[float, ...], force_true: tuple[float, ...]) -> ImuSample:
        r = self.rng
        g0, g1, g2, f0, f1, f2 = imu_reading(self.k, r.block, r.next_block, r.state,
                                             *gyro_true, *force_true)
        r.after_compiled()
        return ImuSample((g0, g1, g2), (f0, f1, f2))

    def heading(self, yaw_true_rad: float) -> float:
        """Tilt-compensated magnetometer heading (rad, true north; declination applied)."""
        r = self.rng
        h = heading_reading(self.k, r.block, r.next_block, r.state, yaw_true_rad)
        r.after_compiled()
        return h

    def baro(self, time_s: float, down_m: float) -> float | None:
        """Barometric altitude AMSL (m) when a sample is due, else None."""
        r = self.rng
        due, alt = baro_reading(self.k, r.block, r.next_block, r.state, time_s, down_m)
        r.after_compiled()
        return alt if due else None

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
        vel, gr = vel_ned, self.gps_receiver
        if self.noise:
            r = self.rng
            a = math.exp(-self.gps_period_s / gr.correlation_time_s)
            q = math.sqrt(1.0 - a * a)
            lag = self.gps_period_s / GPS_SMOOTHING_S
            n0, n1, n2, v0, v1, v2 = gps_error(
                r.block, r.next_block, r.state, self._gps_drive, self._gps_error, a, q, lag,
                gr.horizontal_sigma_m, gr.vertical_sigma_m, gr.white_noise_m,
                gr.velocity_noise_m_s, *ned_m, *vel)
            r.after_compiled()
            n, vel = (n0, n1, n2), (v0, v1, v2)
        else:
            n = ned_m
        eph = gr.accuracy_h_m if self.noise else min(gr.accuracy_h_m, 0.5)
        return GpsFix(time_s, gr.fix_type, gr.satellites, n, vel, eph, 1.5 * eph)
