"""Minimum-derivative trajectories (eq. 6.1-6.2), Algorithm-3 timing and hard limits.

Every property is checked against an independent computation: a dense KKT system built from the
Gram matrix of the cost in the physical power basis, numpy's polynomial routines, plain Python
evaluation, and fine sampling grids.
"""

from __future__ import annotations

from math import perm

import numpy as np
import pytest

from companion.planning.errors import InvalidInput
from companion.planning.polynomial import (
    PLANNER_ORDERS,
    PiecewisePolynomial,
    min_derivative_trajectory,
)
from companion.planning.timing import allocate_times_algorithm3, plan_min_derivative

pytestmark = pytest.mark.unit

ORDERS = (1, 2, 3, 4)
P = np.polynomial.polynomial


def _random_case(seed: int, waypoint_count: int, dimension: int = 3):
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.normal(scale=3.0, size=(waypoint_count, dimension)), axis=0)
    times = rng.uniform(0.5, 3.0, size=waypoint_count - 1)
    return waypoints, times


def _kkt_reference(waypoints: np.ndarray, times: np.ndarray, order: int):
    """Min Σ∫(x^(n))² s.t. waypoints, rest-to-rest, C^(n-1): dense KKT, physical power basis.

    Only continuity of derivatives 1..n-1 is imposed; the higher continuity the closed form
    claims must come out of the optimisation. Returns coefficients (S, 2n, D) of (t - t_i)^p
    and the cost per column (D,).
    """
    segments, size = times.size, 2 * order
    unknowns = segments * size
    gram = np.zeros((unknowns, unknowns))
    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []

    def derivative_row(segment: int, k: int, t: float) -> np.ndarray:
        row = np.zeros(unknowns)
        for p in range(k, size):
            row[segment * size + p] = perm(p, k) * t ** (p - k)
        return row

    zero = np.zeros(waypoints.shape[1])
    for i, duration in enumerate(times):
        for p in range(order, size):
            for q in range(order, size):
                power = p + q - 2 * order + 1
                gram[i * size + p, i * size + q] = (
                    perm(p, order) * perm(q, order) * duration**power / power
                )
        rows += [derivative_row(i, 0, 0.0), derivative_row(i, 0, duration)]
        rhs += [waypoints[i], waypoints[i + 1]]
        for k in range(1, order):
            if i + 1 < segments:
                rows.append(derivative_row(i, k, duration) - derivative_row(i + 1, k, 0.0))
                rhs.append(zero)
    for k in range(1, order):
        rows += [derivative_row(0, k, 0.0), derivative_row(segments - 1, k, times[-1])]
        rhs += [zero, zero]
    constraints, values = np.array(rows), np.array(rhs)
    kkt = np.block(
        [
            [2.0 * gram, constraints.T],
            [constraints, np.zeros((len(rows), len(rows)))],
        ]
    )
    solution = np.linalg.solve(kkt, np.vstack((np.zeros((unknowns, values.shape[1])), values)))
    coefficients = solution[:unknowns]
    cost = np.einsum("ud,uv,vd->d", coefficients, gram, coefficients)
    return coefficients.reshape(segments, size, -1), cost


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("waypoint_count", [2, 3, 5])
def test_closed_form_equals_kkt_qp(order: int, waypoint_count: int) -> None:
    waypoints, times = _random_case(10 * order + waypoint_count, waypoint_count, dimension=2)
    trajectory = min_derivative_trajectory(waypoints, times, order)
    reference, reference_cost = _kkt_reference(waypoints, times, order)
    np.testing.assert_allclose(
        trajectory.power_basis_coefficients(), reference, rtol=1e-7, atol=1e-8
    )
    np.testing.assert_allclose(trajectory.cost(), reference_cost, rtol=1e-7)


