"""The speed along the path: an energy NLP over b = v² at arc-length stations (TOPP-style).

Stations s_0 = 0 < … < s_N = length (m), graded from 5 cm next to every rest point (the ends and
the stops) to ``ds_cap`` on long legs, about ``BLEND_DS_M`` inside blends. Per interval j
(between stations j and j+1, length Δs_j, midpoint tangent t_j and curvature κ_j, ENU):
    a_t,j  = (b_{j+1} − b_j) / (2 Δs_j)                tangential acceleration (m/s², b linear
                                                        in s ⇒ constant on the interval)
    dt_j   = 2 Δs_j / (√b_j + √b_{j+1})                time (s)
    a_j    = a_t,j t_j + ½(b_j + b_{j+1}) κ_j          acceleration (m/s²)
    V_j    = (Δs_j / dt_j) t_j − w                     air velocity (m/s), w the wind
    E      = Σ_j P(V_j, a_j) dt_j                      objective (J), P of ``power.py``
subject to, per station i: b_i ≤ min(v_max², (v_up / t_z)², (v_dn / t_z)²) (vertical speed
limits), a_t² + (b_i |κ_i|)² ≤ a_max² with a_t of both adjacent intervals; per pair of intervals
|a_j − a_{j−1}| ≤ j_max (dt_{j−1} + dt_j)/2 (jerk; a = 0 before the start and after the end);
b = 0 at the rest points; Σ dt ≤ the time budget if given. √ is taken of b + ε (ε = 1e-4 m²/s²)
so derivatives stay finite at rest; the trajectory is later timed without ε.

CasADi (MX graph; the interval energy P·dt is the compiled kernel of ``kernel.py`` mapped over
the intervals) with IPOPT, warm-started
from the heuristic profile ``heuristic_profile`` (best-range speed capped by curvature, vertical
limits and ramps from the rest points). All path data enter as parameters, so one solver is built
per (N, budget or not) and reused. IPOPT returns a local optimum of this non-convex problem.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from companion.planning.errors import Infeasible, SolverFailure, SolverTimeout
from companion.planning.minenergy.kernel import EPS_B, interval_energy
from companion.planning.minenergy.path import BlendedPath
from companion.planning.minenergy.power import PowerModel

REST_DS_M = 0.05  # station spacing next to a rest point (m)
GROWTH = 0.35  # spacing grows by this × the distance to the nearest rest point
BLEND_DS_M = 0.4  # spacing inside blends (m)
LINE_DS_M = 4.0  # largest spacing on straight legs (m), more on very long missions
MAX_STATIONS = 900  # ds_cap grows on long missions to keep N near this
JERK_MARGIN = 0.4  # the C2 time law peaks at ~2.5× the finite-difference jerk (trajectory.py)


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """Limits of the speed problem: speed, vertical speeds (m/s), acceleration (m/s²) and jerk
    (m/s³) norms, and the thrust's tilt (rad; the corridor polynomials keep it, candidates.py)."""

    v_max_m_s: float
    a_max_m_s2: float
    j_max_m_s3: float
    climb_max_m_s: float
    descent_max_m_s: float
    max_tilt_rad: float = math.radians(30.0)


@dataclass(frozen=True, eq=False)
class Stations:
    """Arc lengths (m) and the path's frame there and at interval midpoints (ENU)."""

    s_m: np.ndarray
    tangent: np.ndarray
    curvature_1_m: np.ndarray
    mid_tangent: np.ndarray
    mid_curvature_1_m: np.ndarray
    rest: np.ndarray  # bool per station: b = 0

    @property
    def ds_m(self) -> np.ndarray:
        return np.diff(self.s_m)


@dataclass(frozen=True, eq=False)
class SpeedProfile:
    """b = v² (m²/s²) at the stations, the NLP's energy (J) and time (s), solver facts."""

    b_m2_s2: np.ndarray
    energy_j: float
    duration_s: float
    status: str
    iterations: int
    solve_time_s: float


def _line_points(a: float, b: float, rest: np.ndarray, cap: float) -> list[float]:
    out, x = [], a
    while True:
        d = float(np.min(np.abs(rest - x)))
        x += min(max(REST_DS_M, REST_DS_M + GROWTH * d), cap)
        if x >= b - 0.3 * REST_DS_M:
            return out
        out.append(x)


