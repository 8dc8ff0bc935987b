"""Corridor polynomials as minenergy candidates: the thesis's objectives kept near the polyline,
then timed for least energy.

The path–speed NLP (``speed.py``) keeps each corner blend within ``waypoint_radius_m`` of its
waypoint, on the inside of the corner; through a 90° corner with a 1 m radius that is a tight
curve, flown slowly. A minimum-derivative polynomial through the waypoints, kept within
``corridor_m`` of each leg by knot insertion (``companion.planning.polycorridor``), passes every
waypoint exactly and uses the corridor on both sides of the corner for a wider turn, so it
often corners faster and costs less. Measured on squares of 40/120/250 m at v_max 15 m/s,
a_max 4 m/s² (the planned part, from 1.5 m above home, landing below the last waypoint):
minimum acceleration in the corridor 1.43 / 2.63 / 4.81 Wh, the NLP 1.86 / 3.28 / 5.60 Wh.

``polynomial_candidate`` plans one order in the corridor, limit-tight (allocation
"per_segment"); inside the corridor's knot insertion it lengthens only the pieces that climb
or descend too fast or tilt too much (drag on the airspeed included: a 15 m/s cruise into a
5 m/s wind already tilts 31°), so a turn into the wind slows that turn, not the survey; what
is left over is a uniform stretch; then it picks the uniform time stretch k ≥ 1 of least
energy (``energy_time_scale``; capped by the time budget), and samples it like the NLP's
output so that ``plan.py`` compares like with like. Measured (trajectory part, 5 m/s wind from
30°): survey20 7.43 → 7.25 Wh, climb3d 2.17 → 2.07 Wh, L 1.43 → 1.41 Wh against one uniform
tilt stretch; survey20 calm 6.935 → 6.947 Wh and square250 in wind +0.2 % (the pieces slowed
for the tilt change the shape).
Frames and units: ENU metres, seconds.
"""

from __future__ import annotations

import numpy as np

from companion.planning.errors import Infeasible
from companion.planning.geometry import Obstacle, point_distance
from companion.planning.minenergy.path import polyline_distance_m
from companion.planning.minenergy.power import PowerModel
from companion.planning.minenergy.speed import SpeedLimits
from companion.planning.minenergy.trajectory import SAMPLE_HZ, SampledTrajectory
from companion.planning.polycorridor import energy_time_scale, plan_in_corridor
from companion.planning.polynomial import PiecewisePolynomial, min_derivative_trajectory

CANDIDATE_ORDERS = (2,)  # minimum acceleration: min jerk and min snap never won (docs/energy.md)
ENERGY_DT_S = 0.05  # sampling of the energy the time-scale search minimises
RETIME_ROUNDS = 6  # re-timings of the pieces that climb, descend or tilt too much
MAX_TILT_STRETCH = 8.0  # slowest uniform stretch tried for the tilt limit


def energy_wh(poly: PiecewisePolynomial, model: PowerModel, wind: np.ndarray) -> float:
    t = np.append(np.arange(0.0, poly.duration_s, ENERGY_DT_S), poly.duration_s)
    _, vel, acc, _ = poly.sample_all(t)
    p = model.power_w(vel - wind, acc)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)) / 3600.0)


def _vertical_excess(vz: np.ndarray, lim: SpeedLimits) -> float:
    """How far (≥ 1) vertical speeds (m/s) exceed the climb and descent limits."""
    return max(1.0, float(vz.max()) / lim.climb_max_m_s, float(-vz.min()) / lim.descent_max_m_s)


def _vertical_ratio(poly: PiecewisePolynomial, lim: SpeedLimits) -> float:
    t = np.linspace(0.0, poly.duration_s, max(200, int(poly.duration_s * 100)))
    return _vertical_excess(poly.sample(t, 1)[:, 2], lim)


def _slow_pieces(poly: PiecewisePolynomial, knots_m: np.ndarray, order: int,
                 lim: SpeedLimits, model: PowerModel, wind: np.ndarray) -> PiecewisePolynomial:
    """Lengthen only the pieces over a limit that slowing cures — a climb or descent rate (a
    climb along the first leg, a descent along the last) or the thrust's tilt (a turn into the
    wind, drag on the airspeed) — re-solving through the same knots, so the rest of the flight
    keeps its speed; a |v| or |a| peak the re-timing moves over its limit is brought back by a
    small uniform stretch, what is left of the excess by the caller's."""
    for _ in range(RETIME_ROUNDS):
        times = poly.segment_times_s
        ratio = np.ones(times.size)
        for j in range(times.size):
            t = poly.knot_times_s[j] + np.linspace(0.0, times[j], 33)
            _, vel, acc, _ = poly.sample_all(t)
            ratio[j] = max(_vertical_excess(vel[:, 2], lim),
                           least_tilt_stretch(vel, acc, model, wind, lim.max_tilt_rad))
        if ratio.max() <= 1.0 + 1e-3:
            return poly
        trial = min_derivative_trajectory(knots_m, times * np.where(ratio > 1.0, ratio * 1.02,
                                                                    1.0), order)
        t = np.linspace(0.0, trial.duration_s, max(400, int(trial.duration_s * 50)))
        _, vel, acc, _ = trial.sample_all(t)
        over = max(float(np.linalg.norm(vel, axis=1).max()) / lim.v_max_m_s,
                   float(np.sqrt(np.linalg.norm(acc, axis=1).max() / lim.a_max_m_s2)))
        poly = trial.scaled(over * 1.01) if over > 1.0 else trial  # re-timing moved a peak
    return poly


