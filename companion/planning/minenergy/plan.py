"""``plan_min_energy``: the least-energy flight of a waypoint mission near its polyline.

Path–speed decomposition (ENU, metres, seconds):
1. path (``path.py``): the polyline with G2 Bézier corner blends inside ``waypoint_radius_m``
   and ``corridor_m``; with a ``home`` the flight starts ``liftoff_height_m`` above it (the
   autopilot's vertical take-off does that part) and climbs along the first leg; it ends
   ``liftoff_height_m`` above the landing point (``finish="land"``: below the last waypoint,
   descending along the last leg; ``"rtl"``: the planner flies the leg home itself,
   descending) — the autopilot's LAND does the last metres;
2. speed (``speed.py``): IPOPT minimises Σ P dt of the SITL's power law over b = v² at stations
   under speed, vertical-speed, acceleration and jerk bounds, rest at both ends, optional budget;
3. trajectory (``trajectory.py``): quintic time law, 50 Hz samples, a check on a 200 Hz grid
   and a uniform time stretch if any bound is exceeded;
4. candidates (``candidates.py``): minimum-acceleration polynomials through the same points
   kept in the corridor (limit-tight, and capped at the best-range speed), timed for least
   energy; the least-energy candidate that keeps every limit, the corridor and the obstacles'
   distance is the plan (``method`` says which, ``candidates`` lists them all). Steps 2–3 run
   when no polynomial candidate holds, or on request.
Energy (Wh) and mean power (W) come from the same power law evaluated on the final samples;
the vertical take-off and landing parts are reported separately (``vertical_parts``).
IPOPT returns a local optimum of a non-convex problem; the warm start is the best-range cruise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from companion.planning.errors import Infeasible, InsideObstacle, InvalidInput, PlanningError
from companion.planning.geometry import Obstacle, point_distance, point_inside_inflated
from companion.planning.minenergy.candidates import (
    CANDIDATE_ORDERS,
    clear_of,
    deviation_m,
    least_tilt_stretch,
    polynomial_candidate,
    sampled,
    waypoint_times,
)
from companion.planning.minenergy.path import BlendedPath, build_path, polyline_distance_m
from companion.planning.minenergy.power import PowerModel
from companion.planning.minenergy.speed import (
    SpeedLimits,
    best_range_speed_m_s,
    heuristic_profile,
    make_stations,
    minimum_time_s,
    solve_speed,
)
from companion.planning.minenergy.trajectory import (
    CHECK_HZ,
    SAMPLE_HZ,
    SampledTrajectory,
    fit_limits,
    sample,
    time_law,
)

Finish = Literal["hover", "land", "rtl"]
ORDER_NAMES = {2: "acceleration", 3: "jerk", 4: "snap"}
POLY_MIN_CORRIDOR_M = 1.0  # narrower: knot insertion needs many rounds; the NLP alone plans
TAKEOFF_SPEED_M_S = 2.5  # ArduCopter's vertical take-off at WPNAV_SPEED_UP
LAND_SPEED_M_S = 0.5  # ArduCopter LAND_SPEED (final descent)


@dataclass(frozen=True, slots=True)
class EnergyLimits:
    """Vehicle limits: speed, vertical speeds (m/s; WPNAV_SPEED, _UP, _DN), acceleration norm
    (m/s²), jerk norm (m/s³; what the SITL's PD cascade follows) and the planned tilt (deg: the
    SITL's ANGLE_MAX 35° less 5° the PD needs for its corrections)."""

    v_max_m_s: float
    a_max_m_s2: float
    j_max_m_s3: float = 5.0
    climb_max_m_s: float = 2.5
    descent_max_m_s: float = 1.5
    max_tilt_deg: float = 30.0

    def speed_limits(self) -> SpeedLimits:
        return SpeedLimits(self.v_max_m_s, self.a_max_m_s2, self.j_max_m_s3,
                           self.climb_max_m_s, self.descent_max_m_s,
                           math.radians(self.max_tilt_deg))


@dataclass(frozen=True, slots=True)
class VerticalPart:
    """A vertical part flown by the autopilot outside the plan: take-off or final landing."""

    name: str
    height_m: float
    duration_s: float
    energy_wh: float


@dataclass(frozen=True, eq=False)
class MinEnergyPlan:
    """The planned flight (``trajectory`` covers the planned part only, ENU) and its numbers:
    energy (Wh) and mean power (W) from the aero law on the samples, the cruise speed (m/s,
    time-weighted median ground speed on straight, unaccelerated stretches), the largest
    distance (m) of the path from the polyline and largest miss of a waypoint, solver facts."""

    trajectory: SampledTrajectory
    path: BlendedPath
    points_m: np.ndarray  # the planned polyline (take-off / landing points included)
    duration_s: float
    energy_wh: float
    mean_power_w: float
    cruise_speed_m_s: float
    max_corridor_deviation_m: float
    max_waypoint_miss_m: float
    waypoint_times_s: tuple[float, ...]
    minimum_time_s: float
    time_stretch: float
    solve_time_s: float
    solver_status: str
    iterations: int
    stations: int
    vertical_parts: tuple[VerticalPart, ...] = ()
    method: str = "path-speed NLP"  # the candidate that won (candidates.py)
    candidates: tuple[tuple[str, float, float], ...] = ()  # (method, Wh, s) of every candidate

    @property
    def total_energy_wh(self) -> float:
        """Planned part plus the vertical take-off and landing parts."""
        return self.energy_wh + sum(p.energy_wh for p in self.vertical_parts)


def _points(waypoints: object) -> np.ndarray:
    try:
        w = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("waypoints are not numeric", field="waypoints") from None
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] not in (2, 3):
        raise InvalidInput(f"waypoints must be (K ≥ 2, 2|3) metres, got shape {w.shape}",
                           field="waypoints")
    bad = np.argwhere(~np.isfinite(w))
    if bad.size:
        raise InvalidInput("waypoint is NaN or infinite", field=f"waypoints[{bad[0][0]}]")
    if w.shape[1] == 2:
        w = np.column_stack((w, np.zeros(len(w))))
    return w


