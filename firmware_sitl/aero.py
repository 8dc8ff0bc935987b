"""Forward-flight rotor power and body drag: the one energy model of the SITL and the planner.

Per rotor, in the air mass (airspeed, not ground speed; V the vehicle's velocity relative to the
air, n the rotor's thrust direction, up through the disk):
    V sin α = V·n              (through the disk, + when the air comes from above: climb, or
                                forward flight with the disk tilted into the wind)
    V cos α = |V − (V·n) n|    (in the disk plane)
    v_h     = sqrt(T / (2 ρ A))                                  hover induced velocity
    v_i     = v_h² / sqrt((V cos α)² + (V sin α + v_i)²)         Glauert's inflow (Leishman,
                                                                 *Principles of Helicopter
                                                                 Aerodynamics*, eq. 5.9-5.10)
    P_rotor = κ T v_i + T V sin α + P_0(T) (1 + 4.65 μ²)         induced + climb/propulsive
                                                                 + profile (Leishman eq. 5.41)
    μ       = V cos α / (Ω R),  Ω = sqrt(T / k_F),  P_0(T) = P_0h (T / T_h)^1.5 (P_0 ∝ Ω³)
    P_elec  = P_rotor / η_motor,   summed over the rotors, + avionics.
The term T V sin α is the useful power: summed over the rotors it is V·F_thrust, the rate of
work against gravity (climb), against the body drag (propulsion) and into kinetic energy. Body
drag therefore costs its V·D through the tilt it asks of the thrust vector, without a separate
term. Body drag is quadratic per body axis, D_i = −½ ρ (C_d A)_i |V_i| V_i (FRD).

Calibration: P_0h comes from the figure of merit at hover, FM = P_ideal / (κ P_ideal + P_0h),
so hover power is exactly the momentum-theory value T^1.5 / sqrt(2ρA) / (FM η) as before.
Descent faster than the hover inflow (vortex ring state, V sin α < −v_h) is outside momentum
theory; the inflow is clamped there (V sin α ≥ −v_h) and the rotor never generates power.

The law is written once (``rotor_power_template``): ``rotor_power_w`` is it compiled with numba
for the SITL's step, ``rotor_power_w_array`` the same compiled code as a numpy ufunc for the
planner's vectorised estimates, and the planner's optimiser builds it with CasADi operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, vectorize

from firmware_sitl.airframe import GRAVITY_M_S2, Airframe

NEWTON_STEPS = 4  # Glauert iterations: relative residual < 1e-8 over Vt 0..25, Vn -8..12 m/s
PROFILE_MU_FACTOR = 4.65  # Leishman eq. 5.41 (1 + 4.65 mu^2), advance ratio mu


@dataclass(frozen=True, slots=True)
class AeroConstants:
    """The airframe's aerodynamic numbers, flattened once (SI units)."""

    air_density_kg_m3: float
    disk_area_m2: float
    tip_radius_m: float
    k_f_n_s2: float  # T = k_F Omega^2
    induced_factor: float  # kappa
    profile_hover_w: float  # P_0h per rotor at hover thrust
    hover_thrust_n: float  # per rotor
    motor_esc_efficiency: float
    avionics_w: float
    drag_area_x_m2: float  # C_d A along body x (front)
    drag_area_y_m2: float  # body y (side)
    drag_area_z_m2: float  # body z (top)

    @staticmethod
    def of(af: Airframe) -> AeroConstants:
        p, r, a = af.power, af.rotor, af.aero
        rho, area = p.air_density_kg_m3, r.disk_area_m2
        t_hover = af.weight_n / 4.0
        ideal = t_hover ** 1.5 / math.sqrt(2.0 * rho * area)
        profile = ideal * (1.0 / p.figure_of_merit - a.induced_power_factor)
        return AeroConstants(rho, area, r.diameter_m / 2.0, r.thrust_coefficient_n_s2,
                             a.induced_power_factor, profile, t_hover, p.motor_esc_efficiency,
                             p.avionics_power_w, a.drag_area_front_m2, a.drag_area_side_m2,
                             a.drag_area_top_m2)

    @property
    def rotor_args(self) -> tuple[float, ...]:
        """The constants ``rotor_power_w`` takes after (thrust, v_through, v_inplane)."""
        return (self.air_density_kg_m3, self.disk_area_m2, self.tip_radius_m, self.k_f_n_s2,
                self.induced_factor, self.profile_hover_w, self.hover_thrust_n,
                self.motor_esc_efficiency)


