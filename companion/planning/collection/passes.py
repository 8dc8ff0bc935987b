"""Where to pass in each range disk and how long to dwell, for one route in a fixed order: an SOCP.

For the route home → sensor 1 → … → sensor m → home at one altitude layer, with c_i the
sensor's centre, R_i its usable disk radius (``CollectionProblem.disk_radius_m``: the layer's
disk less the tracking margin), T_i its full upload time at the slowest rate the plan counts on
and v̄ = CREDIT_SPEED_FACTOR × cruise speed:

    minimise   e_m Σ_{i=0..m} |p_{i+1} − p_i|  +  e_h Σ_i w_i           (p_0 = p_{m+1} = home)
    subject to |p_i − c_i| + s_i ≤ R_i,   s_i ≥ 0                         (a ball in the disk)
               w_i ≥ SAFETY × T_i + SAFETY_S − 2 s_i / v̄,   w_i ≥ 0        (data in)
               n_ij · (p_i − q_ij) ≥ clearance  for each obstacle j near c_i

p_i the pass point (m), w_i the dwell (s), s_i the radius of a ball around p_i that lies in
the disk; e_m, e_h the cruise energy per metre and the hover energy per second
(``cost.CostModel``). The conservative approximation that makes it convex: the only in-disk
time counted while flying is 2 s_i / v̄ — a path of arc length s_i stays within s_i of p_i, so
at a speed ≤ v̄ the vehicle is inside the ball (hence the disk) for at least s_i / v̄ before
reaching p_i and as long after, whatever the shape of the legs; the rest of the chord through
the disk is a bonus the plan does not count on. A dwell of 0 is a pass without stopping. The
obstacle rows keep p_i on the sensor's side of the tangent line of each inflated obstacle
(n_ij from the obstacle's point nearest c_i towards c_i; convex, conservative); the legs
themselves are routed around obstacles afterwards (``trajectory.py``), which the leg lengths
here do not see. The stops' acceleration ramps are not in the objective (they would make it
non-convex), nor the wind. Solved by Clarabel within the time limit; if it does not return a
solution the route keeps the centres with the full upload (always feasible, ``status`` says).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from companion.planning.collection.cost import CostModel
from companion.planning.geometry import Box, Circle

CREDIT_SPEED_FACTOR = 1.1  # the true speed may overshoot the reference's cruise this much
SAFETY = 1.05  # 5 % more dwell than the data need at the slowest counted rate
SAFETY_S = 0.5  # and half a second
MIN_DWELL_S = 0.05  # shorter dwells are passes


@dataclass(frozen=True, slots=True)
class Passes:
    """One route's pass points (m, 2-D mission frame), dwells (s), credited ball radii (m)."""

    points_m: np.ndarray  # (m, 2)
    dwell_s: np.ndarray  # (m,)
    credit_m: np.ndarray  # (m,)
    stop: np.ndarray  # (m,) bool: the vehicle comes to rest at the pass point
    objective_wh: float
    status: str
    solve_time_s: float


def pass_credit_s(credit_m: np.ndarray | cp.Expression, speed_m_s: float):
    """In-disk time (s) counted for a pass without stopping with a ball of radius credit_m."""
    return 2.0 * credit_m / (CREDIT_SPEED_FACTOR * speed_m_s)


def stop_credit_s(credit_m, speed_m_s: float, accel_m_s2: float, expr: bool = False):
    """In-disk time (s) counted for a stop at the pass point: the braking and the start ramps
    of the reference (a trapezoid at ``accel_m_s2`` from at most ``speed_m_s``) each stay within
    s of the point for g(s) = min(√(2s/a), v/a + (s − v²/2a)/v) (concave, C¹), whatever the
    legs' lengths (a shorter leg only arrives slower); divided by the overshoot factor."""
    v, a = speed_m_s, accel_m_s2
    lin = v / a + (credit_m - v * v / (2 * a)) / v
    if expr:
        g = cp.minimum(cp.sqrt(2.0 * credit_m / a), lin)
    else:
        g = np.minimum(np.sqrt(2.0 * np.maximum(credit_m, 0.0) / a), lin)
    return 2.0 * g / CREDIT_SPEED_FACTOR


def required_dwell_s(upload_s: np.ndarray, credit_m: np.ndarray, speed_m_s: float,
                     stop: np.ndarray | None = None, accel_m_s2: float = 1.0) -> np.ndarray:
    """The dwell the data constraint asks for with balls of radius ``credit_m``."""
    credit = pass_credit_s(credit_m, speed_m_s)
    if stop is not None:
        credit = np.where(stop, stop_credit_s(credit_m, speed_m_s, accel_m_s2), credit)
    return np.maximum(SAFETY * upload_s + SAFETY_S - credit, 0.0)