def test_closed_form_matches_a_conic_solver() -> None:
    cp = pytest.importorskip("cvxpy")
    waypoints, times = _random_case(7, 4, dimension=1)
    order = 3
    trajectory = min_derivative_trajectory(waypoints, times, order)
    size = 2 * order
    coefficients = cp.Variable((times.size, size))
    cost, constraints = 0, []
    for i, duration in enumerate(times):
        # ∫ (x''')² dt: jerk = Σ_p perm(p, 3) c_p t^(p-3); exact Gram, Cholesky-factored
        gram = np.array(
            [
                [
                    perm(p, order) * perm(q, order) * duration ** (p + q - 5) / (p + q - 5)
                    if p >= order and q >= order
                    else 0.0
                    for q in range(size)
                ]
                for p in range(size)
            ]
        )
        factor = np.linalg.cholesky(gram[order:, order:] + 1e-14 * np.eye(order))
        cost = cost + cp.sum_squares(factor.T @ coefficients[i, order:])
        at_end = [
            [perm(p, k) * duration ** (p - k) if p >= k else 0.0 for p in range(size)]
            for k in range(order)
        ]
        constraints += [coefficients[i, 0] == waypoints[i, 0]]
        constraints += [np.array(at_end[0]) @ coefficients[i] == waypoints[i + 1, 0]]
        for k in range(1, order):
            start_k = coefficients[i, k] * perm(k, k)
            end_k = np.array(at_end[k]) @ coefficients[i]
            if i == 0:
                constraints.append(start_k == 0)
            if i == times.size - 1:
                constraints.append(end_k == 0)
            else:
                constraints.append(end_k == coefficients[i + 1, k] * perm(k, k))
    problem = cp.Problem(cp.Minimize(cost), constraints)
    problem.solve(solver=cp.CLARABEL)
    assert problem.status == cp.OPTIMAL
    np.testing.assert_allclose(trajectory.cost()[0], problem.value, rtol=1e-5)
    np.testing.assert_allclose(
        trajectory.power_basis_coefficients()[:, :, 0], coefficients.value, rtol=1e-4, atol=1e-5
    )


@pytest.mark.parametrize("order", ORDERS)
def test_waypoints_hit_and_rest_to_rest(order: int) -> None:
    waypoints, times = _random_case(order, 6, dimension=4)
    trajectory = min_derivative_trajectory(waypoints, times, order)
    np.testing.assert_allclose(trajectory.sample(trajectory.knot_times_s), waypoints, atol=1e-9)
    assert trajectory.knot_times_s[0] == 0.0
    assert trajectory.duration_s == pytest.approx(times.sum())
    assert trajectory.dimension == 4
    assert trajectory.coefficients.shape == (5, 2 * order, 4)
    coefficients = trajectory.power_basis_coefficients()
    for k in range(1, order):
        start = coefficients[0, k] * perm(k, k)
        end = [P.polyval(times[-1], P.polyder(coefficients[-1, :, d], k)) for d in range(4)]
        np.testing.assert_allclose(start, 0.0, atol=1e-9)
        np.testing.assert_allclose(end, 0.0, atol=1e-8)


@pytest.mark.parametrize("order", ORDERS)
def test_continuity_up_to_2n_minus_2_at_interior_knots(order: int) -> None:
    waypoints, times = _random_case(100 + order, 6, dimension=3)
    trajectory = min_derivative_trajectory(waypoints, times, order)
    coefficients = trajectory.power_basis_coefficients()
    jumps = []
    for k in range(2 * order):
        for i in range(times.size - 1):
            for d in range(3):
                left = P.polyval(times[i], P.polyder(coefficients[i, :, d], k))
                right = P.polyval(0.0, P.polyder(coefficients[i + 1, :, d], k))
                scale = 1.0 + abs(left)
                if k <= 2 * order - 2:
                    assert abs(left - right) <= 1e-8 * scale, (k, i, d)
                else:
                    jumps.append(abs(left - right) / scale)
    assert max(jumps) > 1e-3  # the (2n-1)-th derivative does jump: the claim is not vacuous
    # the same through the public sampler, as one-sided limits
    knots = trajectory.knot_times_s[1:-1]
    for k in range(min(2 * order - 2, 4) + 1):
        left = trajectory.sample(knots - 1e-7, k)
        right = trajectory.sample(knots + 1e-7, k)
        np.testing.assert_allclose(left, right, rtol=1e-4, atol=1e-4)


def _scalar_reference(trajectory: PiecewisePolynomial, t: float, k: int) -> list[float]:
    """Plain Python evaluation: linear search for the segment, Σ perm(p,k) c_p s^(p-k)."""
    t = min(max(t, 0.0), trajectory.duration_s)
    knots = [float(x) for x in trajectory.knot_times_s]
    segment = max(i for i in range(len(knots) - 1) if knots[i] <= t)
    local = t - knots[segment]
    coefficients = trajectory.power_basis_coefficients()[segment]
    return [
        sum(
            perm(p, k) * coefficients[p, d] * local ** (p - k)
            for p in range(k, coefficients.shape[0])
        )
        for d in range(trajectory.dimension)
    ]