def rotor_power_template(sqrt, fmax):
    """The rotor power law written once over the operations ``sqrt`` and ``fmax`` it needs, so
    that numba compiles it for the SITL (math.sqrt, max) and CasADi builds it symbolically for
    the planner (casadi.sqrt, casadi.fmax): one model, not two copies of it."""

    def rotor_power_w(thrust_n, v_through_m_s, v_inplane_m_s, rho, area, radius, k_f, kappa,
                      p0_hover, t_hover, eta):
        """Electrical power (W) of one rotor at thrust T > 0 (N) with the air arriving at
        V sin α (``v_through``, m/s) and V cos α (``v_inplane``, m/s); module docstring.
        Glauert's v_i by Newton's method on f(v) = v sqrt(Vt² + (Vn + v)²) − v_h², started one
        fixed-point step from the exact axial solution v_ax = −Vn/2 + sqrt(Vn²/4 + v_h²)."""
        vh2 = thrust_n / (2.0 * rho * area)
        vh = sqrt(vh2)
        vn = fmax(v_through_m_s, -vh)  # vortex ring state clamp (module docstring)
        vt2 = v_inplane_m_s * v_inplane_m_s
        v_axial = sqrt(0.25 * vn * vn + vh2) - 0.5 * vn
        vi = vh2 / sqrt(vt2 + (vn + v_axial) * (vn + v_axial))
        for _ in range(NEWTON_STEPS):
            w = vn + vi
            s = sqrt(vt2 + w * w + 1e-9 * vh2)  # > 0 even where Vn + v_i = 0
            vi = fmax(vi - (vi * s - vh2) / (s + vi * w / s), 1e-3 * vh)
        omega_r = sqrt(thrust_n / k_f) * radius
        mu = v_inplane_m_s / omega_r
        ratio = thrust_n / t_hover
        profile = p0_hover * ratio * sqrt(ratio) * (1.0 + PROFILE_MU_FACTOR * mu * mu)
        return fmax(kappa * thrust_n * vi + thrust_n * vn + profile, profile) / eta

    return rotor_power_w


_rotor_power_py = rotor_power_template(math.sqrt, max)
_rotor_power_jit = njit(_rotor_power_py)


@njit
def rotor_power_w(thrust_n, v_through_m_s, v_inplane_m_s, rho, area, radius, k_f, kappa,
                  p0_hover, t_hover, eta):
    """Electrical power (W) of one rotor (compiled); 0 at zero thrust."""
    if thrust_n <= 1e-9:
        return 0.0
    return _rotor_power_jit(thrust_n, v_through_m_s, v_inplane_m_s, rho, area, radius, k_f,
                            kappa, p0_hover, t_hover, eta)


@vectorize(["float64(float64, float64, float64, float64, float64, float64, float64, float64,"
            " float64, float64, float64)"])
def rotor_power_w_array(thrust_n, v_through_m_s, v_inplane_m_s, rho, area, radius, k_f, kappa,
                        p0_hover, t_hover, eta):
    """``rotor_power_w`` broadcast over numpy arrays (the same compiled scalar code)."""
    return rotor_power_w(thrust_n, v_through_m_s, v_inplane_m_s, rho, area, radius, k_f, kappa,
                         p0_hover, t_hover, eta)


def disk_inflow_m_s(air_velocity, thrust_direction) -> tuple[np.ndarray, np.ndarray]:
    """(V sin α, V cos α) in m/s for air-relative velocities V (…, 3) and unit thrust
    directions n (…, 3) in any one frame: V·n and |V − (V·n) n|."""
    v = np.asarray(air_velocity, dtype=float)
    n = np.asarray(thrust_direction, dtype=float)
    through = np.sum(v * n, axis=-1)
    inplane = np.linalg.norm(v - through[..., None] * n, axis=-1)
    return through, inplane


def vehicle_power_w(k: AeroConstants, thrusts_n, v_through_m_s, v_inplane_m_s) -> np.ndarray:
    """Electrical power (W) of the vehicle: rotors (…, 4) thrusts sharing one disk inflow
    (…,) plus avionics. The rotors of a small quadcopter see the same free stream."""
    t = np.asarray(thrusts_n, dtype=float)
    vn = np.asarray(v_through_m_s, dtype=float)[..., None]
    vt = np.asarray(v_inplane_m_s, dtype=float)[..., None]
    return k.avionics_w + np.sum(rotor_power_w_array(t, vn, vt, *k.rotor_args), axis=-1)


def level_flight(k: AeroConstants, mass_kg: float, airspeed_m_s) -> dict[str, np.ndarray]:
    """Steady level flight at airspeed V (m/s, array): thrust balances weight and drag (front
    area, the body pitched by θ so its x axis sees V cos θ and its z axis V sin θ).

    Returns power (W), tilt (rad), total thrust (N) and energy per metre (J/m)."""
    v = np.atleast_1d(np.asarray(airspeed_m_s, dtype=float))
    w = mass_kg * GRAVITY_M_S2
    theta = np.zeros_like(v)
    for _ in range(20):  # fixed point on the tilt: drag depends on the body's attitude
        vx, vz = v * np.cos(theta), v * np.sin(theta)
        drag_x = 0.5 * k.air_density_kg_m3 * k.drag_area_x_m2 * vx * vx
        drag_z = 0.5 * k.air_density_kg_m3 * k.drag_area_z_m2 * vz * vz
        horizontal = drag_x * np.cos(theta) + drag_z * np.sin(theta)
        vertical = w - drag_x * np.sin(theta) + drag_z * np.cos(theta)
        theta = np.arctan2(horizontal, vertical)
    thrust = np.hypot(horizontal, vertical)
    through, inplane = v * np.sin(theta), v * np.cos(theta)
    power = vehicle_power_w(k, np.repeat((thrust / 4.0)[:, None], 4, axis=1), through, inplane)
    with np.errstate(divide="ignore"):
        per_m = np.where(v > 0, power / np.maximum(v, 1e-9), np.inf)
    return {"airspeed_m_s": v, "power_w": power, "tilt_rad": theta, "thrust_n": thrust,
            "energy_j_per_m": per_m}


