"""Electrical energy (Wh) and mean power (W) of a planned trajectory, two ways (thesis 6.4).

FAST (``estimate_energy_fast``): differential flatness through the SITL's own airframe, mixer and
power law (firmware_sitl/aero.py, the one energy model), vectorised over the samples. In NED
with body FRD (firmware_sitl.rigid_body), the air mass moving at w (constant, optional):
    f     = m (g e_z − a) + R D_b(Rᵀ (v − w)) = F b3       thrust vector (N); F collective, b3
            D_b,i = −½ ρ (C_d A)_i |u_i| u_i                 body z; quadratic body drag on the
                                                             airspeed, solved for R by a fixed
                                                             point (drag depends on attitude)
    ḟ     = −m j + Ḋ,  f̈ = −m s + D̈                        (j jerk, s snap; D's derivatives by
                                                             differences along the samples)
    ḃ3    = (ḟ − Ḟ b3) / F,  Ḟ = b3·ḟ
    x_b   = (y_c × b3)/|·|, y_b = b3 × x_b         ZYX attitude with yaw ψ, y_c = (−sin ψ, cos ψ, 0)
    p     = −y_b·ḃ3,  q = x_b·ḃ3,  r = (ψ̇ cos θ − q sin φ) / cos φ    (ZYX kinematics)
    ω̇     from snap (p, q; r by differences) or by finite differences of ω
    τ     = I ω̇ + ω × I ω                        (Euler, thesis eq. 3.3 corrected as rigid_body)
    T_1..4 = mix(F, τ) with the SITL's saturation
    P     = Σ P_rotor(T_i, V sin α, V cos α) + P_avionics   (aero.rotor_power_w_array)
            V sin α = (v − w)·(−b3), V cos α = |(v − w) − (V sin α)(−b3)|   (disk inflow)
What the SITL draws beyond this ideal tracker was measured and is left out: the controller's
attitude activity on noisy sensors (+0.1 % in hover and cruise), the motor lag (30 ms, fed
forward by the SITL), the tracking lag in a wind the autopilot does not know (energy-neutral at
steady speed). The estimate is checked against SITL flights within 3 % per mission
(tests/unit/test_energy_vs_sitl.py).

FAITHFUL (``estimate_energy_faithful``): flies the reference through the SITL vehicle, its PD
cascade and its battery at 4 ms steps (firmware_sitl.track, as thesis 6.4 integrates the rotor
forces every δt = 0.004 s); gives the electrical energy drawn and the tracking error too.

Frames, the one place they are converted: planning works in local ENU (x east, y north, z up,
metres), yaw ψ_enu counter-clockwise from east (rad); the SITL in NED (x north, y east, z down)
with yaw ψ_ned clockwise from north. For every vector (position, velocity, acceleration, jerk,
snap) v_ned = (v_y, v_x, −v_z) and back (the map is its own inverse); ψ_ned = π/2 − ψ_enu.
Two-column inputs are horizontal (x, y) at constant altitude. Without yaw the nose points north
(ψ_ned = 0), as the SITL's vehicles start.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.planning.errors import InvalidInput, PlanningError
from firmware_sitl.aero import AeroConstants, vehicle_power_w
from firmware_sitl.airframe import GRAVITY_M_S2, Airframe, load_airframe
from firmware_sitl.motors import RotorConstants
from firmware_sitl.power import PowerModel

Frame = Literal["enu", "ned"]
SITL_STEP_S = 0.004  # the SITL's control and integration step (thesis attitude loop), s
DEFAULT_HOVER_ALTITUDE_M = 3.0  # the thesis's flights are at 3-4 m
DRAG_FIXED_POINT_TOL_N = 1e-9  # thrust ↔ drag-attitude fixed point: change in f between iterates
DRAG_FIXED_POINT_MAX_ITERATIONS = 40  # it contracts by ~0.04-0.2 per step up to 25 m/s airspeed


class EnergyEstimateError(PlanningError):
    """The faithful flight could not be run (take-off or setpoints refused by the SITL)."""

    cause = "energy_estimate_failed"


def enu_to_ned(vectors: np.ndarray) -> np.ndarray:
    """(…, 3) ENU vectors → NED: (north, east, down) = (y, x, −z). Also NED → ENU."""
    v = np.asarray(vectors, dtype=float)
    return np.stack((v[..., 1], v[..., 0], -v[..., 2]), axis=-1)


ned_to_enu = enu_to_ned


def yaw_enu_to_ned(yaw_rad: np.ndarray | float) -> np.ndarray:
    """ψ_ned = π/2 − ψ_enu (rad); also the inverse."""
    return np.pi / 2.0 - np.asarray(yaw_rad, dtype=float)


yaw_ned_to_enu = yaw_enu_to_ned


@dataclass(frozen=True, eq=False)
class EnergyEstimate:
    """Electrical energy of one flight over [t_0, t_end] and what it says about the vehicle.

    ``power_w`` is sampled at ``t_s`` (s from the first sample). ``saturated_fraction`` is the
    share of samples with a rotor at its thrust limit — the estimate is then a bound, not a
    prediction. Tilt and saturation come from the fast estimate only (None when faithful);
    tracking errors (m, true position vs reference) from the faithful one only.
    """

    method: str
    energy_wh: float
    mean_power_w: float
    duration_s: float
    peak_power_w: float
    hover_power_w: float
    max_tilt_rad: float | None
    saturated_fraction: float | None
    t_s: np.ndarray
    power_w: np.ndarray
    rms_error_m: float | None = None
    max_error_m: float | None = None
    final_error_m: float | None = None

    @property
    def excess_over_hover_pct(self) -> float:
        """Mean power above the SITL airframe's hover power, %."""
        return 100.0 * (self.mean_power_w / self.hover_power_w - 1.0)

    def summary(self) -> dict[str, float | str | None]:
        """Scalars only, JSON-ready."""
        return {
            "method": self.method, "energy_wh": self.energy_wh,
            "mean_power_w": self.mean_power_w, "duration_s": self.duration_s,
            "peak_power_w": self.peak_power_w, "hover_power_w": self.hover_power_w,
            "max_tilt_deg": None if self.max_tilt_rad is None
            else float(np.degrees(self.max_tilt_rad)),
            "saturated_fraction": self.saturated_fraction, "rms_error_m": self.rms_error_m,
            "max_error_m": self.max_error_m, "final_error_m": self.final_error_m,
        }