def _positive(x: float, field: str, allow_zero: bool = False) -> float:
    if not isinstance(x, int | float) or isinstance(x, bool) or not math.isfinite(x) \
            or x < 0 or (x == 0 and not allow_zero):
        raise InvalidInput(f"{field} must be a finite number {'≥' if allow_zero else '>'} 0, "
                           f"got {x!r}", field=field)
    return float(x)


def _vector3(x: object, field: str) -> np.ndarray:
    v = np.asarray(x, dtype=float).ravel()
    if v.shape not in ((2,), (3,)) or not np.all(np.isfinite(v)):
        raise InvalidInput(f"{field} must be 2 or 3 finite numbers", field=field)
    return np.append(v, 0.0) if v.shape == (2,) else v


def _mission_points(w: np.ndarray, home: np.ndarray | None, finish: Finish, h0: float
                    ) -> np.ndarray:
    if home is None:
        return w
    lift = home + np.array([0.0, 0.0, h0])
    pts = [lift, *w]
    if finish == "land":
        pts[-1] = np.array([w[-1][0], w[-1][1], home[2] + h0])
    elif finish == "rtl":
        pts.append(lift)
    p = np.array(pts)
    keep = np.concatenate(([True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6))
    return p[keep]


def _check_obstacles(path: BlendedPath, obstacles: tuple[Obstacle, ...], safety_m: float) -> None:
    if not obstacles:
        return
    s = np.linspace(0.0, path.length_m, max(2, int(path.length_m / 0.25) + 1))
    pos = path.frame(s)[0]
    legs = path.leg_of(s)
    for j, obs in enumerate(obstacles):
        lo, hi = obs.bounds(safety_m + 0.5)
        dim = len(lo)
        near = np.all((pos[:, :dim] >= lo) & (pos[:, :dim] <= hi), axis=1)
        for i in np.flatnonzero(near):
            if point_distance(obs, pos[i, :dim]) < safety_m or \
                    point_inside_inflated(obs, pos[i, :dim], 0.0):
                raise Infeasible(f"obstacle {j} lies within the safety distance "
                                 f"{safety_m} m of the path on leg {int(legs[i])} "
                                 f"(waypoint {int(legs[i])} to {int(legs[i]) + 1})",
                                 field=f"obstacles[{j}]")


def _cruise_speed(tr: SampledTrajectory, path: BlendedPath) -> float:
    speed = np.linalg.norm(tr.velocity_m_s, axis=1)
    kap = np.linalg.norm(path.frame(tr.s_m)[2], axis=1)
    tangential = np.sum(tr.acceleration_m_s2 * tr.velocity_m_s, axis=1) / np.maximum(speed, 1e-9)
    steady = (kap < 1e-6) & (np.abs(tangential) < 0.2) & (speed > 0.5)
    return float(np.median(speed[steady])) if np.any(steady) else float(np.max(speed))


def _vertical_parts(model: PowerModel, h0: float, finish: Finish, home: np.ndarray | None
                    ) -> tuple[VerticalPart, ...]:
    if home is None or h0 <= 0:
        return ()
    up = model.power_w(np.array([0.0, 0.0, TAKEOFF_SPEED_M_S]), np.zeros(3))
    parts = [VerticalPart("takeoff", h0, h0 / TAKEOFF_SPEED_M_S,
                          float(up) * h0 / TAKEOFF_SPEED_M_S / 3600.0)]
    if finish in ("land", "rtl"):
        down = model.power_w(np.array([0.0, 0.0, -LAND_SPEED_M_S]), np.zeros(3))
        parts.append(VerticalPart("land", h0, h0 / LAND_SPEED_M_S,
                                  float(down) * h0 / LAND_SPEED_M_S / 3600.0))
    return tuple(parts)


def plan_min_energy(waypoints_enu_m: object, limits: EnergyLimits, *, corridor_m: float = 2.0,
                    waypoint_radius_m: float = 1.0, wind_enu_m_s: object | None = None,
                    time_budget_s: float | None = None, obstacles: tuple[Obstacle, ...] = (),
                    safety_distance_m: float = 0.0, home_enu_m: object | None = None,
                    finish: Finish = "hover", liftoff_height_m: float = 1.5,
                    time_limit_s: float = 5.0, model: PowerModel | None = None,
                    nlp: bool = False) -> MinEnergyPlan:
    """Plan the least-energy trajectory through ``waypoints_enu_m`` (K, 2|3) (module docstring).

    Without ``home_enu_m`` the flight goes from rest at the first waypoint to rest at the last;
    with it, from ``liftoff_height_m`` above home, to ``finish``: "hover" at the last waypoint,
    "land" below it, "rtl" home. Wind (m/s, ENU, constant) changes the airspeed the power law
    sees. ``time_limit_s`` is IPOPT's CPU time limit (s). Raises InvalidInput (bad numbers),
    InsideObstacle (a waypoint within the safety distance of an obstacle), Infeasible (time
    budget below the minimum time, an obstacle near the path), SolverTimeout, SolverFailure.
    The path–speed NLP runs when no corridor polynomial holds (``POLY_MIN_CORRIDOR_M``,
    obstacles, knots that do not converge) or when ``nlp`` asks for it: on every mission we
    measured a corridor polynomial cost less, and the NLP costs seconds (candidates.py).
    """
    t0 = time.perf_counter()
    w = _points(waypoints_enu_m)
    if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) < 1e-6):
        raise InvalidInput("consecutive duplicate waypoints", field="waypoints")
    corridor = _positive(corridor_m, "corridor_m", allow_zero=True)
    radius = _positive(waypoint_radius_m, "waypoint_radius_m", allow_zero=True)
    safety = _positive(safety_distance_m, "safety_distance_m", allow_zero=True)
    limit_s = _positive(time_limit_s, "time_limit_s")
    for name in ("v_max_m_s", "a_max_m_s2", "j_max_m_s3", "climb_max_m_s", "descent_max_m_s",
                 "max_tilt_deg"):
        _positive(getattr(limits, name), f"limits.{name}")
    budget = None if time_budget_s is None else _positive(time_budget_s, "time_budget_s")
    wind = np.zeros(3) if wind_enu_m_s is None else _vector3(wind_enu_m_s, "wind_enu_m_s")
    home = None if home_enu_m is None else _vector3(home_enu_m, "home_enu_m")
    if finish not in ("hover", "land", "rtl"):
        raise InvalidInput(f"finish must be hover, land or rtl, got {finish!r}", field="finish")
    h0 = _positive(liftoff_height_m, "liftoff_height_m", allow_zero=True)
    for k, p in enumerate(w):
        for j, obs in enumerate(obstacles):
            if point_inside_inflated(obs, p[:obs.dim], safety):
                raise InsideObstacle(f"waypoint {k} lies within the safety distance of "
                                     f"obstacle {j}", field=f"waypoints[{k}]")
    model = model or PowerModel.of()
    lim = limits.speed_limits()
    pts = _mission_points(w, home, finish, h0)
    path = build_path(pts, corridor, radius, lim.a_max_m_s2, lim.j_max_m_s3)
    _check_obstacles(path, obstacles, safety)
    st = make_stations(path)
    t_min = minimum_time_s(st, lim)
    if budget is not None and budget < t_min:
        raise Infeasible(f"time budget {budget:.1f} s is below the minimum time {t_min:.1f} s "
                         "of this path under the speed and acceleration limits",
                         field="time_budget_s")
    vertical = _vertical_parts(model, h0, finish, home)
    found: list[MinEnergyPlan] = []
    failures: list[PlanningError] = []
    if corridor >= POLY_MIN_CORRIDOR_M:
        found += _polynomial_plans(pts, lim, corridor, model, wind, budget, t_min, path,
                                   obstacles, safety, vertical, failures)
    if not found or nlp:
        try:
            found.append(_nlp_plan(path, st, pts, lim, model, wind, budget, t_min, vertical,
                                   max(0.05, limit_s - (time.perf_counter() - t0))))
        except PlanningError as exc:
            failures.append(exc)
    if not found:
        raise failures[0]
    best = min(found, key=lambda p: p.energy_wh)
    return replace(best, solve_time_s=time.perf_counter() - t0,
                   candidates=tuple((p.method, p.energy_wh, p.duration_s) for p in found))