def body_drag_n(k: AeroConstants, air_velocity_body_m_s: tuple[float, float, float],
                ) -> tuple[float, float, float]:
    """Quadratic body drag (N, body FRD) for the air-relative velocity in body axes."""
    vx, vy, vz = air_velocity_body_m_s
    h = 0.5 * k.air_density_kg_m3
    return (-h * k.drag_area_x_m2 * abs(vx) * vx, -h * k.drag_area_y_m2 * abs(vy) * vy,
            -h * k.drag_area_z_m2 * abs(vz) * vz)


# -- compiled kernels for the SITL's 4 ms step (plain floats in, plain floats out) ----

@njit(cache=True)
def body_air_velocity(van, vae, vad, qw, qx, qy, qz):
    """The air-relative velocity (m/s, NED: vehicle velocity minus wind) in body FRD axes,
    R(q)ᵀ v_air for the body-to-NED quaternion q."""
    return (
        (1.0 - 2.0 * (qy * qy + qz * qz)) * van + 2.0 * (qx * qy + qw * qz) * vae
        + 2.0 * (qx * qz - qw * qy) * vad,
        2.0 * (qx * qy - qw * qz) * van + (1.0 - 2.0 * (qx * qx + qz * qz)) * vae
        + 2.0 * (qy * qz + qw * qx) * vad,
        2.0 * (qx * qz + qw * qy) * van + 2.0 * (qy * qz - qw * qx) * vae
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * vad,
    )


@njit(cache=True)
def drag_accel_ned(van, vae, vad, qw, qx, qy, qz, kx, ky, kz):
    """Body drag over mass (m/s², NED) for the air-relative velocity v_air (NED, m/s): per body
    axis −k_i |v_i| v_i with k_i = ½ ρ (C_d A)_i / m (1/m), rotated back to NED."""
    bx, by, bz = body_air_velocity(van, vae, vad, qw, qx, qy, qz)
    fx, fy, fz = -kx * abs(bx) * bx, -ky * abs(by) * by, -kz * abs(bz) * bz
    return (
        (1.0 - 2.0 * (qy * qy + qz * qz)) * fx + 2.0 * (qx * qy - qw * qz) * fy
        + 2.0 * (qx * qz + qw * qy) * fz,
        2.0 * (qx * qy + qw * qz) * fx + (1.0 - 2.0 * (qx * qx + qz * qz)) * fy
        + 2.0 * (qy * qz - qw * qx) * fz,
        2.0 * (qx * qz - qw * qy) * fx + 2.0 * (qy * qz + qw * qx) * fy
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * fz,
    )


@njit(cache=True)
def drag_accel_ned_euler(van, vae, vad, roll, pitch, yaw, kx, ky, kz):
    """``drag_accel_ned`` with the attitude as ZYX Euler angles (rad), as the autopilot has it."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return drag_accel_ned(van, vae, vad, cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                          cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, kx, ky, kz)


@njit
def quad_power_w(t1, t2, t3, t4, van, vae, vad, qw, qx, qy, qz, rho, area, radius, k_f, kappa,
                 p0_hover, t_hover, eta):
    """Electrical power (W) of the four rotors (no avionics) at thrusts t1..t4 (N), the vehicle
    moving at v_air (NED, m/s) relative to the air with attitude q: the disk inflow is
    V sin α = −v_air,body z (thrust along −z_body) and V cos α = |(v_x, v_y)_body|."""
    bx, by, bz = body_air_velocity(van, vae, vad, qw, qx, qy, qz)
    vn, vt = -bz, math.sqrt(bx * bx + by * by)
    return (rotor_power_w(t1, vn, vt, rho, area, radius, k_f, kappa, p0_hover, t_hover, eta)
            + rotor_power_w(t2, vn, vt, rho, area, radius, k_f, kappa, p0_hover, t_hover, eta)
            + rotor_power_w(t3, vn, vt, rho, area, radius, k_f, kappa, p0_hover, t_hover, eta)
            + rotor_power_w(t4, vn, vt, rho, area, radius, k_f, kappa, p0_hover, t_hover, eta))
