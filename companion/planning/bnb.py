"""Branch and bound on eq. 7.8's disjunctions for one vehicle (``clearance: "samples"``).

Each node is the convex problem of eq. 7.7 (double integrator, exact norm limits, rest to rest,
the variant's objective) with one chosen face for some (sample, obstacle) pairs; Clarabel
solves it (cvxpy, one DPP problem compiled once: faces are parameters). A node whose optimum
leaves every sample outside every grown obstacle is a feasible point of eq. 7.8; otherwise the
most violated (sample, obstacle) branches on its candidate faces (those the sample's reachable
lens allows, ``milp._candidates``). Best-first; a node is pruned when its relaxation is
infeasible or not below the incumbent by more than ``mip_gap``, so the incumbent returned
when the queue empties is the optimum of eq. 7.8 (to Clarabel's tolerance) and the bound is
proven. SCIP took 1.6 s on the thesis scene at δt 0.2 s (an SOC outer approximation per node);
these nodes are a few ms each.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from companion.planning.objectives import objective_expression

VIOLATION_TOL_M = 1e-6


@dataclass
class BnbResult:
    r: np.ndarray
    v: np.ndarray
    u: np.ndarray
    objective: float
    bound: float
    nodes: int
    proven: bool


def solve_samples_bnb(start, goal, n: int, dt: float, v_max: float, a_max: float,
                      planner: str, disjunctions: dict, lo: np.ndarray, hi: np.ndarray,
                      mip_gap: float, deadline: float) -> BnbResult | None:
    """``disjunctions[(k, j)]`` = candidate faces [(normal, h, big_m)] of sample k (1..n−1)
    and obstacle j; ``lo``/``hi`` (n, D) bound r_1..r_n. None if no feasible point was found
    before ``deadline`` (a time.perf_counter value) or the problem is infeasible."""
    dim = len(start)
    keys = sorted(disjunctions)
    r, v, u = cp.Variable((n + 1, dim)), cp.Variable((n + 1, dim)), cp.Variable((n, dim))
    nrm = cp.Parameter((len(keys), dim))
    rhs = cp.Parameter(len(keys))
    sel = np.zeros((len(keys), n + 1))
    for row, (k, _) in enumerate(keys):
        sel[row, k] = 1.0
    cons = [r[0] == start, v[0] == 0, r[n] == goal, v[n] == 0,
            r[1:] == r[:-1] + dt * v[:-1] + (dt * dt / 2) * u, v[1:] == v[:-1] + dt * u,
            cp.norm(v, 2, axis=1) <= v_max, cp.norm(u, 2, axis=1) <= a_max,
            r[1:] >= lo, r[1:] <= hi]
    if keys:
        cons.append(cp.sum(cp.multiply(nrm, sel @ r), axis=1) >= rhs)
    prob = cp.Problem(cp.Minimize(objective_expression(u, planner)), cons)

    def relax(choice: dict):
        nv, hv = np.zeros((len(keys), dim)), np.full(len(keys), -1.0)
        for row, key in enumerate(keys):
            if key in choice:
                nv[row], hv[row] = disjunctions[key][choice[key]][:2]
        nrm.value, rhs.value = nv, hv
        try:
            prob.solve(solver=cp.CLARABEL, time_limit=max(0.05, deadline - time.perf_counter()))
        except cp.error.SolverError:
            return None
        if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return None
        return float(prob.value), r.value.copy(), v.value.copy(), u.value.copy()

    def worst(rv: np.ndarray, choice: dict):
        best_key, best_slack = None, -VIOLATION_TOL_M
        for key in keys:
            if key in choice:
                continue
            slack = max(float(nv @ rv[key[0]]) - h for nv, h, _ in disjunctions[key])
            if slack < best_slack:
                best_key, best_slack = key, slack
        return best_key

    incumbent, nodes, tick = None, 0, 0
    pruned = np.inf  # smallest relaxation value discarded within mip_gap of an incumbent
    root = relax({})
    if root is None:
        return None
    heap = [(root[0], tick, {}, root)]
    while heap:
        if time.perf_counter() > deadline:
            break
        bound, _, choice, sol = heapq.heappop(heap)
        if incumbent is not None and bound >= incumbent[0] * (1.0 - mip_gap):
            pruned = min(pruned, bound)
            heap = []
            break
        nodes += 1
        key = worst(sol[1], choice)
        if key is None:  # eq. 7.8 holds at every sample: a feasible point, the best so far
            incumbent = sol
            continue
        for f in range(len(disjunctions[key])):
            child = {**choice, key: f}
            res = relax(child)
            if res is None:
                continue
            if incumbent is not None and res[0] >= incumbent[0] * (1.0 - mip_gap):
                pruned = min(pruned, res[0])
                continue
            tick += 1
            heapq.heappush(heap, (res[0], tick, child, res))
    if incumbent is None:
        return None
    open_bound = min((h[0] for h in heap), default=incumbent[0])
    bound = min(incumbent[0], open_bound, pruned)
    proven = not heap or open_bound >= incumbent[0] * (1.0 - mip_gap)
    return BnbResult(incumbent[1], incumbent[2], incumbent[3], incumbent[0], bound, nodes,
                     proven)