def _halfplanes(centres: np.ndarray, radii: np.ndarray, obstacles: tuple[Circle | Box, ...],
                clearance_m: float) -> list[tuple[int, np.ndarray, float]]:
    """(sensor index, n, b) with the row n·p ≥ b for each obstacle within reach of a disk."""
    rows = []
    for i, (c, r) in enumerate(zip(centres, radii, strict=True)):
        for o in obstacles:
            if isinstance(o, Circle):
                q0 = np.asarray(o.center_m, float)
                d = c - q0
                q = q0 + d / np.linalg.norm(d) * o.radius_m
            else:
                q = np.clip(c, np.asarray(o.min_m, float), np.asarray(o.max_m, float))
            gap = float(np.linalg.norm(c - q))
            if gap < r + clearance_m:
                n = (c - q) / gap
                rows.append((i, n, float(n @ q) + clearance_m))
    return rows


def _socp(home, centres_m, radii_m, upload_s, cost, rows, stop, time_limit_s):
    m = len(centres_m)
    p, s, w = cp.Variable((m, 2)), cp.Variable(m, nonneg=True), cp.Variable(m, nonneg=True)
    chain = cp.vstack([home[None, :], p, home[None, :]])
    length = cp.sum(cp.norm(chain[1:] - chain[:-1], 2, axis=1))
    need = SAFETY * upload_s + SAFETY_S
    cons = [cp.norm(p - centres_m, 2, axis=1) + s <= radii_m]
    go = np.flatnonzero(~stop)
    halt = np.flatnonzero(stop)
    if go.size:
        cons.append(w[go] >= need[go] - pass_credit_s(s[go], cost.speed_m_s))
    if halt.size:
        cons.append(w[halt] + stop_credit_s(s[halt], cost.speed_m_s, cost.a_max_m_s2, True)
                    >= need[halt])
    cons += [n @ p[i] >= b for i, n, b in rows]
    # a stop costs its ramps (hover power over v/a): a constant here, kept for the objective
    stops_wh = float(np.sum(stop)) * cost.hover_wh_per_s * cost.stop_s
    problem = cp.Problem(cp.Minimize(cost.wh_per_m * length + cost.hover_wh_per_s * cp.sum(w)
                                     + stops_wh), cons)
    try:
        problem.solve(solver=cp.CLARABEL, time_limit=time_limit_s)
        status = str(problem.status)
    except cp.error.SolverError as exc:
        status = f"solver error: {exc}"
    ok = p.value is not None and status in ("optimal", "optimal_inaccurate")
    return (np.asarray(p.value, float) if ok else None), (
        np.asarray(s.value, float).clip(0.0) if ok else None), (
        float(problem.value) if ok else math.nan), status


def solve_passes(home_m: np.ndarray, centres_m: np.ndarray, radii_m: np.ndarray,
                 upload_s: np.ndarray, cost: CostModel,
                 obstacles: tuple[Circle | Box, ...] = (), clearance_m: float = 0.0,
                 time_limit_s: float = 2.0) -> Passes:
    """The SOCP of the module docstring for one route (sensors in visiting order), twice:
    first every sensor passed without stopping; then the sensors that still need a dwell are
    stops (their ramps counted, ``stop_credit_s``) and it is solved again; the cheaper of the
    two (objective with the stops' ramps) is kept."""
    t0 = time.perf_counter()
    m = len(centres_m)
    home = np.asarray(home_m, float)[:2]
    if m == 0:
        return Passes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), 0.0,
                      "empty", 0.0)
    rows = _halfplanes(centres_m, radii_m, obstacles, clearance_m)
    best = None
    stop = np.zeros(m, bool)
    for _ in range(2):
        pts, ball, value, status = _socp(home, centres_m, radii_m, upload_s, cost, rows, stop,
                                         time_limit_s)
        if pts is None:
            break
        credit = np.minimum(np.clip(radii_m - np.linalg.norm(pts - centres_m, axis=1), 0.0,
                                    None), ball)
        dwell = required_dwell_s(upload_s, credit, cost.speed_m_s, stop, cost.a_max_m_s2)
        dwell = np.where(dwell < MIN_DWELL_S, 0.0, dwell)
        stops = stop | (dwell > 0.0)
        value = value + float(np.sum(stops & ~stop)) * cost.hover_wh_per_s * cost.stop_s
        if best is None or value < best.objective_wh:
            best = Passes(pts, dwell, credit, stops, value, status, 0.0)
        stop = stops
        if not stop.any():
            break
    if best is None:
        full = required_dwell_s(upload_s, np.zeros(m), cost.speed_m_s)
        return Passes(np.asarray(centres_m, float), full, np.zeros(m), np.ones(m, bool),
                      math.nan, f"fallback to centres ({status})", time.perf_counter() - t0)
    return Passes(best.points_m, best.dwell_s, best.credit_m, best.stop, best.objective_wh,
                  best.status, time.perf_counter() - t0)