def _nlp_plan(path: BlendedPath, st, pts: np.ndarray, lim, model: PowerModel,
              wind: np.ndarray, budget: float | None, t_min: float,
              vertical: tuple[VerticalPart, ...], limit_s: float) -> MinEnergyPlan:
    """The path–speed NLP's plan (module docstring, steps 1–3)."""
    cruise = best_range_speed_m_s(model, lim.v_max_m_s)
    warm = heuristic_profile(st, lim, cruise)
    prof = solve_speed(st, lim, model, warm, wind, budget, limit_s)
    law, stretch = fit_limits(path, time_law(st, prof.b_m2_s2), lim)
    grid = sample(path, law, CHECK_HZ)
    tilt = least_tilt_stretch(grid.velocity_m_s, grid.acceleration_m_s2, model, wind,
                              lim.max_tilt_rad)
    law, stretch = (law.stretched(tilt), stretch * tilt) if tilt > 1.0 else (law, stretch)
    tr = sample(path, law, SAMPLE_HZ)
    energy_j = _energy_j(tr, model, wind)
    fine = path.frame(np.linspace(0.0, path.length_m, max(2, int(path.length_m / 0.05))))[0]
    miss = max(float(np.min(np.linalg.norm(fine - p, axis=1))) for p in pts)
    deviation = float(np.max(polyline_distance_m(fine, pts)))
    wp_t = tuple(float(np.interp(s, law.s_m, law.t_s)) for s in path.waypoint_s_m[1:])
    return MinEnergyPlan(tr, path, pts, tr.duration_s, energy_j / 3600.0,
                         energy_j / tr.duration_s, _cruise_speed(tr, path), deviation, miss,
                         wp_t, t_min, stretch, 0.0, prof.status, prof.iterations, len(st.s_m),
                         vertical, method="path-speed NLP")


