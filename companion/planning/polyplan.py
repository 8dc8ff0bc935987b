"""Scenario adapter for the minimum-derivative planners (minvel..minsnap, thesis ch. 6).

The trajectory comes from ``companion.planning.timing.plan_min_derivative`` (another module's
API); here it is only sampled on the δt grid for the result, densely for the checks, and checked
against the scenario's limits, obstacles and separation like every other planner's output.
``horizon_s`` is an upper bound on the duration for these planners; the obstacles are not
planned around (the polynomial passes through the waypoints): a path that meets one is refused.
"""

from __future__ import annotations

import time

import numpy as np

from companion.planning.checks import check_scenario
from companion.planning.errors import Infeasible
from companion.planning.planner_entry import PlannerEntry
from companion.planning.polynomial import PLANNER_ORDERS
from companion.planning.result import SUBSTEPS, PlanResult, VehicleTrajectory
from companion.planning.scenario import Requirements, Scenario
from companion.planning.timing import plan_min_derivative


def _grid(duration_s: float, dt_s: float) -> np.ndarray:
    t = np.arange(0.0, duration_s - 1e-9, dt_s)
    return np.append(t, duration_s)


def plan_polynomial(sc: Scenario) -> PlanResult:
    """Plan each vehicle with ``plan_min_derivative`` and return the δt-sampled, checked result."""
    t0 = time.perf_counter()
    order = PLANNER_ORDERS[sc.planner]
    polys = [plan_min_derivative(v.waypoints, order, sc.limits.v_max_m_s, sc.limits.a_max_m_s2)
             for v in sc.vehicles]
    elapsed = time.perf_counter() - t0
    duration = max(p.duration_s for p in polys)
    if duration > sc.horizon_s + 1e-9:
        raise Infeasible(f"the {sc.planner} trajectory needs {duration:.2f} s > horizon_s",
                         field="horizon_s")
    trs = []
    t = _grid(duration, sc.dt_s)
    dense_t = _grid(duration, sc.dt_s / SUBSTEPS)
    for spec, p in zip(sc.vehicles, polys, strict=True):
        # vehicles that arrive early hover at their goal until the slowest one arrives
        tc, dc = np.minimum(t, p.duration_s), np.minimum(dense_t, p.duration_s)
        pos, vel, acc, _ = p.sample_all(tc)
        moving = (t <= p.duration_s)[:, None]
        trs.append(VehicleTrajectory(spec.id, t, pos[:, :sc.dim], vel[:, :sc.dim] * moving,
                                     acc[:, :sc.dim] * moving, dense_t,
                                     p.sample(dc)[:, :sc.dim], held_acceleration=False))
    trs_t = tuple(trs)
    checked = check_scenario(trs_t, sc)
    cost = float(sum(np.sum(tr.acceleration_m_s2 ** 2) for tr in trs_t))
    return PlanResult("optimal", sc.planner, cost, elapsed, trs_t, gap=0.0,
                      **checked.result_fields(),
                      info={"duration_s": duration, "order": order,
                            "cost_note": "sum of |a|^2 on the dt samples"})


PLANNER_ENTRIES = tuple(PlannerEntry(name, "polynomial", Requirements(), plan_polynomial)
                        for name in PLANNER_ORDERS)