@pytest.mark.parametrize("order", ORDERS)
def test_vectorised_sample_equals_scalar_evaluation(order: int) -> None:
    waypoints, times = _random_case(200 + order, 5)
    trajectory = min_derivative_trajectory(waypoints, times, order)
    t = np.concatenate((np.linspace(0.0, trajectory.duration_s, 37), trajectory.knot_times_s))
    position, velocity, acceleration, jerk = trajectory.sample_all(t)
    for k, sampled in enumerate((position, velocity, acceleration, jerk)):
        assert sampled.shape == (t.size, 3)
        np.testing.assert_allclose(sampled, trajectory.sample(t, k))
        reference = np.array([_scalar_reference(trajectory, float(x), k) for x in t])
        np.testing.assert_allclose(sampled, reference, rtol=1e-9, atol=1e-9)
    snap = trajectory.sample(t, 4)
    reference = np.array([_scalar_reference(trajectory, float(x), 4) for x in t])
    np.testing.assert_allclose(snap, reference, rtol=1e-9, atol=1e-9)
    assert trajectory.sample(1.0).shape == (1, 3)


def test_sample_clamps_time_and_is_at_rest_outside() -> None:
    waypoints, times = _random_case(3, 4)
    trajectory = min_derivative_trajectory(waypoints, times, 2)  # min-acc: a ≠ 0 at the ends
    before, after = -1.0, trajectory.duration_s + 5.0
    np.testing.assert_allclose(trajectory.sample([before, after]), waypoints[[0, -1]])
    for k in range(1, 5):
        np.testing.assert_array_equal(trajectory.sample([before, after], k), 0.0)
    assert np.linalg.norm(trajectory.sample(trajectory.duration_s, 2)) > 0.0


def test_scaled_trajectory_keeps_its_path() -> None:
    waypoints, times = _random_case(4, 5)
    trajectory = min_derivative_trajectory(waypoints, times, 4)
    factor = 2.5
    slower = trajectory.scaled(factor)
    t = np.linspace(0.0, trajectory.duration_s, 50)
    np.testing.assert_allclose(slower.duration_s, factor * trajectory.duration_s)
    for k in range(4):
        np.testing.assert_allclose(
            slower.sample(factor * t, k), trajectory.sample(t, k) / factor**k, atol=1e-12
        )
    # and equals re-solving with stretched segment times
    resolved = min_derivative_trajectory(waypoints, factor * times, 4)
    np.testing.assert_allclose(resolved.sample(factor * t), slower.sample(factor * t), atol=1e-9)


def test_large_problem_with_very_uneven_segment_times() -> None:
    rng = np.random.default_rng(5)
    waypoints = np.cumsum(rng.normal(size=(301, 3)), axis=0)
    times = 10.0 ** rng.uniform(-1.5, 1.5, size=300)
    trajectory = min_derivative_trajectory(waypoints, times, 4)
    np.testing.assert_allclose(trajectory.sample(trajectory.knot_times_s), waypoints, atol=1e-8)
    knots = trajectory.knot_times_s[1:-1]
    for k in range(1, 5):
        left = trajectory.sample(knots - 1e-9, k)
        right = trajectory.sample(knots + 1e-9, k)
        np.testing.assert_allclose(left, right, rtol=1e-4, atol=1e-4)


def test_allocation_is_rest_to_rest_bang_bang() -> None:
    waypoints = np.array([[0.0, 0.0, 0.0, 0.0], [4.0, 0.0, 0.0, 3.0], [7.0, 4.0, 12.0, -1.0]])
    times = allocate_times_algorithm3(waypoints, 2.0)  # yaw column ignored
    np.testing.assert_allclose(times, [2.0 * np.sqrt(4.0 / 2.0), 2.0 * np.sqrt(13.0 / 2.0)])
    # a bang-bang rest-to-rest move covers d in T with peak speed a·T/2
    assert 2.0 * (0.5 * 2.0 * (times[0] / 2.0) ** 2) == pytest.approx(4.0)


