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
    slow: np.ndarray | None = None  # (m,) bool: held to the collection speed within credit_m

    @property
    def slow_mask(self) -> np.ndarray:
        return np.zeros(len(self.dwell_s), bool) if self.slow is None else self.slow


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


def slow_credit_s(credit_m: np.ndarray | cp.Expression, cost: CostModel):
    """In-disk time (s) counted for a slow pass: the reference is held to the collection
    speed along ``credit_m`` of path on either side of the pass point (``trajectory``'s speed
    caps), so it stays in the ball at least 2 s / u, divided by the overshoot factor."""
    return 2.0 * credit_m / (CREDIT_SPEED_FACTOR * cost.collect_speed_m_s)


def required_dwell_s(upload_s: np.ndarray, credit_m: np.ndarray, speed_m_s: float,
                     stop: np.ndarray | None = None, accel_m_s2: float = 1.0,
                     slow: np.ndarray | None = None, cost: CostModel | None = None
                     ) -> np.ndarray:
    """The dwell the data constraint asks for with balls of radius ``credit_m`` (a slow
    pass's credit where ``slow``, which needs ``cost``; a stop's where ``stop`` and not slow)."""
    credit = pass_credit_s(credit_m, speed_m_s)
    if stop is not None:
        credit = np.where(stop, stop_credit_s(credit_m, speed_m_s, accel_m_s2), credit)
    if slow is not None and cost is not None:
        credit = np.where(slow, slow_credit_s(credit_m, cost), credit)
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
    """The route's SOCP compiled once (cvxpy parameters for how each sensor is passed — at
    cruise, slow, or stopping — and which must pass without dwelling), solved for each choice
    without recompiling."""

    def __init__(self, home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                 time_weight=0.0):
        m = len(centres_m)
        self.cost, self.time_limit_s, self.time_weight = cost, time_limit_s, time_weight
        self.p = p = cp.Variable((m, 2))
        self.s = s = cp.Variable(m, nonneg=True)
        w = cp.Variable(m, nonneg=True)
        self.stop = cp.Parameter(m, nonneg=True)
        self.go = cp.Parameter(m, nonneg=True)
        self.slow = cp.Parameter(m, nonneg=True)
        self.force = cp.Parameter(m, nonneg=True)
        chain = cp.vstack([home[None, :], p, home[None, :]])
        length = cp.sum(cp.norm(chain[1:] - chain[:-1], 2, axis=1))
        need = SAFETY * upload_s + SAFETY_S
        cons = [cp.norm(p - centres_m, 2, axis=1) + s <= radii_m,
                w + cp.multiply(self.go, pass_credit_s(s, cost.speed_m_s))
                + cp.multiply(self.slow, slow_credit_s(s, cost))
                + cp.multiply(self.stop, stop_credit_s(s, cost.speed_m_s, cost.a_max_m_s2,
                                                       True)) >= need,
                cp.multiply(self.force, w) <= 0.0]
        cons += [n @ p[i] >= b for i, n, b in rows]
        lam = self.lam = time_weight * cost.hover_wh_per_s  # Wh per second of route time
        # a slow pass flies 2 s of the route at the collection speed instead of the cruise
        zone = 2.0 * ((cost.collect_wh_per_m - cost.wh_per_m)
                      + lam * (1.0 / cost.collect_speed_m_s - 1.0 / cost.speed_m_s))
        self.problem = cp.Problem(cp.Minimize(
            (cost.wh_per_m + lam / cost.speed_m_s) * length
            + (cost.hover_wh_per_s + lam) * cp.sum(w)
            + zone * cp.sum(cp.multiply(self.slow, s))), cons)

    def ramps_wh(self, stop: np.ndarray, slow: np.ndarray) -> float:
        """The speed changes' price (Wh, time at hover power and the time weight): a stop from
        cruise v/a, a slow pass (v − u)²/(a v), a slow pass that also stops u/a more."""
        c = self.cost
        per_s = c.hover_wh_per_s + self.lam
        return per_s * (float(np.sum(stop & ~slow)) * c.stop_s
                        + float(np.sum(slow)) * c.slow_ramps_s
                        + float(np.sum(stop & slow)) * c.collect_speed_m_s / c.a_max_m_s2)

    def solve(self, stop: np.ndarray, force: np.ndarray | None,
              slow: np.ndarray | None = None):
        """(points, ball radii, objective with the speed changes' ramps, status); None
        points if it failed. ``slow`` sensors are passed slowly (a stop among them keeps its
        slow zone: its credit is the slow pass's)."""
        slow = np.zeros(len(stop), bool) if slow is None else slow
        self.stop.value = (stop & ~slow).astype(float)
        self.slow.value = slow.astype(float)
        self.go.value = (~stop & ~slow).astype(float)
        self.force.value = (np.zeros(len(stop)) if force is None else force.astype(float))
        try:
            self.problem.solve(solver=cp.CLARABEL, time_limit=self.time_limit_s)
            status = str(self.problem.status)
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
        if self.p.value is None or status not in ("optimal", "optimal_inaccurate"):
            return None, None, math.nan, status
        return (np.asarray(self.p.value, float), np.asarray(self.s.value, float).clip(0.0),
                float(self.problem.value) + self.ramps_wh(stop, slow), status)