def make_stations(path: BlendedPath) -> Stations:
    """Station grid of the module docstring (piece boundaries and rest points included)."""
    rest = np.array([0.0, path.length_m, *path.stop_s_m])
    line_len = sum(p.length_m for p in path.pieces if p.table_t is None)
    cap = max(LINE_DS_M, line_len / max(MAX_STATIONS - 100 - 40 * len(rest), 100) * 1.2)
    s: list[float] = [0.0]
    for start, p in zip(path.piece_start_m, path.pieces, strict=True):
        end = start + p.length_m
        if p.table_t is None:
            s += _line_points(start, end, rest, cap)
        else:
            n = max(8, int(np.ceil(p.length_m / BLEND_DS_M)))
            s += list(start + p.length_m * np.arange(1, n) / n)
        s.append(end)
    s_arr = np.unique(np.round(np.asarray(s), 9))
    _, tan, kap, _ = path.frame(s_arr)
    mid = 0.5 * (s_arr[1:] + s_arr[:-1])
    _, mtan, mkap, _ = path.frame(mid)
    is_rest = np.min(np.abs(s_arr[:, None] - rest[None, :]), axis=1) < 1e-6
    return Stations(s_arr, tan, kap, mtan, mkap, is_rest)


def speed_caps_m2_s2(st: Stations, lim: SpeedLimits) -> np.ndarray:
    """Upper bound on b per station: v_max, vertical limits; 0 at rest points."""
    tz = st.tangent[:, 2]
    cap = np.full(len(tz), lim.v_max_m_s ** 2)
    up, dn = tz > 1e-9, tz < -1e-9
    cap[up] = np.minimum(cap[up], (lim.climb_max_m_s / tz[up]) ** 2)
    cap[dn] = np.minimum(cap[dn], (lim.descent_max_m_s / -tz[dn]) ** 2)
    return np.where(st.rest, 0.0, cap)


def best_range_speed_m_s(model: PowerModel, v_max_m_s: float) -> float:
    """Airspeed (m/s) of least energy per metre in steady level flight, at most v_max."""
    v = np.linspace(1.0, max(v_max_m_s, 1.0), 300)
    vel = np.column_stack((v, np.zeros_like(v), np.zeros_like(v)))
    per_m = model.power_w(vel, np.zeros_like(vel)) / v
    return float(v[int(np.argmin(per_m))])


def ramp_profile(st: Stations, cap: np.ndarray, accel_m_s2: float) -> np.ndarray:
    """Largest b ≤ cap with |b_{i+1} − b_i| ≤ 2 a Δs (forward and backward passes) and the
    normal acceleration b|κ| ≤ a: the constant-acceleration TOPP bound of the caps."""
    k = np.linalg.norm(st.curvature_1_m, axis=1)
    b = np.minimum(cap, np.where(k > 1e-9, accel_m_s2 / np.maximum(k, 1e-9), np.inf))
    ds = st.ds_m
    for i in range(len(ds)):
        b[i + 1] = min(b[i + 1], b[i] + 2.0 * accel_m_s2 * ds[i])
    for i in range(len(ds) - 1, -1, -1):
        b[i] = min(b[i], b[i + 1] + 2.0 * accel_m_s2 * ds[i])
    return b


def profile_time_s(st: Stations, b: np.ndarray) -> float:
    v = np.sqrt(np.maximum(b, 0.0))
    return float(np.sum(2.0 * st.ds_m / np.maximum(v[1:] + v[:-1], 1e-9)))


def minimum_time_s(st: Stations, lim: SpeedLimits) -> float:
    """Lower bound on the duration (s): the fastest profile under v, vertical and a limits with
    the whole a_max on the tangent (the jerk bound only adds to it)."""
    return profile_time_s(st, ramp_profile(st, speed_caps_m2_s2(st, lim), lim.a_max_m_s2))


def heuristic_profile(st: Stations, lim: SpeedLimits, cruise_m_s: float) -> np.ndarray:
    """Warm start: cruise at ``cruise_m_s`` capped by the limits, half a_max ramps."""
    cap = np.minimum(speed_caps_m2_s2(st, lim), cruise_m_s ** 2)
    return ramp_profile(st, cap, 0.5 * lim.a_max_m_s2)


