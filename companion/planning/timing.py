"""Time allocation for minimum-derivative trajectories, and hard speed/acceleration limits.

``allocate_times_algorithm3`` is the thesis' allocation (Algorithm 3): every segment gets the
rest-to-rest bang-bang time T = 2·sqrt(d / a_max). ``plan_min_derivative`` then solves the
trajectory (``companion.planning.polynomial``), checks |v| and |a| on a fine grid and stretches
time until both limits hold; a stretched trajectory keeps its path (v scales 1/k, a 1/k²).

Limits are Euclidean norms over the position columns (x, y, z in metres, local frame); a yaw
column is carried along but not limited. Between grid points a peak can exceed the sampled one;
with ≥ 64 intervals per segment the excess measured over random missions of every order is
< 0.1 %, so the 1 % margin (LIMIT_MARGIN) keeps the continuous trajectory within its limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.planning.errors import ConstraintViolation, InvalidInput
from companion.planning.polynomial import (
    PiecewisePolynomial,
    min_derivative_trajectory,
    validate_order,
    validate_waypoints,
)

LIMIT_MARGIN = 0.01  # a rescaled trajectory peaks at (1 - margin) of its limit on the grid
MIN_CHECK_POINTS_PER_SEGMENT = 64  # grid points per segment, whatever check_dt_s
MIN_SEGMENT_LENGTH_M = 1e-6  # shorter position steps count as duplicate waypoints
_MAX_RESCALES = 8
_RATIO_TOLERANCE = 1e-9  # rounding slack when a rescaled peak lands exactly on its target
_PER_SEGMENT_ITERATIONS = 12

Allocation = Literal["thesis", "uniform", "per_segment"]
ALLOCATIONS: tuple[str, ...] = ("thesis", "uniform", "per_segment")


def _positive(value: object, field: str) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInput(f"{field} must be a number, got {value!r}", field=field) from None
    if not np.isfinite(number) or number <= 0.0:
        raise InvalidInput(f"{field} must be finite and > 0, got {value!r}", field=field)
    return number


def allocate_times_algorithm3(waypoints: np.ndarray, a_max_m_s2: float) -> np.ndarray:
    """Segment times T_i = 2·sqrt(d_i / a_max) in s (thesis Algorithm 3), shape (K-1,).

    d_i is the Euclidean length (m) of segment i over the position columns, i.e. the first
    min(D, 3) columns of waypoints (K, D). A zero-length step (a pure yaw turn included) has no
    Algorithm-3 time and is refused as a duplicate waypoint.
    """
    points = validate_waypoints(waypoints)
    a_max = _positive(a_max_m_s2, "a_max_m_s2")
    positions = points[:, : min(points.shape[1], 3)]
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    short = np.flatnonzero(lengths < MIN_SEGMENT_LENGTH_M)
    if short.size:
        raise InvalidInput(
            f"waypoint repeats the previous position (step {lengths[short[0]]:.3g} m)",
            field=f"waypoints[{short[0] + 1}]",
        )
    return 2.0 * np.sqrt(lengths / a_max)


def peak_speed_and_acceleration(
    trajectory: PiecewisePolynomial, position_columns: int, check_dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-segment maxima of |v| (m/s) and |a| (m/s²) over the first position_columns columns.

    Sampled on a uniform grid per segment, both ends included, with spacing ≤ check_dt_s and at
    least MIN_CHECK_POINTS_PER_SEGMENT intervals. Interval counts are rounded up (8 steps per
    octave) so that segments share grids and each group is one matrix product. Shapes (S,), (S,).
    """
    durations = trajectory.segment_times_s
    needed = np.maximum(MIN_CHECK_POINTS_PER_SEGMENT, np.ceil(durations / check_dt_s)).astype(int)
    quantum = 2 ** np.maximum(np.floor(np.log2(needed)).astype(int) - 3, 0)
    intervals = -(-needed // quantum) * quantum  # round up: ≤ 12.5 % extra points
    speed_peak = np.empty(durations.size)
    accel_peak = np.empty(durations.size)
    for derivative, peak in ((1, speed_peak), (2, accel_peak)):
        coefficients = trajectory.derivative_coefficients(derivative)[:, :, :position_columns]
        powers = np.arange(coefficients.shape[1])
        stacked = np.ascontiguousarray(coefficients.transpose(1, 0, 2))  # (L, S, C)
        for count in np.unique(intervals):
            group = np.flatnonzero(intervals == count)
            basis = np.linspace(0.0, 1.0, count + 1)[:, None] ** powers[None, :]  # (P, L)
            values = basis @ stacked[:, group, :].reshape(powers.size, -1)  # d^k x/dτ^k
            squared = np.square(values).reshape(count + 1, group.size, -1).sum(axis=2)
            peak[group] = np.sqrt(squared.max(axis=0)) / durations[group] ** derivative
    return speed_peak, accel_peak


@dataclass(frozen=True)
class _Limits:
    position_columns: int
    v_max_m_s: float
    a_max_m_s2: float | None  # None: not enforced (order 1, piecewise linear)
    check_dt_s: float

    def peaks(self, trajectory: PiecewisePolynomial) -> tuple[np.ndarray, np.ndarray]:
        return peak_speed_and_acceleration(trajectory, self.position_columns, self.check_dt_s)

    def time_ratio(self, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
        """Stretch factor that brings each peak to (1 - margin) of its limit (v ∝ 1/k, a ∝ 1/k²)."""
        ratio = speed / (self.v_max_m_s * (1.0 - LIMIT_MARGIN))
        if self.a_max_m_s2 is not None:
            ratio = np.maximum(ratio, np.sqrt(accel / (self.a_max_m_s2 * (1.0 - LIMIT_MARGIN))))
        return ratio


def _fit_uniformly(
    trajectory: PiecewisePolynomial, limits: _Limits, *, allow_speedup: bool
) -> tuple[PiecewisePolynomial, np.ndarray]:
    """Rescale time uniformly until every grid peak is ≤ (1 - margin) of its limit.

    Without ``allow_speedup`` only slows down (a trajectory already within the margin is returned
    as is); with it, also speeds up until the binding stretch ratio is in [1 - margin, 1], i.e.
    the binding limit is nearly tight.

    Returns the trajectory and its per-segment stretch ratios (see ``_Limits.time_ratio``).
    """
    for _ in range(_MAX_RESCALES):
        speed, accel = limits.peaks(trajectory)
        ratio = limits.time_ratio(speed, accel)
        worst = float(ratio.max())
        if worst <= 1.0 + _RATIO_TOLERANCE and (not allow_speedup or worst >= 1.0 - LIMIT_MARGIN):
            return trajectory, ratio
        trajectory = trajectory.scaled(worst if allow_speedup else max(worst, 1.0))
    raise ConstraintViolation("time rescaling did not bring |v| and |a| within their limits")


def _refine_per_segment(
    columns: np.ndarray, order: int, limits: _Limits, start: PiecewisePolynomial
) -> PiecewisePolynomial:
    """Shorten the segments that stay below the limits; keep a step only if the flight shortens.

    Heuristic descent on the total duration: T_i ← T_i · (r_i / max r)^step, where r_i is
    segment i's own stretch ratio, each proposal made feasible by ``_fit_uniformly``; the step
    halves when a proposal does not shorten the flight. Segments are coupled, so the full step
    can make things worse (the binding segment gets worse as its neighbours shrink): the line
    search keeps the result monotone, and never longer than the uniform one.
    """
    best, ratio = _fit_uniformly(start, limits, allow_speedup=True)
    step = 1.0
    for _ in range(_PER_SEGMENT_ITERATIONS):
        relative = np.clip(ratio / ratio.max(), 0.5, 1.0)
        if step < 0.1 or np.all(relative > 1.0 - LIMIT_MARGIN):
            break  # converged, or every segment already touches a limit
        proposal = min_derivative_trajectory(columns, best.segment_times_s * relative**step, order)
        candidate, candidate_ratio = _fit_uniformly(proposal, limits, allow_speedup=True)
        if candidate.duration_s < best.duration_s * (1.0 - 1e-3):
            best, ratio = candidate, candidate_ratio
        else:
            step *= 0.5
    return best


def plan_min_derivative(
    waypoints: np.ndarray,
    order: int,
    v_max_m_s: float,
    a_max_m_s2: float,
    *,
    yaw_rad: np.ndarray | None = None,
    check_dt_s: float = 0.01,
    allocation: Allocation = "uniform",
) -> PiecewisePolynomial:
    """Minimum-derivative trajectory through waypoints (K, 1..3) whose |v| and |a| stay in limits.

    Steps: Algorithm-3 times from a_max, closed-form solve (eq. 6.1-6.2), then a check of |v| and
    |a| on a grid (spacing ≤ check_dt_s, ≥ 64 points per segment) and a uniform time stretch until
    both hold; a stretched trajectory peaks at 99 % of the binding limit on that grid.

    allocation="thesis" is Algorithm 3 exactly, as the thesis flies it (table 6.1): its times are
    not stretched, so |v| and |a| are not enforced (a_max only sets the times; the Algorithm-3
    trajectory of a long leg can exceed a_max and v_max, as the thesis's own can).
    allocation="uniform" keeps Algorithm 3's relative times and only ever slows down: when the
    Algorithm-3 trajectory already peaks below 99 % of both limits it is returned unchanged (the
    thesis trajectory). allocation="per_segment" redistributes time between segments and also speeds
    up, so that the binding limit is reached: shorter flights, hence less hover energy.

    Order 1 (minimum velocity) is piecewise linear: its velocity jumps at every waypoint, so its
    acceleration is unbounded there and a_max cannot be honoured; only v_max is enforced (a_max
    still sets the Algorithm-3 times). The sampled acceleration of an order-1 trajectory is 0.

    yaw_rad (K,), radians, is unwrapped and appended as the last column; it is not limited.
    Raises InvalidInput for bad input, ConstraintViolation if the limits cannot be verified.
    """
    order = validate_order(order)
    positions = validate_waypoints(waypoints)
    if positions.shape[1] > 3:
        raise InvalidInput(
            f"waypoints must have 1..3 position columns, got {positions.shape[1]}; "
            "pass yaw as yaw_rad",
            field="waypoints",
        )
    v_max = _positive(v_max_m_s, "v_max_m_s")
    a_max = _positive(a_max_m_s2, "a_max_m_s2")
    check_dt = _positive(check_dt_s, "check_dt_s")
    if allocation not in ALLOCATIONS:
        raise InvalidInput(f"unknown allocation {allocation!r}; one of {ALLOCATIONS}",
                           field="allocation")
    times = allocate_times_algorithm3(positions, a_max)
    columns = positions
    if yaw_rad is not None:
        columns = np.column_stack((positions, _validated_yaw(yaw_rad, positions.shape[0])))
    limits = _Limits(positions.shape[1], v_max, a_max if order > 1 else None, check_dt)
    trajectory = min_derivative_trajectory(columns, times, order)
    if allocation == "thesis":
        return trajectory
    if allocation == "uniform":
        return _fit_uniformly(trajectory, limits, allow_speedup=False)[0]
    return _refine_per_segment(columns, order, limits, trajectory)


def _validated_yaw(yaw_rad: object, waypoint_count: int) -> np.ndarray:
    try:
        yaw = np.array(yaw_rad, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("yaw is not numeric", field="yaw_rad") from None
    if yaw.shape != (waypoint_count,):
        raise InvalidInput(
            f"yaw_rad must have shape ({waypoint_count},), got {yaw.shape}", field="yaw_rad"
        )
    bad = np.flatnonzero(~np.isfinite(yaw))
    if bad.size:
        raise InvalidInput("yaw is NaN or infinite", field=f"yaw_rad[{bad[0]}]")
    return np.unwrap(yaw)