def tilt_rad(vel: np.ndarray, acc: np.ndarray, model: PowerModel, wind: np.ndarray) -> float:
    """Largest tilt (rad) of the thrust vector the autopilot needs at these ground velocities
    and accelerations (weight, m a and the body drag on the airspeed, ``thrust_vector_n``)."""
    f = model.thrust_vector_n(vel - wind, acc)
    return float(np.max(np.arctan2(np.linalg.norm(f[..., :2], axis=-1), f[..., 2])))


def least_tilt_stretch(vel: np.ndarray, acc: np.ndarray, model: PowerModel, wind: np.ndarray,
                       limit_rad: float) -> float:
    """Least uniform time stretch k in [1, MAX_TILT_STRETCH] (bisection to 0.5 %) after which
    these samples (ground velocity v/k, acceleration a/k²) tilt at most ``limit_rad``: slower
    means less drag and less acceleration. Raises Infeasible when even the slowest stretch
    needs more (a wind the vehicle cannot hold)."""
    def tilt_at(k: float) -> float:
        return tilt_rad(vel / k, acc / (k * k), model, wind)

    if tilt_at(1.0) <= limit_rad:
        return 1.0
    if tilt_at(MAX_TILT_STRETCH) > limit_rad:
        raise Infeasible(f"the flight needs more than the {np.degrees(limit_rad):.0f}° tilt "
                         "limit even when slowed down: the wind is too strong for this vehicle",
                         field="wind_speed_m_s")
    lo, hi = 1.0, MAX_TILT_STRETCH
    while hi / lo > 1.005:
        mid = float(np.sqrt(lo * hi))
        lo, hi = (lo, mid) if tilt_at(mid) <= limit_rad else (mid, hi)
    return hi


def sampled(poly: PiecewisePolynomial) -> SampledTrajectory:
    """The polynomial at SAMPLE_HZ (and its end), with its arc length."""
    n = max(2, int(np.ceil(poly.duration_s * SAMPLE_HZ)) + 1)
    t = np.minimum(np.arange(n) / SAMPLE_HZ, poly.duration_s)
    t[-1] = poly.duration_s
    pos, vel, acc, jerk = poly.sample_all(t)
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))))
    return SampledTrajectory(t, pos, vel, acc, jerk, s)


def clear_of(tr: SampledTrajectory, obstacles: tuple[Obstacle, ...], safety_m: float) -> bool:
    for obs in obstacles:
        for p in tr.position_m[:, :obs.dim]:
            if point_distance(obs, p) < safety_m:
                return False
    return True


def polynomial_candidate(points_m: np.ndarray, order: int, lim: SpeedLimits, corridor_m: float,
                         model: PowerModel, wind: np.ndarray, budget_s: float | None,
                         ) -> tuple[PiecewisePolynomial, float, float]:
    """(trajectory, energy Wh, time stretch) of one order; raises PlanningError."""
    plan = plan_in_corridor(points_m, order, lim.v_max_m_s, lim.a_max_m_s2, corridor_m,
                            allocation="per_segment",
                            retime=lambda p, knots: _slow_pieces(p, knots, order, lim, model,
                                                                 wind))
    poly = plan.trajectory
    vertical = _vertical_ratio(poly, lim)  # what the re-timing left over: a uniform stretch
    climb_stretch = vertical * 1.01 if vertical > 1.0 else 1.0
    poly = poly.scaled(climb_stretch)
    t = np.linspace(0.0, 1.0, max(400, int(poly.duration_s * 50))) * poly.duration_s
    _, vel, acc, _ = poly.sample_all(t)
    tilt = least_tilt_stretch(vel, acc, model, wind, lim.max_tilt_rad)
    poly = poly.scaled(tilt)
    k, e = energy_time_scale(poly, lambda p: energy_wh(p, model, wind))
    if budget_s is not None and poly.duration_s * k > budget_s:
        k = max(1.0, budget_s / poly.duration_s)
        e = energy_wh(poly.scaled(k), model, wind)
    return poly.scaled(k), e, climb_stretch * tilt * k


def waypoint_times(tr: SampledTrajectory, points_m: np.ndarray) -> tuple[float, ...]:
    """When the trajectory passes each point after the first (nearest sample, in order)."""
    out, start = [], 0
    for p in points_m[1:]:
        d = np.linalg.norm(tr.position_m[start:] - p, axis=1)
        k = start + int(np.argmin(d))
        out.append(float(tr.t_s[k]))
        start = k
    return tuple(out)


def deviation_m(tr: SampledTrajectory, points_m: np.ndarray) -> float:
    return float(np.max(polyline_distance_m(tr.position_m, points_m)))