def _fine_peaks(trajectory: PiecewisePolynomial, columns: int = 3) -> tuple[float, float]:
    points_per_segment = 4000
    t = np.concatenate(
        [
            np.linspace(a, b, points_per_segment)
            for a, b in zip(trajectory.knot_times_s[:-1], trajectory.knot_times_s[1:], strict=True)
        ]
    )
    _, velocity, acceleration, _ = trajectory.sample_all(t)
    speed = np.linalg.norm(velocity[:, :columns], axis=1).max()
    return float(speed), float(np.linalg.norm(acceleration[:, :columns], axis=1).max())


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("allocation", ["uniform", "per_segment"])
@pytest.mark.parametrize(("v_max", "a_max"), [(2.0, 1.0), (8.0, 0.3), (0.5, 4.0)])
def test_plan_respects_hard_limits_on_a_fine_grid(
    order: int, allocation: str, v_max: float, a_max: float
) -> None:
    waypoints, _ = _random_case(300 + order, 7)
    trajectory = plan_min_derivative(waypoints, order, v_max, a_max, allocation=allocation)
    speed, accel = _fine_peaks(trajectory)
    assert speed <= v_max
    if order > 1:
        assert accel <= a_max
    np.testing.assert_allclose(trajectory.sample(trajectory.knot_times_s), waypoints, atol=1e-8)
    algorithm3 = allocate_times_algorithm3(waypoints, a_max).sum()
    if allocation == "uniform":
        assert trajectory.duration_s >= algorithm3 * (1.0 - 1e-12)
    else:  # redistributed and sped up until a limit binds
        binding = max(speed / v_max, np.sqrt(accel / a_max) if order > 1 else 0.0)
        assert binding > 0.97


@pytest.mark.parametrize("order", ORDERS)
def test_per_segment_allocation_is_never_slower(order: int) -> None:
    waypoints, _ = _random_case(400 + order, 9)
    uniform = plan_min_derivative(waypoints, order, 3.0, 1.5)
    per_segment = plan_min_derivative(waypoints, order, 3.0, 1.5, allocation="per_segment")
    assert per_segment.duration_s <= uniform.duration_s


def test_min_velocity_is_piecewise_linear_and_limits_speed_only() -> None:
    waypoints, _ = _random_case(8, 5)
    trajectory = plan_min_derivative(waypoints, PLANNER_ORDERS["minvel"], 1.0, 0.5)
    assert trajectory.order == 1 and trajectory.coefficients.shape[1] == 2
    middles = 0.5 * (trajectory.knot_times_s[:-1] + trajectory.knot_times_s[1:])
    expected = np.diff(waypoints, axis=0) / trajectory.segment_times_s[:, None]
    np.testing.assert_allclose(trajectory.sample(middles, 1), expected)
    assert np.linalg.norm(expected, axis=1).max() <= 1.0
    np.testing.assert_array_equal(trajectory.sample(middles, 2), 0.0)


def test_yaw_is_unwrapped_extra_column_and_not_limited() -> None:
    waypoints = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [5.0, 5.0, 2.0]])
    yaw = np.array([3.0, -3.0, 3.0])  # crossing ±π: unwrapped, 0.28 rad steps
    trajectory = plan_min_derivative(waypoints, 4, 2.0, 1.0, yaw_rad=yaw)
    assert trajectory.dimension == 4
    np.testing.assert_allclose(trajectory.sample(trajectory.knot_times_s)[:, 3], np.unwrap(yaw))
    assert np.ptp(trajectory.sample(np.linspace(0.0, trajectory.duration_s, 200))[:, 3]) < 0.6
    speed, accel = _fine_peaks(trajectory, columns=3)
    assert speed <= 2.0 and accel <= 1.0
    without = plan_min_derivative(waypoints, 4, 2.0, 1.0)
    assert trajectory.duration_s == pytest.approx(without.duration_s)


def test_planner_orders() -> None:
    assert PLANNER_ORDERS == {"minvel": 1, "minacc": 2, "minjerk": 3, "minsnap": 4}


GOOD = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0], [3.0, 2.0, 1.0]])