@lru_cache(maxsize=16)
def _solver(n_stations: int, budget: bool, model: PowerModel, cpu_limit_s: float):
    """IPOPT solver for N + 1 stations and a CPU time limit (s); parameters: the path data,
    limits, wind and budget."""
    import casadi as ca

    n = n_stations - 1
    b = ca.MX.sym("b", n_stations)
    ds = ca.MX.sym("ds", n)
    tan = ca.MX.sym("tan", 3, n)
    kap = ca.MX.sym("kap", 3, n)
    kst = ca.MX.sym("kst", n_stations)  # |κ| at stations
    wind = ca.MX.sym("wind", 3)
    lims = ca.MX.sym("lims", 2)  # a_max, j_max
    tmax = ca.MX.sym("tmax")
    root = ca.sqrt(b + EPS_B)
    b0, b1 = b[:-1], b[1:]
    dt = 2.0 * ds / (root[:-1] + root[1:])
    at = (b1 - b0) / (2.0 * ds)
    acc = tan * ca.repmat(at.T, 3, 1) + kap * ca.repmat((0.5 * (b0 + b1)).T, 3, 1)
    per_interval = ca.vertcat(ds.T, tan, kap, ca.repmat(wind, 1, n))
    energy = ca.sum2(interval_energy(model).map(n, "serial")(ca.vertcat(b0.T, b1.T),
                                                             per_interval))
    a2 = lims[0] ** 2
    g_acc = ca.vertcat(at ** 2 + (b0 * kst[:-1]) ** 2 - a2, at ** 2 + (b1 * kst[1:]) ** 2 - a2)
    zero = ca.MX.zeros(3, 1)
    acc_pad = ca.horzcat(zero, acc, zero)
    dt_pad = ca.vertcat(0.0, dt, 0.0)
    jump = acc_pad[:, 1:] - acc_pad[:, :-1]
    half = 0.5 * (dt_pad[:-1] + dt_pad[1:])
    g_jerk = ca.sum1(jump ** 2).T - (lims[1] * half) ** 2
    g = ca.vertcat(g_acc, g_jerk)
    if budget:
        g = ca.vertcat(g, ca.sum1(dt) - tmax)
    params = ca.vertcat(ds, ca.vec(tan), ca.vec(kap), kst, wind, lims, tmax)
    nlp = {"x": b, "p": params, "f": energy / 1000.0, "g": g}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            "ipopt.mu_strategy": "adaptive", "ipopt.max_iter": 300,
            "ipopt.max_cpu_time": cpu_limit_s}
    return ca.nlpsol("minenergy_speed", "ipopt", nlp, opts), int(g.shape[0])


def solve_speed(st: Stations, lim: SpeedLimits, model: PowerModel, warm: np.ndarray,
                wind_enu_m_s: np.ndarray, time_budget_s: float | None, time_limit_s: float
                ) -> SpeedProfile:
    """Solve the NLP of the module docstring; ``time_limit_s`` is IPOPT's ``max_cpu_time`` (s;
    the solver is built once per limit, station count and budget flag, then reused)."""
    t0 = time.perf_counter()
    n_st = len(st.s_m)
    solver, n_g = _solver(n_st, time_budget_s is not None, model, round(time_limit_s, 2))
    cap = speed_caps_m2_s2(st, lim)
    lbx = np.where(st.rest, 0.0, min(EPS_B, 1e-6))
    params = np.concatenate((st.ds_m, st.mid_tangent.ravel(), st.mid_curvature_1_m.ravel(),
                             np.linalg.norm(st.curvature_1_m, axis=1), wind_enu_m_s,
                             [lim.a_max_m_s2, JERK_MARGIN * lim.j_max_m_s3],
                             [time_budget_s if time_budget_s is not None else 0.0]))
    sol = solver(x0=np.minimum(warm, cap), p=params, lbx=lbx, ubx=cap, lbg=-np.inf,
                 ubg=np.zeros(n_g))
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    b = np.clip(np.asarray(sol["x"]).ravel(), 0.0, cap)
    if status in ("Infeasible_Problem_Detected", "Restoration_Failed") and time_budget_s:
        raise Infeasible(f"the speed problem is infeasible within the time budget "
                         f"{time_budget_s:.1f} s ({status})", field="time_budget_s")
    if status == "Maximum_CpuTime_Exceeded":
        raise SolverTimeout(f"IPOPT hit the {time_limit_s:.2f} s time limit", field="time_limit_s")
    if not stats.get("success", False) and status != "Solved_To_Acceptable_Level":
        raise SolverFailure(f"IPOPT stopped: {status}", field=None)
    energy = float(sol["f"]) * 1000.0
    return SpeedProfile(b, energy, profile_time_s(st, b), status,
                        int(stats.get("iter_count", -1)), time.perf_counter() - t0)