@dataclass(frozen=True, eq=False)
class TrajectorySamples:
    """A trajectory sampled at increasing times ``t_s`` (s), local ENU (m, m/s, m/s², …).

    ``jerk_m_s3``, ``snap_m_s4`` and ``yaw_rad`` (ENU, rad) are optional. Build one from a plan
    with ``from_polynomial`` or ``from_held`` (the 4 ms grid suits both estimates).
    """

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    jerk_m_s3: np.ndarray | None = None
    snap_m_s4: np.ndarray | None = None
    yaw_rad: np.ndarray | None = None

    @staticmethod
    def from_polynomial(trajectory, dt_s: float = SITL_STEP_S, *,
                        yaw_column: bool = False) -> TrajectorySamples:
        """Sample a ``PiecewisePolynomial`` (ENU columns x, y[, z]) every ``dt_s`` (s).

        ``yaw_column``: the last column is yaw (rad, ENU), as ``plan_min_derivative`` appends
        it when given ``yaw_rad``.
        """
        t = _grid(trajectory.duration_s, dt_s)
        pos, vel, acc, jerk = trajectory.sample_all(t)
        snap = trajectory.sample(t, 4)
        dim = pos.shape[1] - int(yaw_column)
        if dim not in (2, 3):
            raise InvalidInput(f"need 2 or 3 position columns, got {dim}", field="trajectory")
        yaw = pos[:, dim] if yaw_column else None
        return TrajectorySamples(t, pos[:, :dim], vel[:, :dim], acc[:, :dim], jerk[:, :dim],
                                 snap[:, :dim], yaw)

    @staticmethod
    def from_held(t_s: np.ndarray, position_m: np.ndarray, velocity_m_s: np.ndarray,
                  acceleration_m_s2: np.ndarray, dt_s: float = SITL_STEP_S,
                  blend_s: float = 0.1) -> TrajectorySamples:
        """Densify a discrete double-integrator plan (eq. 7.5: u_k held over [t_k, t_k+1)).

        Position and velocity are the exact piecewise-quadratic motion. The held acceleration
        jumps at every step, which no vehicle can follow (its attitude would jump): the
        acceleration given to the estimates is a centred moving average over ``blend_s`` (s,
        about the attitude loop's settling time), and jerk its finite difference.
        """
        t_k = np.asarray(t_s, dtype=float)
        r, v, u = (np.atleast_2d(np.asarray(x, dtype=float))
                   for x in (position_m, velocity_m_s, acceleration_m_s2))
        if t_k.ndim != 1 or t_k.size < 2 or not (r.shape == v.shape == u.shape
                                                 and r.shape[0] == t_k.size):
            raise InvalidInput("held samples need matching shapes (K,), (K, D)", field="t_s")
        t = _grid(float(t_k[-1] - t_k[0]), dt_s) + t_k[0]
        k = np.clip(np.searchsorted(t_k, t, side="right") - 1, 0, t_k.size - 2)
        tau = (t - t_k[k])[:, None]
        acc = u[k]
        pos = r[k] + v[k] * tau + 0.5 * acc * tau**2
        vel = v[k] + acc * tau
        acc = np.where((t >= t_k[-1])[:, None], 0.0, acc)  # at rest after the goal
        width = max(1, int(round(blend_s / dt_s)))
        if width > 1:
            kernel = np.ones(width) / width
            padded = np.pad(acc, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
            acc = np.column_stack([np.convolve(padded[:, i], kernel, mode="valid")
                                   for i in range(acc.shape[1])])
        jerk = np.gradient(acc, t, axis=0)
        return TrajectorySamples(t - t_k[0], pos, vel, acc, jerk)

    def fast(self, airframe: Airframe | None = None,
             wind_m_s: np.ndarray | None = None) -> EnergyEstimate:
        """``estimate_energy_fast`` of these samples (ENU; ``wind_m_s`` ENU m/s)."""
        return estimate_energy_fast(self.t_s, self.position_m, self.velocity_m_s,
                                    self.acceleration_m_s2, self.jerk_m_s3, self.yaw_rad,
                                    snap_m_s4=self.snap_m_s4, airframe=airframe,
                                    wind_m_s=wind_m_s)

    def faithful(self, **kwargs) -> EnergyEstimate:
        """``estimate_energy_faithful`` of these samples (ENU); keyword options pass through."""
        return estimate_energy_faithful(self.t_s, self.position_m, self.velocity_m_s,
                                        self.acceleration_m_s2, self.yaw_rad, **kwargs)


def _grid(duration_s: float, dt_s: float) -> np.ndarray:
    if not np.isfinite(dt_s) or dt_s <= 0.0:
        raise InvalidInput(f"dt_s must be finite and > 0, got {dt_s!r}", field="dt_s")
    n = max(1, int(np.ceil(duration_s / dt_s - 1e-9)))
    return np.minimum(np.arange(n + 1) * dt_s, duration_s)


# -- input validation ----

def _times(t_s: object) -> np.ndarray:
    try:
        t = np.asarray(t_s, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("t_s is not numeric", field="t_s") from None
    if t.ndim != 1 or t.size < 2:
        raise InvalidInput(f"t_s must be 1-D with ≥ 2 samples, got shape {t.shape}", field="t_s")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        raise InvalidInput("t_s must be finite and strictly increasing", field="t_s")
    return t


def _vectors(x: object, n: int, field: str) -> np.ndarray:
    """(n, 2|3) finite array → (n, 3); two columns get z = 0 (constant altitude)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{field} is not numeric", field=field) from None
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] not in (2, 3):
        raise InvalidInput(f"{field} must have shape ({n}, 2|3), got {a.shape}", field=field)
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        raise InvalidInput(f"{field} is NaN or infinite", field=f"{field}[{bad[0][0]}]")
    return a if a.shape[1] == 3 else np.column_stack((a, np.zeros(n)))


def _yaw(yaw: object, n: int) -> np.ndarray | None:
    if yaw is None:
        return None
    try:
        y = np.asarray(yaw, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("yaw is not numeric", field="yaw") from None
    if y.shape != (n,) or not np.all(np.isfinite(y)):
        raise InvalidInput(f"yaw must be {n} finite angles (rad)", field="yaw")
    return np.unwrap(y)


def _wind(wind_m_s: object, frame: str) -> np.ndarray | None:
    """A constant wind vector (3,) in ``frame`` → NED (m/s), or None."""
    if wind_m_s is None:
        return None
    try:
        w = np.asarray(wind_m_s, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("wind_m_s is not numeric", field="wind_m_s") from None
    if w.shape not in ((2,), (3,)) or not np.all(np.isfinite(w)):
        raise InvalidInput(f"wind_m_s must be 2 or 3 finite numbers (m/s), got {w.shape}",
                           field="wind_m_s")
    w = np.append(w, 0.0) if w.shape == (2,) else w
    return w if frame == "ned" else enu_to_ned(w)


def _to_ned(frame: str, *vectors: np.ndarray | None) -> list[np.ndarray | None]:
    if frame not in ("enu", "ned"):
        raise InvalidInput(f"frame must be 'enu' or 'ned', got {frame!r}", field="frame")
    if frame == "ned":
        return list(vectors)
    return [None if v is None else enu_to_ned(v) for v in vectors]


# -- fast estimate ----

def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(v, axis=1)
    return v / norm[:, None], norm


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def mix_vectorised(thrust_n: np.ndarray, torque_nm: np.ndarray, rc: RotorConstants) -> np.ndarray:
    """``firmware_sitl.motors.mix`` on arrays: (N,), (N, 3) FRD → rotor thrusts (N, 4), N.

    Same + layout, same priorities (yaw shed first) and per-rotor clamp as the SITL's mixer.
    """
    base = 0.25 * thrust_n
    roll = torque_nm[:, 0] * (0.5 / rc.arm_m)
    pitch = torque_nm[:, 1] * (0.5 / rc.arm_m)
    yaw = torque_nm[:, 2] * (0.25 / rc.torque_to_thrust_m)
    t_min, t_max = rc.thrust_min_n, rc.thrust_max_n
    room = np.maximum(0.0, np.minimum.reduce((
        base - np.abs(pitch) - t_min, t_max - base - np.abs(roll),
        base - np.abs(roll) - t_min, t_max - base - np.abs(pitch))))
    yaw = np.clip(yaw, -room, room)
    rotors = np.column_stack((base + pitch - yaw, base + roll + yaw, base - pitch - yaw,
                              base - roll + yaw))
    return np.clip(rotors, t_min, t_max)


@dataclass(frozen=True, eq=False)
class FlatState:
    """What an ideal tracker needs at each sample (NED world, FRD body, SI units), from flatness.

    ``rotation[k]`` maps body FRD to NED (columns x_b, y_b, b3); rates, angular accelerations
    and torques are body FRD; ``rotor_thrust_n`` (N, 4) after the SITL mixer's saturation;
    ``air_velocity_frd_m_s`` the airspeed vector in body axes (m/s).
    """

    thrust_n: np.ndarray
    rotation: np.ndarray
    rates_frd_rad_s: np.ndarray
    angular_acc_frd_rad_s2: np.ndarray
    torque_frd_nm: np.ndarray
    rotor_thrust_n: np.ndarray
    air_velocity_frd_m_s: np.ndarray

    @property
    def disk_inflow_m_s(self) -> tuple[np.ndarray, np.ndarray]:
        """(V sin α, V cos α) per sample (m/s): thrust along −z body (aero module docstring)."""
        u = self.air_velocity_frd_m_s
        return -u[:, 2], np.hypot(u[:, 0], u[:, 1])

    @property
    def tilt_rad(self) -> np.ndarray:
        return np.arccos(np.clip(self.rotation[:, 2, 2], -1.0, 1.0))


def _attitude(b3: np.ndarray, yaw_ned_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body x and y axes (NED) for body z ``b3`` and ZYX yaw ψ."""
    y_c = np.column_stack((-np.sin(yaw_ned_rad), np.cos(yaw_ned_rad), np.zeros(b3.shape[0])))
    x_b, _ = _unit(np.cross(y_c, b3))
    return x_b, np.cross(b3, x_b)


def _thrust_vector(acc_ned: np.ndarray, air_ned: np.ndarray, yaw_ned_rad: np.ndarray,
                   af: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """f = m (g e_z − a) + D(v_air) with the quadratic body drag in the attitude f itself sets
    (fixed point from the drag-free attitude); returns f (N, NED) and the airspeed in body
    axes (m/s) at that attitude."""
    m, a = af.frame.mass_kg, af.aero
    half_rho_area = 0.5 * af.power.air_density_kg_m3 * np.array(
        [a.drag_area_front_m2, a.drag_area_side_m2, a.drag_area_top_m2])
    base = m * (np.array([0.0, 0.0, GRAVITY_M_S2]) - acc_ned)
    f = base
    for _ in range(DRAG_FIXED_POINT_MAX_ITERATIONS):
        if np.any(f[:, 2] <= 1e-6 * m):
            raise InvalidInput("the trajectory asks for free fall or inverted flight "
                               "(thrust would not point up)", field="acc_m_s2")
        b3, _ = _unit(f)
        x_b, y_b = _attitude(b3, yaw_ned_rad)
        u = np.column_stack((_dot(air_ned, x_b), _dot(air_ned, y_b), _dot(air_ned, b3)))
        drag_body = -half_rho_area * np.abs(u) * u
        f, previous = base + (drag_body[:, :1] * x_b + drag_body[:, 1:2] * y_b
                              + drag_body[:, 2:] * b3), f
        if np.max(np.abs(f - previous)) < DRAG_FIXED_POINT_TOL_N:
            break
    if np.any(f[:, 2] <= 1e-6 * m):
        raise InvalidInput("the trajectory asks for free fall or inverted flight "
                           "(thrust would not point up)", field="acc_m_s2")
    b3, _ = _unit(f)
    x_b, y_b = _attitude(b3, yaw_ned_rad)
    return f, np.column_stack((_dot(air_ned, x_b), _dot(air_ned, y_b), _dot(air_ned, b3)))


def flat_state(t_s: np.ndarray, vel_ned: np.ndarray, acc_ned: np.ndarray, jerk_ned: np.ndarray,
               snap_ned: np.ndarray | None, yaw_ned_rad: np.ndarray,
               airframe: Airframe, wind_ned_m_s: np.ndarray | None = None) -> FlatState:
    """Thrust, attitude, body rates, torques and rotor thrusts (module docstring equations).

    Arrays are validated NED (N, 3) and (N,); ``wind_ned_m_s`` the air mass's constant velocity
    (3,), NED m/s. Raises InvalidInput where the thrust would not point up (free fall, inverted
    flight), where the attitude is undefined.
    """
    af, n = airframe, t_s.size
    m = af.frame.mass_kg
    inertia = np.array([af.frame.inertia_xx_kg_m2, af.frame.inertia_yy_kg_m2,
                        af.frame.inertia_zz_kg_m2])
    wind = np.zeros(3) if wind_ned_m_s is None else np.asarray(wind_ned_m_s, dtype=float)
    f, air_body = _thrust_vector(acc_ned, vel_ned - wind, yaw_ned_rad, af)
    drag = f - m * (np.array([0.0, 0.0, GRAVITY_M_S2]) - acc_ned)
    drag_dot = np.gradient(drag, t_s, axis=0) if n > 2 else np.zeros_like(drag)
    b3, thrust = _unit(f)
    f_dot = -m * jerk_ned + drag_dot
    thrust_dot = _dot(b3, f_dot)
    b3_dot = (f_dot - thrust_dot[:, None] * b3) / thrust[:, None]
    x_b, y_b = _attitude(b3, yaw_ned_rad)
    p = -_dot(y_b, b3_dot)
    q = _dot(x_b, b3_dot)
    roll = np.arctan2(y_b[:, 2], b3[:, 2])
    pitch = -np.arcsin(np.clip(x_b[:, 2], -1.0, 1.0))
    r = (np.gradient(yaw_ned_rad, t_s) * np.cos(pitch) - q * np.sin(roll)) / np.cos(roll)
    omega = np.column_stack((p, q, r))
    if snap_ned is None:
        omega_dot = np.gradient(omega, t_s, axis=0)
    else:
        drag_ddot = np.gradient(drag_dot, t_s, axis=0) if n > 2 else np.zeros_like(drag)
        f_ddot = -m * snap_ned + drag_ddot
        thrust_ddot = _dot(b3_dot, f_dot) + _dot(b3, f_ddot)
        b3_ddot = (f_ddot - thrust_ddot[:, None] * b3
                   - 2.0 * thrust_dot[:, None] * b3_dot) / thrust[:, None]
        omega_world = p[:, None] * x_b + q[:, None] * y_b + r[:, None] * b3
        x_b_dot, y_b_dot = np.cross(omega_world, x_b), np.cross(omega_world, y_b)
        omega_dot = np.column_stack((
            -(_dot(y_b_dot, b3_dot) + _dot(y_b, b3_ddot)),
            _dot(x_b_dot, b3_dot) + _dot(x_b, b3_ddot),
            np.gradient(r, t_s)))
    torque = inertia * omega_dot + np.cross(omega, inertia * omega)
    rotors = mix_vectorised(thrust, torque, RotorConstants.of(af))
    return FlatState(thrust, np.stack((x_b, y_b, b3), axis=2), omega, omega_dot, torque, rotors,
                     air_body)


def estimate_energy_fast(
    t_s: np.ndarray,
    pos_m: np.ndarray,
    vel_m_s: np.ndarray,
    acc_m_s2: np.ndarray,
    jerk_m_s3: np.ndarray | None = None,
    yaw_rad: np.ndarray | None = None,
    frame: Frame = "enu",
    *,
    snap_m_s4: np.ndarray | None = None,
    airframe: Airframe | None = None,
    wind_m_s: np.ndarray | None = None,
) -> EnergyEstimate:
    """Energy (Wh) and power (W) of an ideally tracked trajectory by differential flatness.

    Samples (N, 2|3) at times t_s (N,) in ``frame`` (see module docstring for ENU ↔ NED). Jerk
    defaults to finite differences of the acceleration, angular accelerations to finite
    differences of the body rates unless snap is given. ``wind_m_s``: the air mass's constant
    velocity (3,) in ``frame`` (m/s; ENU by default: (5, 0, 0) is a west wind blowing east);
    airspeed, not ground speed, drives drag and power. Energy is the trapezoid integral of the
    power over [t_0, t_N-1]. Raises InvalidInput on malformed input.
    """
    t = _times(t_s)
    n = t.size
    pos = _vectors(pos_m, n, "pos_m")
    vel = _vectors(vel_m_s, n, "vel_m_s")
    acc = _vectors(acc_m_s2, n, "acc_m_s2")
    jerk = None if jerk_m_s3 is None else _vectors(jerk_m_s3, n, "jerk_m_s3")
    snap = None if snap_m_s4 is None else _vectors(snap_m_s4, n, "snap_m_s4")
    yaw = _yaw(yaw_rad, n)
    _, vel, acc, jerk, snap = _to_ned(frame, pos, vel, acc, jerk, snap)
    yaw_ned = np.zeros(n) if yaw is None else (yaw if frame == "ned" else yaw_enu_to_ned(yaw))
    if jerk is None:
        jerk = np.gradient(acc, t, axis=0)
    af = airframe or _default_airframe()
    wind = _wind(wind_m_s, frame)
    state = flat_state(t, vel, acc, jerk, snap, yaw_ned, af, wind)
    rc = RotorConstants.of(af)
    rotors = state.rotor_thrust_n
    power = vehicle_power_w(AeroConstants.of(af), rotors, *state.disk_inflow_m_s)
    saturated = np.any((rotors <= rc.thrust_min_n + 1e-9) | (rotors >= rc.thrust_max_n - 1e-9),
                       axis=1)
    return _estimate("fast", t - t[0], power, af, float(np.max(state.tilt_rad)),
                     float(np.mean(saturated)))


def _estimate(method: str, t: np.ndarray, power: np.ndarray, af: Airframe,
              max_tilt_rad: float | None, saturated_fraction: float | None,
              **errors: float) -> EnergyEstimate:
    duration = float(t[-1] - t[0])
    energy_j = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    return EnergyEstimate(method, energy_j / 3600.0, energy_j / duration, duration,
                          float(np.max(power)), hover_power_w(af), max_tilt_rad,
                          saturated_fraction, t, power, **errors)


_AIRFRAME: Airframe | None = None


def _default_airframe() -> Airframe:
    global _AIRFRAME
    if _AIRFRAME is None:
        _AIRFRAME = load_airframe()
    return _AIRFRAME


def hover_power_w(airframe: Airframe | None = None) -> float:
    """Electrical power (W) in hover in still air: four rotors at m g / 4 through the SITL's
    PowerModel (firmware_sitl.aero's law)."""
    af = airframe or _default_airframe()
    return PowerModel.of(af).electrical_power_w((af.hover_thrust_per_rotor_n,) * 4, armed=True)


# -- faithful estimate ----

def estimate_energy_faithful(
    t_s: np.ndarray,
    pos_m: np.ndarray,
    vel_m_s: np.ndarray,
    acc_m_s2: np.ndarray,
    yaw_rad: np.ndarray | None = None,
    frame: Frame = "enu",
    *,
    noise: bool = False,
    seed: int = 0,
    hover_altitude_m: float | None = None,
    setpoint_rate_hz: float = 250.0,
    tail_s: float = 0.5,
    wind_m_s: np.ndarray | None = None,
    turbulence_m_s: float = 0.0,
) -> EnergyEstimate:
    """Fly the trajectory in the SITL (vehicle, PD cascade, motors, battery at 4 ms) and measure.

    ``wind_m_s`` (3,) in ``frame``, m/s, and ``turbulence_m_s`` set the SITL's SIM_WIND_*
    parameters before take-off (firmware_sitl.wind); the autopilot is not told the wind.

    The vehicle takes off to ``hover_altitude_m`` (default: the start's height if 3-D and
    ≥ 1 m, else 3 m), settles, then tracks the samples relative to their first position,
    resampled (linearly) onto the 4 ms grid and streamed at ``setpoint_rate_hz``. Energy, mean
    and peak power and the tracking errors cover [t_0, t_N-1]; ``final_error_m`` is after a
    further ``tail_s`` of hold. With ``noise`` the sensors are noisy and the errors include the
    GPS bias (the controller tracks its estimate, ~1-2 m off the truth). Raises InvalidInput on
    malformed input, EnergyEstimateError if the SITL refuses the flight.
    """
    from firmware_sitl.track import fly_reference, hover_vehicle
    from firmware_sitl.vehicle import VehicleConfig
    from firmware_sitl.wind import settings_for_velocity

    t = _times(t_s)
    n = t.size
    pos = _vectors(pos_m, n, "pos_m")
    three_d = np.asarray(pos_m).shape[1] == 3
    vel = _vectors(vel_m_s, n, "vel_m_s")
    acc = _vectors(acc_m_s2, n, "acc_m_s2")
    yaw = _yaw(yaw_rad, n)
    if not np.isfinite(setpoint_rate_hz) or setpoint_rate_hz <= 0.0:
        raise InvalidInput("setpoint_rate_hz must be > 0", field="setpoint_rate_hz")
    if hover_altitude_m is None:
        z0 = (pos[0, 2] if frame == "enu" else -pos[0, 2]) if three_d else 0.0
        hover_altitude_m = float(z0) if z0 >= 1.0 else DEFAULT_HOVER_ALTITUDE_M
    pos, vel, acc = _to_ned(frame, pos, vel, acc)
    yaw_ned = np.zeros(n) if yaw is None else (yaw if frame == "ned" else yaw_enu_to_ned(yaw))
    duration = float(t[-1] - t[0])
    grid = _grid(duration, SITL_STEP_S) + t[0]
    rel = pos - pos[0]
    table = np.column_stack([np.interp(grid, t, col) for col in
                             (*rel.T, *vel.T, *acc.T, yaw_ned, np.gradient(yaw_ned, t))])
    last = len(grid) - 1

    def reference(time_s: float):
        row = table[min(int(round(time_s / SITL_STEP_S)), last)]
        return ((row[0], row[1], row[2]), (row[3], row[4], row[5]), (row[6], row[7], row[8]),
                float(row[9]), float(row[10]))

    wind = _wind(wind_m_s, frame)
    settings = settings_for_velocity((0.0, 0.0, 0.0) if wind is None else tuple(wind),
                                     float(turbulence_m_s))
    params = {"SIM_WIND_SPD": settings.speed_m_s, "SIM_WIND_DIR": settings.from_direction_deg,
              "SIM_WIND_DIR_Z": settings.vertical_direction_deg,
              "SIM_WIND_TURB": settings.turbulence_m_s}
    try:
        vehicle = hover_vehicle(VehicleConfig(noise=noise, seed=seed), hover_altitude_m,
                                params=params)
        track = fly_reference(vehicle, reference, duration, setpoint_rate_hz, tail_s)
    except RuntimeError as exc:
        raise EnergyEstimateError(f"SITL flight failed: {exc}") from exc
    inside = track.t_s <= duration + 1e-9
    tt = np.concatenate(([0.0], track.t_s[inside]))
    power = np.concatenate((track.power_w[:1], track.power_w[inside]))
    error = track.error_m[inside]
    return _estimate("faithful", tt, power, vehicle.airframe, None, None,
                     rms_error_m=float(np.sqrt(np.mean(error**2))),
                     max_error_m=float(np.max(error)), final_error_m=track.final_error_m)