def _energy_j(tr: SampledTrajectory, model: PowerModel, wind: np.ndarray) -> float:
    power = model.power_w(tr.velocity_m_s - wind, tr.acceleration_m_s2)
    return float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(tr.t_s)))


def _polynomial_plans(pts: np.ndarray, lim, corridor: float, model: PowerModel,
                      wind: np.ndarray, budget: float | None, t_min: float, path: BlendedPath,
                      obstacles: tuple[Obstacle, ...], safety: float,
                      vertical: tuple[VerticalPart, ...], failures: list[PlanningError],
                      ) -> list[MinEnergyPlan]:
    """The corridor polynomials (``candidates.py``) that keep the obstacles' distance."""
    out = []
    cruise = best_range_speed_m_s(model, lim.v_max_m_s)
    caps = [lim] + ([replace(lim, v_max_m_s=cruise)] if cruise < lim.v_max_m_s - 0.5 else [])
    for order, cap in ((o, c) for o in CANDIDATE_ORDERS for c in caps):
        try:
            poly, _, stretch = polynomial_candidate(pts, order, cap, corridor, model, wind,
                                                    budget)
        except PlanningError as exc:
            failures.append(exc)
            continue
        tr = sampled(poly)
        if obstacles and not clear_of(tr, obstacles, safety):
            continue
        if budget is not None and tr.duration_s > budget + 1e-6:
            continue
        energy_j = _energy_j(tr, model, wind)
        speed = np.linalg.norm(tr.velocity_m_s, axis=1)
        tangential = np.sum(tr.acceleration_m_s2 * tr.velocity_m_s, axis=1) / np.maximum(
            speed, 1e-9)
        steady = (np.abs(tangential) < 0.2) & (speed > 0.5)
        cruise = float(np.median(speed[steady])) if np.any(steady) else float(speed.max())
        out.append(MinEnergyPlan(
            tr, path, pts, tr.duration_s, energy_j / 3600.0, energy_j / tr.duration_s, cruise,
            deviation_m(tr, pts), 0.0, waypoint_times(tr, pts), t_min, stretch, 0.0,
            "optimal", 0, 0, vertical,
            method=f"corridor min-{ORDER_NAMES[order]}, v ≤ {cap.v_max_m_s:.1f} m/s"))
    return out
