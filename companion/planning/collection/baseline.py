"""The baseline a simple operator would fly: a nearest-neighbour tour, hovering over each sensor.

One nearest-neighbour tour over every sensor's position, from the first vehicle's home; cut
into k contiguous pieces of equal sensor count (the first pieces one longer), piece j to the
j-th vehicle (its layer, as the plan's); a sensor that vehicle's layer cannot reach moves to
the lowest-layer vehicle that reaches it; then each vehicle visits its sensors in
nearest-neighbour order from its own home. It flies home → over each sensor → home with the
plan's acceleration, at the speed of least energy per metre (``cost.CostModel`` with no price
of time: 13.2 m/s for the f450, where the plan's 15 m/s buys time), stopping over each sensor
and hovering there until its data are in (planned: the full upload at the rate directly
overhead; flown: ``fly.py`` holds until the sensor is complete), around obstacles by the same
detours. No battery check: it is the comparison, not a plan.
"""

from __future__ import annotations

import time

import numpy as np

from companion.planning.collection.cost import CostModel
from companion.planning.collection.detour import corners
from companion.planning.collection.passes import Passes
from companion.planning.collection.plan import CollectionPlan, build_vehicle
from companion.planning.collection.problem import CollectionProblem, validate


def nearest_neighbour(start: np.ndarray, pts: np.ndarray, idx: list[int]) -> list[int]:
    """``idx`` (indices into ``pts``) in nearest-neighbour order from ``start``."""
    left, here, out = list(idx), np.asarray(start, float), []
    while left:
        d = np.linalg.norm(pts[left] - here, axis=1)
        j = left.pop(int(np.argmin(d)))
        out.append(j)
        here = pts[j]
    return out


def split(problem: CollectionProblem, xy: np.ndarray) -> list[list[int]]:
    k, n = len(problem.vehicles), len(problem.sensors)
    tour = nearest_neighbour(problem.vehicles[0].home_m, xy, list(range(n)))
    sizes = [n // k + (1 if j < n % k else 0) for j in range(k)]
    pieces, at = [], 0
    for size in sizes:
        pieces.append(tour[at:at + size])
        at += size
    for j in range(k):
        for s in list(pieces[j]):
            sensor = problem.sensors[s]
            if sensor.rate_kb_s(problem.layer_m(j)) <= 0.0:
                pieces[j].remove(s)
                low = next(v for v in range(k)
                           if sensor.rate_kb_s(problem.layer_m(v)) > 0.0)
                pieces[low].append(s)
    return pieces


def plan_baseline(problem: CollectionProblem) -> CollectionPlan:
    t0 = time.perf_counter()
    validate(problem)
    cost = CostModel.of(problem.v_max_m_s, problem.a_max_m_s2)
    xy = problem.sensor_xy_m()
    corner_pts = (corners(problem.obstacles, problem.safety_distance_m)
                  if problem.obstacles else None)
    plans = []
    for k, piece in enumerate(split(problem, xy)):
        if not piece:
            continue
        order = nearest_neighbour(problem.vehicles[k].home_m, xy, piece)
        layer = problem.layer_m(k)
        dwell = np.array([problem.sensors[j].data_kb / problem.sensors[j].rate_kb_s(layer)
                          for j in order])
        passes = Passes(xy[order], dwell, np.zeros(len(order)), np.ones(len(order), bool),
                        float("nan"), "baseline", 0.0)
        plans.append(build_vehicle(problem, k, tuple(order), passes, cost, "baseline",
                                   corner_pts))
    return CollectionPlan(problem, tuple(plans), time.perf_counter() - t0, None, "baseline")