def _with(row: int, value: list[float]) -> np.ndarray:
    waypoints = GOOD.copy()
    waypoints[row] = value
    return waypoints


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"waypoints": _with(2, [1.0, 0.0, 0.0])}, "waypoints[2]"),
        ({"waypoints": _with(1, [np.nan, 0.0, 0.0])}, "waypoints[1]"),
        ({"waypoints": _with(3, [np.inf, 0.0, 0.0])}, "waypoints[3]"),
        ({"waypoints": GOOD[:1]}, "waypoints"),
        ({"waypoints": GOOD[:, 0]}, "waypoints"),
        ({"waypoints": np.zeros((4, 0))}, "waypoints"),
        ({"waypoints": np.column_stack((GOOD, GOOD[:, 0]))}, "waypoints"),
        ({"waypoints": [["a", "b", "c"], [1, 2, 3]]}, "waypoints"),
        ({"v_max_m_s": 0.0}, "v_max_m_s"),
        ({"v_max_m_s": float("nan")}, "v_max_m_s"),
        ({"a_max_m_s2": -1.0}, "a_max_m_s2"),
        ({"a_max_m_s2": float("inf")}, "a_max_m_s2"),
        ({"check_dt_s": 0.0}, "check_dt_s"),
        ({"order": 0}, "order"),
        ({"order": 5}, "order"),
        ({"order": 2.0}, "order"),
        ({"order": True}, "order"),
        ({"yaw_rad": np.zeros(3)}, "yaw_rad"),
        ({"yaw_rad": np.array([0.0, np.nan, 0.0, 0.0])}, "yaw_rad[1]"),
        ({"allocation": "greedy"}, "allocation"),
    ],
)
def test_plan_rejects_bad_input_naming_the_field(kwargs: dict, field: str) -> None:
    arguments = {"waypoints": GOOD, "order": 4, "v_max_m_s": 2.0, "a_max_m_s2": 1.0} | kwargs
    with pytest.raises(InvalidInput) as raised:
        plan_min_derivative(**arguments)
    assert raised.value.field == field
    assert raised.value.to_dict()["cause"] == "invalid_input"


@pytest.mark.parametrize(
    ("waypoints", "times", "order", "field"),
    [
        (_with(1, [0.0, 0.0, 0.0]), np.ones(3), 3, "waypoints[1]"),
        (GOOD, np.ones(2), 3, "segment_times_s"),
        (GOOD, np.array([1.0, 0.0, 1.0]), 3, "segment_times_s[1]"),
        (GOOD, np.array([1.0, 1.0, np.nan]), 3, "segment_times_s[2]"),
        (GOOD, np.ones(3), 7, "order"),
    ],
)
def test_solver_rejects_bad_input_naming_the_field(waypoints, times, order, field) -> None:
    with pytest.raises(InvalidInput) as raised:
        min_derivative_trajectory(waypoints, times, order)
    assert raised.value.field == field


def test_allocation_rejects_zero_length_steps_and_bad_limits() -> None:
    spin_in_place = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]])
    with pytest.raises(InvalidInput) as raised:
        allocate_times_algorithm3(spin_in_place, 1.0)
    assert raised.value.field == "waypoints[1]"
    with pytest.raises(InvalidInput) as raised:
        allocate_times_algorithm3(GOOD, 0.0)
    assert raised.value.field == "a_max_m_s2"


def test_trajectory_methods_reject_bad_arguments() -> None:
    trajectory = min_derivative_trajectory(GOOD, np.ones(3), 4)
    for call, field in [
        (lambda: trajectory.sample(0.5, 5), "derivative"),
        (lambda: trajectory.sample(0.5, 1.0), "derivative"),
        (lambda: trajectory.sample([0.0, np.nan]), "t_s"),
        (lambda: trajectory.scaled(0.0), "factor"),
        (lambda: trajectory.scaled(np.inf), "factor"),
        (lambda: PiecewisePolynomial(np.array([0.0, 1.0]), np.zeros((1, 3, 2)), 2), "coefficients"),
        (lambda: PiecewisePolynomial(np.array([1.0, 2.0]), np.zeros((1, 4, 2)), 2), "knot_times_s"),
    ]:
        with pytest.raises(InvalidInput) as raised:
            call()
        assert raised.value.field == field
    with pytest.raises(AttributeError):
        trajectory.order = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        trajectory.coefficients[0, 0, 0] = 1.0
