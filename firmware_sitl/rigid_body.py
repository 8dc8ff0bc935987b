"""Nonlinear Newton-Euler rigid-body model of the quadcopter (thesis chapter 3), RK4 at 4 ms.

State (a flat tuple of floats, so the 250 Hz hot path allocates nothing else):
    (north_m, east_m, down_m,              position of the centre of mass, NED from home
     v_north, v_east, v_down (m/s),        velocity, NED
     qw, qx, qy, qz,                       attitude quaternion, body FRD -> NED
     p, q, r (rad/s))                      body rates, FRD

Equations (NED, FRD; thrust along -z_body):
    m dv/dt   = m g e_z - R(q) (0, 0, F) + R(q) D_b,   D_b,i = -1/2 rho (C_d A)_i |u_i| u_i
    u         = R(q)^T (v - w)                      air-relative velocity in body axes
    dq/dt     = 1/2 q (x) (0, omega)
    I domega/dt = tau - omega x (I omega)

Differences from the printed thesis, which has typos (GUIDE.md): eq. 3.1's (1,1) entry reads
``c psi c theta - s phi s phi s theta``; the ZXY rotation it intends has ``s phi s psi s theta``,
and its (2,2) entry should be ``c phi c psi`` (printed correctly) with the (3,2) entry ``s phi``.
Eq. 3.3's rotational rows mix Euler-angle rates and products of angles (``theta sin phi``)
where the Euler equations have body rates: the correct terms are (I_yy - I_zz)/I_xx q r,
(I_zz - I_xx)/I_yy p r and (I_xx - I_yy)/I_zz p q, as implemented here. We also integrate the
attitude as a quaternion (no gimbal lock) instead of Euler angles, and work in NED/FRD (MAVLink's
frames) instead of the thesis's z-up world; the + configuration and torque signs follow fig. 3.1.
The thesis's model has no drag; ours is quadratic per body axis on the airspeed (w the wind's
air-mass velocity, NED, held over a step like the force), with the drag areas of the airframe's
[aero] section (firmware_sitl/aero.py, the same law the planner's energy estimate uses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from firmware_sitl.aero import body_air_velocity, drag_accel_ned
from firmware_sitl.airframe import GRAVITY_M_S2, Airframe

State = tuple[float, ...]  # 13 floats, see module docstring


@dataclass(frozen=True, slots=True)
class BodyConstants:
    """The airframe numbers the integrator needs, flattened once."""

    mass_kg: float
    ixx: float
    iyy: float
    izz: float
    drag_x_per_mass_1_m: float  # 1/2 rho (C_d A)_x / m: drag acceleration per (m/s)^2
    drag_y_per_mass_1_m: float
    drag_z_per_mass_1_m: float

    @staticmethod
    def of(af: Airframe) -> BodyConstants:
        f, a = af.frame, af.aero
        h = 0.5 * af.power.air_density_kg_m3 / f.mass_kg
        return BodyConstants(
            f.mass_kg, f.inertia_xx_kg_m2, f.inertia_yy_kg_m2, f.inertia_zz_kg_m2,
            h * a.drag_area_front_m2, h * a.drag_area_side_m2, h * a.drag_area_top_m2,
        )

    @property
    def drag_per_mass_1_m(self) -> tuple[float, float, float]:
        return self.drag_x_per_mass_1_m, self.drag_y_per_mass_1_m, self.drag_z_per_mass_1_m


def initial_state(yaw_rad: float = 0.0) -> State:
    """At rest on the ground at home, level, heading ``yaw_rad``."""
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.cos(yaw_rad / 2), 0.0, 0.0,
            math.sin(yaw_rad / 2), 0.0, 0.0, 0.0)


@njit(cache=True)
def _rates(vn, ve, vd, qw, qx, qy, qz, p, q, r, thrust_n, tx, ty, tz, m, ixx, iyy, izz, wn, we,
           wd, kx, ky, kz):
    """Time derivatives of (v_ned, q, omega): the Newton-Euler equations above."""
    inv_m = 1.0 / m
    # third column of R(q): the body z axis in NED
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    dn, de, dd = drag_accel_ned(vn - wn, ve - we, vd - wd, qw, qx, qy, qz, kx, ky, kz)
    return (
        -thrust_n * r13 * inv_m + dn,
        -thrust_n * r23 * inv_m + de,
        GRAVITY_M_S2 - thrust_n * r33 * inv_m + dd,
        -0.5 * (qx * p + qy * q + qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q - qx * r + qz * p),
        0.5 * (qw * r + qx * q - qy * p),
        (tx - (izz - iyy) * q * r) / ixx,
        (ty - (ixx - izz) * p * r) / iyy,
        (tz - (iyy - ixx) * p * q) / izz,
    )


def step(x: State, thrust_n: float, torque_nm: tuple[float, float, float],
         k: BodyConstants, dt_s: float,
         wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> State:
    """Advance ``dt_s`` by classical RK4 with force, torque and wind held (zero-order hold).

    ``wind_ned_m_s`` is the air mass's velocity (NED, m/s; firmware_sitl.wind). Compiled with
    numba (about 1 us instead of 7 us in plain Python): this runs 250 times per simulated second
    per vehicle and was the largest part of the SITL's step budget.
    """
    tx, ty, tz = torque_nm
    wn, we, wd = wind_ned_m_s
    return _rk4(x, thrust_n, tx, ty, tz, k.mass_kg, k.ixx, k.iyy, k.izz, wn, we, wd,
                k.drag_x_per_mass_1_m, k.drag_y_per_mass_1_m, k.drag_z_per_mass_1_m, dt_s)


@njit(cache=True)
def _rk4(x, thrust_n, tx, ty, tz, m, ixx, iyy, izz, wn, we, wd, kx, ky, kz, dt_s):
    n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r = x
    k = (m, ixx, iyy, izz, wn, we, wd, kx, ky, kz)
    h = 0.5 * dt_s
    a = _rates(vn, ve, vd, qw, qx, qy, qz, p, q, r, thrust_n, tx, ty, tz, *k)
    vn2, ve2, vd2 = vn + h * a[0], ve + h * a[1], vd + h * a[2]
    b = _rates(vn2, ve2, vd2, qw + h * a[3], qx + h * a[4], qy + h * a[5], qz + h * a[6],
               p + h * a[7], q + h * a[8], r + h * a[9], thrust_n, tx, ty, tz, *k)
    vn3, ve3, vd3 = vn + h * b[0], ve + h * b[1], vd + h * b[2]
    c = _rates(vn3, ve3, vd3, qw + h * b[3], qx + h * b[4], qy + h * b[5], qz + h * b[6],
               p + h * b[7], q + h * b[8], r + h * b[9], thrust_n, tx, ty, tz, *k)
    vn4, ve4, vd4 = vn + dt_s * c[0], ve + dt_s * c[1], vd + dt_s * c[2]
    f = _rates(vn4, ve4, vd4, qw + dt_s * c[3], qx + dt_s * c[4], qy + dt_s * c[5],
               qz + dt_s * c[6], p + dt_s * c[7], q + dt_s * c[8], r + dt_s * c[9],
               thrust_n, tx, ty, tz, *k)
    s = dt_s / 6.0
    qw += s * (a[3] + 2.0 * (b[3] + c[3]) + f[3])
    qx += s * (a[4] + 2.0 * (b[4] + c[4]) + f[4])
    qy += s * (a[5] + 2.0 * (b[5] + c[5]) + f[5])
    qz += s * (a[6] + 2.0 * (b[6] + c[6]) + f[6])
    norm = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (
        n + s * (vn + 2.0 * (vn2 + vn3) + vn4),
        e + s * (ve + 2.0 * (ve2 + ve3) + ve4),
        d + s * (vd + 2.0 * (vd2 + vd3) + vd4),
        vn + s * (a[0] + 2.0 * (b[0] + c[0]) + f[0]),
        ve + s * (a[1] + 2.0 * (b[1] + c[1]) + f[1]),
        vd + s * (a[2] + 2.0 * (b[2] + c[2]) + f[2]),
        qw * norm, qx * norm, qy * norm, qz * norm,
        p + s * (a[7] + 2.0 * (b[7] + c[7]) + f[7]),
        q + s * (a[8] + 2.0 * (b[8] + c[8]) + f[8]),
        r + s * (a[9] + 2.0 * (b[9] + c[9]) + f[9]),
    )


def ground_contact(x: State) -> tuple[State, bool]:
    """Flat ground at down = 0: no sinking; resting on it levels the airframe and stops it.

    Returns the corrected state and whether the vehicle is touching the ground. The vehicle
    rests (velocities and rates zeroed, roll and pitch levelled, yaw kept) once it is at or
    below the ground and not moving up; it lifts off as soon as thrust makes v_down negative.
    """
    return _ground_contact(tuple(x))


@njit(cache=True)
def _ground_contact(x):
    """``ground_contact`` compiled (the vehicle's fused step calls it)."""
    if x[2] < 0.0 or (x[2] == 0.0 and x[5] < 0.0):
        return x, False
    if x[5] < 0.0:  # below ground but already climbing out: clamp height only
        return (x[0], x[1], 0.0, x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
                x[12]), True
    yaw = _yaw_of(x[6], x[7], x[8], x[9])
    return (x[0], x[1], 0.0, 0.0, 0.0, 0.0, math.cos(yaw / 2), 0.0, 0.0,
            math.sin(yaw / 2), 0.0, 0.0, 0.0), True


@njit(cache=True)
def _yaw_of(qw, qx, qy, qz):
    """Yaw (rad, ZYX) of the body-to-NED quaternion, as ``yaw_of``."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def euler_zyx(x: State) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX convention, from the state's quaternion."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sp = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(max(-1.0, min(1.0, sp)))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def yaw_of(x: State) -> float:
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def specific_force_body(x: State, thrust_n: float, k: BodyConstants,
                        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
                        ) -> tuple[float, float, float]:
    """What an ideal accelerometer reads (m/s^2, FRD): (thrust + drag) / m in the body frame,
    the drag on the airspeed (vehicle velocity minus ``wind_ned_m_s``) as in ``step``."""
    bx, by, bz = body_air_velocity(x[3] - wind_ned_m_s[0], x[4] - wind_ned_m_s[1],
                                   x[5] - wind_ned_m_s[2], x[6], x[7], x[8], x[9])
    return (-k.drag_x_per_mass_1_m * abs(bx) * bx, -k.drag_y_per_mass_1_m * abs(by) * by,
            -k.drag_z_per_mass_1_m * abs(bz) * bz - thrust_n / k.mass_kg)
