"""Issue 12 must-show on 50 seeded random scenes (2D, 1–6 boxes and circles, safety 0.35 m),
both clearance semantics, δt = 1 s to stay fast: every trajectory a planner returns keeps its
clearance on a fine grid (24 points per step of the exact held-acceleration motion, or the
planner's own dense samples), and IRRTOPTACC's median cost is within 1.10× of OPTACC's (IRRT*
on an iteration budget: the same costs whatever the load).

The grid check is written here, independent of ``checks.py``. Planners may refuse a scene (a
typed error); only returned trajectories are judged. Integration tier: about five minutes.
"""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from companion.planning.errors import PlanningError
from companion.planning.geometry import Box, Circle
from companion.planning.random_scenes import IRRT_ITERATIONS, random_scene
from companion.planning.registry import plan_scenario
from companion.planning.scenario import Options

pytestmark = pytest.mark.integration
SEEDS = range(50)
PLANNERS = ("optacc", "irrtoptacc", "irrtoptdacc", "minenergy", "minacc")


def _distance(o, p: np.ndarray) -> np.ndarray:
    if isinstance(o, Circle):
        return np.maximum(0.0, np.linalg.norm(p - np.array(o.center_m), axis=1) - o.radius_m)
    assert isinstance(o, Box)
    gap = np.maximum(0.0, np.maximum(np.array(o.min_m) - p, p - np.array(o.max_m)))
    return np.linalg.norm(gap, axis=1)


def _outside_grown(o, p: np.ndarray, d: float) -> np.ndarray:
    """Eq. 7.8: outside the box grown face by face (the circle grown by d)."""
    if isinstance(o, Circle):
        return np.linalg.norm(p - np.array(o.center_m), axis=1) >= o.radius_m + d - 1e-5
    lo, hi = np.array(o.min_m) - d + 1e-5, np.array(o.max_m) + d - 1e-5
    return np.any((p <= lo) | (p >= hi), axis=1)


def _fine_points(tr, dt: float) -> np.ndarray:
    if not tr.held_acceleration:
        return tr.dense_position_m
    tau = np.linspace(0.0, dt, 25)[:, None]
    return np.vstack([tr.position_m[k] + tr.velocity_m_s[k] * tau
                      + 0.5 * tr.acceleration_m_s2[k] * tau ** 2
                      for k in range(len(tr.t_s) - 1)])


@pytest.mark.parametrize("clearance", ["samples", "continuous"])
def test_every_returned_trajectory_keeps_its_clearance(clearance):
    returned, ratios = 0, []
    for seed in SEEDS:
        costs = {}
        for planner in PLANNERS:
            sc = random_scene(seed, dt_s=1.0, clearance=clearance, planner=planner,
                              options=Options(time_limit_s=3.0,
                                              irrt_iterations=IRRT_ITERATIONS))
            try:
                res = plan_scenario(sc)
            except PlanningError:
                continue
            returned += 1
            assert res.clearance == clearance
            for tr in res.vehicles:
                pts = _fine_points(tr, sc.dt_s)
                for j, o in enumerate(sc.obstacles):
                    if clearance == "continuous":
                        worst = float(np.min(_distance(o, pts)))
                        assert worst >= sc.safety_distance_m - 1e-4, (seed, planner, j, worst)
                    else:
                        assert np.all(_outside_grown(o, tr.position_m, sc.safety_distance_m)), \
                            (seed, planner, j)
            costs[planner] = res.cost
        if "optacc" in costs and "irrtoptacc" in costs:
            ratios.append(costs["irrtoptacc"] / costs["optacc"])
    assert returned >= 100  # the check judged many trajectories, not none
    assert len(ratios) >= 40
    # issue 12's goal: a median <= 1.10 in both semantics. IRRT* runs on an iteration budget
    # here (IRRT_ITERATIONS), so the figure does not depend on the machine's load; measured
    # 1.000 (samples) and 1.012 (continuous).
    assert statistics.median(ratios) <= 1.10, statistics.median(ratios)
