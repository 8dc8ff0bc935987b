"""Vehicle power (W) along a planned motion: the SITL's aero law (firmware_sitl/aero.py), once.

Frame ENU (x east, y north, z up). For a ground velocity v (m/s), acceleration a (m/s²) and wind
w (m/s), differential flatness of a point mass with the airframe's quadratic body drag gives
    V       = v − w                                  air-relative velocity (m/s)
    F       = m (a + g e_z) − D,   n = F / |F|        thrust vector (N) and its direction
    V_n     = V·n,  V_p = V − V_n n                   through the disk / in its plane
    D       = −½ ρ (f_xy |V_p| V_p + f_z |V_n| V_n n) body drag (front = side area f_xy, top f_z)
    P       = 4 P_rotor(|F| / 4, V_n, |V_p|) + P_avionics
with P_rotor from ``aero.rotor_power_template`` (Glauert inflow, induced + climb/propulsive +
profile power), V_n = V sin α and |V_p| = V cos α. D depends on n: ``FIXED_POINT_STEPS``
iterations from n = e_z, as ``aero.level_flight`` iterates the tilt (it reproduces that curve to
< 0.1 W). The four rotors share |F| equally (attitude torques ignored; the separate estimate in
``companion.planning.energy`` refines).

``PowerModel.power_w`` evaluates this on numpy arrays (the compiled ufunc); ``casadi_power``
builds the same law as a CasADi function of (V, a) for IPOPT (CasADi sqrt/fmax through the
template): one law, two evaluators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sitl.aero import AeroConstants, rotor_power_template, rotor_power_w_array
from firmware_sitl.airframe import GRAVITY_M_S2, Airframe, load_airframe

ROTORS = 4
FIXED_POINT_STEPS = 4


@dataclass(frozen=True, slots=True)
class PowerModel:
    """Mass (kg) and the flattened aero constants (drag areas m², rotor numbers) of an airframe."""

    mass_kg: float
    aero: AeroConstants

    @staticmethod
    def of(airframe: Airframe | None = None) -> PowerModel:
        af = airframe if airframe is not None else load_airframe()
        return PowerModel(af.frame.mass_kg, AeroConstants.of(af))

    def thrust_vector_n(self, air_velocity_m_s: np.ndarray, acceleration_m_s2: np.ndarray
                        ) -> np.ndarray:
        """F (N, …×3 ENU) balancing m a, weight and body drag (module docstring)."""
        v = np.asarray(air_velocity_m_s, dtype=float)
        base = self.mass_kg * np.asarray(acceleration_m_s2, dtype=float)
        base = base + np.array([0.0, 0.0, self.mass_kg * GRAVITY_M_S2])
        h = 0.5 * self.aero.air_density_kg_m3
        f = base
        for _ in range(FIXED_POINT_STEPS):
            n = f / np.linalg.norm(f, axis=-1, keepdims=True)
            vn = np.sum(v * n, axis=-1, keepdims=True)
            vp = v - vn * n
            speed_p = np.linalg.norm(vp, axis=-1, keepdims=True)
            f = base + h * (self.aero.drag_area_x_m2 * speed_p * vp
                            + self.aero.drag_area_z_m2 * np.abs(vn) * vn * n)
        return f

    def power_w(self, air_velocity_m_s: np.ndarray, acceleration_m_s2: np.ndarray) -> np.ndarray:
        """Electrical power (W) of the vehicle at air velocities V and accelerations a (…, 3)."""
        v = np.asarray(air_velocity_m_s, dtype=float)
        f = self.thrust_vector_n(v, acceleration_m_s2)
        thrust = np.linalg.norm(f, axis=-1)
        n = f / np.maximum(thrust, 1e-9)[..., None]
        through = np.sum(v * n, axis=-1)
        inplane = np.sqrt(np.maximum(np.sum(v * v, axis=-1) - through * through, 0.0))
        rotor = rotor_power_w_array(thrust / ROTORS, through, inplane, *self.aero.rotor_args)
        return self.aero.avionics_w + ROTORS * rotor

    def hover_power_w(self) -> float:
        return float(self.power_w(np.zeros(3), np.zeros(3)))


def casadi_power(model: PowerModel):
    """CasADi ``Function('power', [V (3), a (3)], [P (W)])`` of the law above (SX inside, so
    ``.map(n)`` evaluates it fast in IPOPT's callbacks). Small ε under the square roots keep
    the derivatives finite at rest."""
    import casadi as ca

    law = rotor_power_template(ca.sqrt, ca.fmax)
    v, a = ca.SX.sym("v_air", 3), ca.SX.sym("a", 3)
    k = model.aero
    h = 0.5 * k.air_density_kg_m3
    base = model.mass_kg * (a + ca.vertcat(0, 0, GRAVITY_M_S2))
    f = base
    for _ in range(FIXED_POINT_STEPS):
        n = f / ca.sqrt(ca.dot(f, f))
        vn = ca.dot(v, n)
        vp = v - vn * n
        f = base + h * (k.drag_area_x_m2 * ca.sqrt(ca.dot(vp, vp) + 1e-6) * vp
                        + k.drag_area_z_m2 * ca.sqrt(vn * vn + 1e-6) * vn * n)
    thrust = ca.sqrt(ca.dot(f, f))
    through = ca.dot(v, f) / thrust
    inplane = ca.sqrt(ca.fmax(ca.dot(v, v) - through * through, 0.0) + 1e-6)
    p = k.avionics_w + ROTORS * law(thrust / ROTORS, through, inplane, *k.rotor_args)
    return ca.Function("power", [v, a], [p])
