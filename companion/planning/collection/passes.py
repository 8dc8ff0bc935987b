"""Where to pass in each range disk and how long to dwell, for one route in a fixed order: an SOCP.

For the route home → sensor 1 → … → sensor m → home at one altitude layer, with c_i the
sensor's centre, R_i its usable disk radius (``CollectionProblem.disk_radius_m``: the layer's
disk less the tracking margin), T_i its full upload time at the slowest rate the plan counts on
and N_i = SAFETY × T_i + SAFETY_S the time it must be in range:

    minimise   (e_m + λ/v) Σ_{i=0..m} |p_{i+1} − p_i| + (e_h + λ) Σ_i w_i   (p_0 = p_{m+1} = home)
    subject to |p_i − c_i| + s_i ≤ R_i,  s_i ≥ 0,  w_i ≥ 0                      (a ball in the disk)
               w_i + credit_i(s_i) ≥ N_i                                       (data in)
               w_i = 0 where the sensor is forced to pass
               n_ij · (p_i − q_ij) ≥ clearance  for each obstacle j near c_i

p_i the pass point (m), w_i the dwell (s), s_i the radius of a ball around p_i that lies in
the disk; e_m, e_h the cruise energy per metre and the hover energy per second
(``cost.CostModel``), v the cruise speed; λ = ``time_weight`` × e_h prices the route's time.

The conservative approximation that makes it convex: the only in-range time counted is the
time the REFERENCE spends within s_i of p_i (so inside the disk), slowed by
``CREDIT_SPEED_FACTOR`` for a vehicle that may run ahead of it:
- passing without stopping, credit = 2 s_i / v̄ (v̄ = 1.1 v): a path of arc length s_i stays
  within s_i of p_i, and the reference never goes faster than v, whatever the legs' shape;
- stopping at p_i (a dwell, or a U-turn), credit = 2 g(s_i) / 1.1 with g(s) = min(√(2s/a),
  v/a + (s − v²/2a)/v) the time the braking (and the starting) ramp at a_max spends within s
  (concave, C¹; a shorter leg only arrives slower).
Everything else of the chord through the disk is a bonus the plan does not count on (``fly``
skips what is left of a dwell once the sensor is complete). Which sensors stop is
combinatorial; ``solve_passes`` tries three choices (below) on one compiled problem (cvxpy
parameters) and keeps the cheapest, the stops' ramps (hover power over v/a each) added. The
obstacle rows keep p_i on the sensor's side of the tangent line of each inflated obstacle
(n_ij from the obstacle's point nearest c_i towards c_i; convex, conservative); the legs are
routed around obstacles afterwards (``plan.route_vertices``), which the leg lengths here do not
see. Wind is not in it (the trajectory's energy estimate prices it). Solved by Clarabel within
the time limit; if no choice gives a solution the route keeps the centres with the full upload
(always feasible; ``status`` says so).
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


class _RouteSOCP:
    """The route's SOCP compiled once (cvxpy parameters for which sensors stop and which must
    pass without dwelling), solved for each choice without recompiling."""

    def __init__(self, home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                 time_weight=0.0):
        m = len(centres_m)
        self.cost, self.time_limit_s, self.time_weight = cost, time_limit_s, time_weight
        self.p = p = cp.Variable((m, 2))
        self.s = s = cp.Variable(m, nonneg=True)
        w = cp.Variable(m, nonneg=True)
        self.stop = cp.Parameter(m, nonneg=True)
        self.go = cp.Parameter(m, nonneg=True)
        self.force = cp.Parameter(m, nonneg=True)
        chain = cp.vstack([home[None, :], p, home[None, :]])
        length = cp.sum(cp.norm(chain[1:] - chain[:-1], 2, axis=1))
        need = SAFETY * upload_s + SAFETY_S
        cons = [cp.norm(p - centres_m, 2, axis=1) + s <= radii_m,
                w + cp.multiply(self.go, pass_credit_s(s, cost.speed_m_s))
                + cp.multiply(self.stop, stop_credit_s(s, cost.speed_m_s, cost.a_max_m_s2,
                                                       True)) >= need,
                cp.multiply(self.force, w) <= 0.0]
        cons += [n @ p[i] >= b for i, n, b in rows]
        lam = time_weight * cost.hover_wh_per_s  # Wh per second of the route's time
        self.problem = cp.Problem(cp.Minimize((cost.wh_per_m + lam / cost.speed_m_s) * length
                                              + (cost.hover_wh_per_s + lam) * cp.sum(w)), cons)

    def solve(self, stop: np.ndarray, force: np.ndarray | None):
        """(points, ball radii, objective with the stops' ramps, status); None points if it
        failed."""
        self.stop.value = stop.astype(float)
        self.go.value = 1.0 - stop.astype(float)
        self.force.value = (np.zeros(len(stop)) if force is None else force.astype(float))
        try:
            self.problem.solve(solver=cp.CLARABEL, time_limit=self.time_limit_s)
            status = str(self.problem.status)
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
        if self.p.value is None or status not in ("optimal", "optimal_inaccurate"):
            return None, None, math.nan, status
        ramps = float(np.sum(stop)) * self.cost.hover_wh_per_s * (
            1.0 + self.time_weight) * self.cost.stop_s
        return (np.asarray(self.p.value, float), np.asarray(self.s.value, float).clip(0.0),
                float(self.problem.value) + ramps, status)


def _socp(home, centres_m, radii_m, upload_s, cost, rows, stop, time_limit_s, force=None,
          time_weight=0.0):
    """One solve (tests and the figures in docs/collection.md)."""
    return _RouteSOCP(home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                      time_weight).solve(stop, force)


def solve_passes(home_m: np.ndarray, centres_m: np.ndarray, radii_m: np.ndarray,
                 upload_s: np.ndarray, cost: CostModel,
                 obstacles: tuple[Circle | Box, ...] = (), clearance_m: float = 0.0,
                 time_limit_s: float = 2.0, time_weight: float = 0.0) -> Passes:
    """The SOCP of the module docstring for one route (sensors in visiting order), up to three
    times: first with no stops; then the sensors that still need a dwell are stops (their
    ramps counted, ``stop_credit_s``); then every sensor whose disk can hold its upload in
    passing is forced to pass (dwell 0) and the others stop. Which sensors stop is the
    combinatorial part the convex model cannot choose; of the three the cheapest (objective
    with the stops' ramps, hover power over v/a each) is kept."""
    t0 = time.perf_counter()
    m = len(centres_m)
    home = np.asarray(home_m, float)[:2]
    if m == 0:
        return Passes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), 0.0,
                      "empty", 0.0)
    rows = _halfplanes(centres_m, radii_m, obstacles, clearance_m)
    need = SAFETY * upload_s + SAFETY_S
    can_pass = pass_credit_s(radii_m, cost.speed_m_s) >= need + 1e-6
    best = None
    # (stops, sensors forced to pass without dwelling) of each solve, the next built from
    # the last: all free (dwell anywhere); the dwelling ones as stops; every sensor whose disk
    # can give its data in passing forced to pass, the others stops
    trials = [(np.zeros(m, bool), None)]
    socp = _RouteSOCP(home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                      time_weight)
    status = "not solved"
    while trials:
        stop, force = trials.pop(0)
        pts, ball, value, status = socp.solve(stop, force)
        if pts is None:
            continue
        credit = np.minimum(np.clip(radii_m - np.linalg.norm(pts - centres_m, axis=1), 0.0,
                                    None), ball)
        dwell = required_dwell_s(upload_s, credit, cost.speed_m_s, stop, cost.a_max_m_s2)
        dwell = np.where(dwell < MIN_DWELL_S, 0.0, dwell)
        stops = stop | (dwell > 0.0)
        value = value + float(np.sum(stops & ~stop)) * cost.hover_wh_per_s * (
            1.0 + time_weight) * cost.stop_s
        if best is None or value < best.objective_wh:
            best = Passes(pts, dwell, credit, stops, value, status, 0.0)
        if force is None and not stop.any() and stops.any():
            trials.append((stops, None))
            if can_pass.any() and not np.array_equal(~can_pass, stops):
                trials.append((~can_pass, can_pass))
    if best is None:
        full = required_dwell_s(upload_s, np.zeros(m), cost.speed_m_s)
        return Passes(np.asarray(centres_m, float), full, np.zeros(m), np.ones(m, bool),
                      math.nan, f"fallback to centres ({status})", time.perf_counter() - t0)
    return Passes(best.points_m, best.dwell_s, best.credit_m, best.stop, best.objective_wh,
                  best.status, time.perf_counter() - t0)