def _socp(home, centres_m, radii_m, upload_s, cost, rows, stop, time_limit_s, force=None,
          time_weight=0.0):
    """One solve (tests and the figures in docs/collection.md)."""
    return _RouteSOCP(home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                      time_weight).solve(stop, force)


def solve_passes(home_m: np.ndarray, centres_m: np.ndarray, radii_m: np.ndarray,
                 upload_s: np.ndarray, cost: CostModel,
                 obstacles: tuple[Circle | Box, ...] = (), clearance_m: float = 0.0,
                 time_limit_s: float = 2.0, time_weight: float = 0.0) -> Passes:
    """The cheapest of ``pass_candidates`` by the SOCP's objective with the ramps."""
    found = pass_candidates(home_m, centres_m, radii_m, upload_s, cost, obstacles,
                            clearance_m, time_limit_s, time_weight)
    return min(found, key=lambda p: p.objective_wh)


def pass_candidates(home_m: np.ndarray, centres_m: np.ndarray, radii_m: np.ndarray,
                    upload_s: np.ndarray, cost: CostModel,
                    obstacles: tuple[Circle | Box, ...] = (), clearance_m: float = 0.0,
                    time_limit_s: float = 2.0, time_weight: float = 0.0,
                    modes: tuple[Passes, ...] = ()) -> list[Passes]:
    """The SOCP of the module docstring for one route (sensors in visiting order), for a few
    choices of how each sensor is passed — the combinatorial part the convex model cannot
    choose — each solved one a candidate (objective with the speed changes' ramps; the
    caller prices their trajectories, ``plan.build_vehicle``, and keeps the cheapest):
    1. all at cruise, dwelling where the data need it; D = the sensors that dwell;
    2. D stop; 3. every sensor whose disk can give its data at cruise forced to pass, the
    others stop; 4. D slow; 5. those that cannot pass at cruise slow, the others forced to
    pass; 6. all slow.
    A slow sensor that still needs a dwell stops at its pass point (slow zone kept). With
    ``modes`` only their choices (which stop, which pass slowly) are solved. When no choice
    solves, the one candidate keeps the centres with the full upload (always
    feasible; ``status`` says so)."""
    t0 = time.perf_counter()
    m = len(centres_m)
    home = np.asarray(home_m, float)[:2]
    if m == 0:
        return [Passes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool), 0.0,
                       "empty", 0.0, np.zeros(0, bool))]
    rows = _halfplanes(centres_m, radii_m, obstacles, clearance_m)
    need = SAFETY * upload_s + SAFETY_S
    can_pass = pass_credit_s(radii_m, cost.speed_m_s) >= need + 1e-6
    none = np.zeros(m, bool)
    socp = _RouteSOCP(home, centres_m, radii_m, upload_s, cost, rows, time_limit_s,
                      time_weight)
    per_s = cost.hover_wh_per_s + socp.lam
    found, status = [], "not solved"
    # (stop, forced to pass without dwelling, slow)
    trials = [(p.stop, None, p.slow_mask) for p in modes] or [(none, None, none)]
    while trials:
        stop, force, slow = trials.pop(0)
        pts, ball, value, status = socp.solve(stop, force, slow)
        if pts is None:
            continue
        credit = np.minimum(np.clip(radii_m - np.linalg.norm(pts - centres_m, axis=1), 0.0,
                                    None), ball)
        dwell = required_dwell_s(upload_s, credit, cost.speed_m_s, stop, cost.a_max_m_s2,
                                 slow, cost)
        dwell = np.where(dwell < MIN_DWELL_S, 0.0, dwell)
        stops = stop | (dwell > 0.0)
        new = stops & ~stop  # came to rest without the stop's price: add it
        value += per_s * (float(np.sum(new & ~slow)) * cost.stop_s + float(np.sum(
            new & slow)) * cost.collect_speed_m_s / cost.a_max_m_s2)
        found.append(Passes(pts, dwell, credit, stops, value, status,
                            time.perf_counter() - t0, slow.copy()))
        if not modes and force is None and not stop.any() and not slow.any() and stops.any():
            trials.append((stops, None, none))
            if can_pass.any() and not np.array_equal(~can_pass, stops):
                trials.append((~can_pass, can_pass, none))
            trials.append((none, None, stops))
            if (~can_pass).any():
                trials.append((none, can_pass, ~can_pass))
            trials.append((none, None, ~none))
    if not found:
        full = required_dwell_s(upload_s, np.zeros(m), cost.speed_m_s)
        return [Passes(np.asarray(centres_m, float), full, np.zeros(m), np.ones(m, bool),
                       math.nan, f"fallback to centres ({status})", time.perf_counter() - t0,
                       none)]
    return found
