"""Minimum-derivative plans kept in a corridor; Algorithm-3 timing as the thesis flies it."""

from __future__ import annotations

import numpy as np
import pytest

from companion.planning.errors import InvalidInput
from companion.planning.polycorridor import (
    distance_to_segment_m,
    energy_time_scale,
    plan_in_corridor,
)
from companion.planning.polynomial import PLANNER_ORDERS
from companion.planning.timing import allocate_times_algorithm3, plan_min_derivative

pytestmark = pytest.mark.unit

SQUARE_40 = np.array([[0, 0, 10], [40, 0, 10], [40, 40, 10], [0, 40, 10], [0, 0, 10]], float)


def _max_leg_deviation(traj, wps: np.ndarray) -> float:
    """Distance of dense samples to the nearest leg (a lower bound of the own-leg distance)."""
    pts = traj.sample(np.linspace(0.0, traj.duration_s, 4000))[:, :3]
    d = np.min([distance_to_segment_m(pts, wps[i], wps[i + 1]) for i in range(len(wps) - 1)],
               axis=0)
    return float(d.max())


def test_plain_min_snap_leaves_the_square_and_the_corridor_plan_does_not():
    plain = plan_min_derivative(SQUARE_40, 4, 15.0, 4.0, allocation="per_segment")
    assert _max_leg_deviation(plain, SQUARE_40) > 5.0  # the swing the issue measured
    for planner in ("minacc", "minjerk", "minsnap"):
        plan = plan_in_corridor(SQUARE_40, PLANNER_ORDERS[planner], 15.0, 4.0, corridor_m=2.0)
        assert plan.max_deviation_m <= 2.0
        assert _max_leg_deviation(plan.trajectory, SQUARE_40) <= 2.0 + 1e-6
        # every operator waypoint is still a knot, flown exactly
        for w in SQUARE_40:
            assert np.min(np.linalg.norm(plan.knots_m - w, axis=1)) < 1e-9
        v = np.linalg.norm(plan.trajectory.sample(np.linspace(0, plan.trajectory.duration_s,
                                                              3000), 1), axis=1)
        assert v.max() <= 15.0 + 1e-6


def test_bad_corridor_is_a_typed_error():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidInput) as err:
            plan_in_corridor(SQUARE_40, 4, 15.0, 4.0, corridor_m=bad)
        assert err.value.field == "corridor_m"


def test_thesis_allocation_is_algorithm_3_unstretched():
    wps = np.array([[0, 0, 3], [30, 0, 3], [30, 20, 3]], float)
    traj = plan_min_derivative(wps, 2, 5.0, 1.0, allocation="thesis")
    np.testing.assert_allclose(traj.segment_times_s, allocate_times_algorithm3(wps, 1.0))
    acc = np.linalg.norm(traj.sample(np.linspace(0, traj.duration_s, 2000), 2), axis=1)
    assert acc.max() > 1.0  # not stretched to honour a_max, as in the thesis
    stretched = plan_min_derivative(wps, 2, 5.0, 1.0, allocation="uniform")
    assert stretched.duration_s > traj.duration_s


def test_energy_time_scale_finds_the_interior_minimum_of_a_convex_cost():
    traj = plan_min_derivative(SQUARE_40, 2, 15.0, 4.0, allocation="per_segment")
    k, e = energy_time_scale(traj, lambda t: (t.duration_s / traj.duration_s - 1.7) ** 2 + 1.0)
    assert k == pytest.approx(1.7, abs=0.02) and e == pytest.approx(1.0, abs=1e-3)
    k, _ = energy_time_scale(traj, lambda t: t.duration_s)  # faster is always cheaper
    assert k == 1.0
