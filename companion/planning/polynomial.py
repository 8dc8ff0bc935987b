"""Minimum-derivative trajectories through waypoints in closed form (thesis eq. 6.1-6.2).

Minimising ∫ (x^(n))² dt through K waypoints gives, per axis and per segment, a polynomial of
degree 2n-1 that is C^(2n-2) at interior waypoints (Euler-Lagrange). We write each segment in
Hermite form: positions (known) and derivatives 1..n-1 at both ends (unknown at interior knots,
zero at the ends: rest-to-rest). The cost is then a quadratic in the unknown derivatives whose
Hessian is symmetric positive definite and block-tridiagonal (blocks of n-1), i.e. banded with
bandwidth 2n-3, and is solved by one banded Cholesky factorisation for all axes at once. Its
stationarity equations are exactly the continuity of derivatives n..2n-2 at interior knots.

Frames and units: waypoints are in a local frame (metres; a yaw column in radians); times in s.
Time allocation and limit enforcement are in ``companion.planning.timing``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import factorial

import numpy as np
from scipy.linalg import solveh_banded

from companion.planning.errors import InvalidInput

PLANNER_ORDERS: dict[str, int] = {"minvel": 1, "minacc": 2, "minjerk": 3, "minsnap": 4}
MAX_SAMPLED_DERIVATIVE = 4


def _falling_factorial(p: int, k: int) -> int:
    """p (p-1) ... (p-k+1): the factor d^k/dτ^k brings down on τ^p (0 if k > p)."""
    return factorial(p) // factorial(p - k) if k <= p else 0


@lru_cache(maxsize=8)
def _power_gram(order: int) -> np.ndarray:
    """Gram matrix of the n-th τ-derivative of τ^0..τ^(2n-1): ∫₀¹ (x^(n))² dτ = cᵀ G c."""
    size = 2 * order
    gram = np.zeros((size, size))
    for p in range(order, size):
        for q in range(order, size):
            falling = _falling_factorial(p, order) * _falling_factorial(q, order)
            gram[p, q] = falling / (p + q - 2 * order + 1)
    return gram


@lru_cache(maxsize=8)
def _hermite_matrices(order: int) -> tuple[np.ndarray, np.ndarray]:
    """(M⁻¹, G) for degree 2n-1 on τ ∈ [0, 1].

    M maps power-basis coefficients to the boundary vector β = [x, x', ..., x^(n-1) at τ=0, the
    same at τ=1] (τ-derivatives). G is the Gram matrix of the n-th τ-derivative in that boundary
    basis: ∫₀¹ (x^(n))² dτ = βᵀ G β.
    """
    size = 2 * order
    boundary = np.zeros((size, size))
    for k in range(order):
        boundary[k, k] = factorial(k)
        boundary[order + k] = [_falling_factorial(p, k) for p in range(size)]
    boundary_inv = np.linalg.inv(boundary)
    gram = boundary_inv.T @ _power_gram(order) @ boundary_inv
    return boundary_inv, 0.5 * (gram + gram.T)


@lru_cache(maxsize=32)
def _derivative_factors(coefficient_count: int, derivative: int) -> np.ndarray:
    """Factors that turn coefficients of τ^p into those of τ^(p-k) for the k-th τ-derivative."""
    return np.array(
        [_falling_factorial(p, derivative) for p in range(derivative, coefficient_count)], float
    )


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """Piecewise polynomial trajectory in a local frame (metres, radians for a yaw column).

    ``coefficients[i, p, d]`` multiplies τ^p on segment i for column d, where
    τ = (t - knot_times_s[i]) / T_i ∈ [0, 1] is the normalised local time and T_i the segment
    duration. Shape (S, 2n, D). Normalised coefficients make ``scaled`` exact and cheap; use
    ``power_basis_coefficients`` for coefficients of (t - t_i)^p in seconds.
    """

    knot_times_s: np.ndarray  # (S+1,), strictly increasing, starts at 0, seconds
    coefficients: np.ndarray  # (S, 2n, D), normalised-time power basis (see class docstring)
    order: int  # n: minimised derivative (1..4); polynomial degree 2n-1

    def __post_init__(self) -> None:
        validate_order(self.order)
        knots = np.array(self.knot_times_s, dtype=float)
        coefficients = np.array(self.coefficients, dtype=float)
        if knots.ndim != 1 or knots.size < 2 or knots[0] != 0.0:
            raise InvalidInput("knot times must be a 1-D array starting at 0", field="knot_times_s")
        if not np.all(np.isfinite(knots)) or np.any(np.diff(knots) <= 0.0):
            raise InvalidInput(
                "knot times must be finite, strictly increasing", field="knot_times_s"
            )
        expected = (knots.size - 1, 2 * self.order)
        if coefficients.ndim != 3 or coefficients.shape[:2] != expected:
            raise InvalidInput(
                f"coefficients must have shape {expected} + (D,)", field="coefficients"
            )
        knots.setflags(write=False)
        coefficients.setflags(write=False)
        object.__setattr__(self, "knot_times_s", knots)
        object.__setattr__(self, "coefficients", coefficients)

    @property
    def duration_s(self) -> float:
        """Total duration in seconds."""
        return float(self.knot_times_s[-1])

    @property
    def dimension(self) -> int:
        """Number of columns D (e.g. 3 for x, y, z; 4 with yaw)."""
        return int(self.coefficients.shape[2])

    @property
    def segment_times_s(self) -> np.ndarray:
        """Segment durations T_i in seconds, shape (S,)."""
        return np.diff(self.knot_times_s)

    def power_basis_coefficients(self) -> np.ndarray:
        """Coefficients of (t - t_i)^p in SI units, shape (S, 2n, D) (p ascending)."""
        powers = np.arange(2 * self.order)
        return self.coefficients / self.segment_times_s[:, None, None] ** powers[None, :, None]

    def locate(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment index, τ, outside-mask) for times clamped to [0, duration]."""
        times = np.atleast_1d(np.asarray(t_s, dtype=float)).ravel()
        if not np.all(np.isfinite(times)):
            raise InvalidInput("sample times must be finite", field="t_s")
        outside = (times < 0.0) | (times > self.duration_s)
        clamped = np.clip(times, 0.0, self.duration_s)
        last = self.knot_times_s.size - 2
        segment = np.clip(np.searchsorted(self.knot_times_s, clamped, side="right") - 1, 0, last)
        tau = (clamped - self.knot_times_s[segment]) / self.segment_times_s[segment]
        return segment, tau, outside

    def derivative_coefficients(self, derivative: int) -> np.ndarray:
        """Normalised-time coefficients of d^k x/dτ^k, shape (S, max(2n-k, 1), D).

        Divide by T_i^k for the time derivative in SI units.
        """
        count = self.coefficients.shape[1]
        if derivative >= count:
            return np.zeros((self.coefficients.shape[0], 1, self.dimension))
        factors = _derivative_factors(count, derivative)
        return self.coefficients[:, derivative:, :] * factors[None, :, None]

    def evaluate_local(self, segment: np.ndarray, tau: np.ndarray, derivative: int) -> np.ndarray:
        """d^k x/dt^k at normalised times τ of the given segments, shape (N, D). Horner form."""
        picked = self.derivative_coefficients(derivative)[segment]  # (N, 2n - k, D)
        value = picked[:, -1, :].copy()
        for p in range(picked.shape[1] - 2, -1, -1):
            value *= tau[:, None]
            value += picked[:, p, :]
        if derivative:
            value *= (1.0 / self.segment_times_s[segment] ** derivative)[:, None]
        return value

    def sample(self, t_s: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """k-th time derivative (SI units) at times t_s, shape (len(t), D); a scalar gives (1, D).

        Times are clamped to [0, duration]: before the start and after the end the vehicle is at
        rest at the first / last waypoint, so derivatives ≥ 1 are zero there. At an interior knot
        the value of the following segment is returned.
        """
        valid = isinstance(derivative, int | np.integer) and not isinstance(derivative, bool)
        if not valid or not 0 <= derivative <= MAX_SAMPLED_DERIVATIVE:
            raise InvalidInput(
                f"derivative must be 0..{MAX_SAMPLED_DERIVATIVE}", field="derivative"
            )
        segment, tau, outside = self.locate(t_s)
        value = self.evaluate_local(segment, tau, derivative)
        if derivative:
            value[outside] = 0.0
        return value

    def sample_all(
        self, t_s: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration and jerk at t_s, each (len(t), D), as ``sample``."""
        segment, tau, outside = self.locate(t_s)
        values = [self.evaluate_local(segment, tau, k) for k in range(4)]
        for value in values[1:]:
            value[outside] = 0.0
        return values[0], values[1], values[2], values[3]

    def scaled(self, factor: float) -> PiecewisePolynomial:
        """The same path with time stretched by ``factor`` (>1 slower): v/k, a/k², jerk/k³."""
        if not np.isfinite(factor) or factor <= 0.0:
            raise InvalidInput("time scale factor must be finite and > 0", field="factor")
        return PiecewisePolynomial(self.knot_times_s * factor, self.coefficients, self.order)

    def cost(self) -> np.ndarray:
        """∫₀ᵀ (x^(n))² dt per column (eq. 6.1/6.2 objective), shape (D,), SI units."""
        gram = _power_gram(self.order)
        per_segment = np.einsum("spd,pq,sqd->sd", self.coefficients, gram, self.coefficients)
        return (per_segment * self.segment_times_s[:, None] ** (1 - 2 * self.order)).sum(axis=0)


def validate_order(order: object) -> int:
    """The minimised derivative n as an int in 1..4, or InvalidInput(field="order")."""
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not 1 <= order <= 4:
        raise InvalidInput(f"order must be an integer 1..4, got {order!r}", field="order")
    return int(order)


def validate_waypoints(waypoints: object) -> np.ndarray:
    """Waypoints as a finite float array (K ≥ 2, D ≥ 1), or InvalidInput naming the row."""
    try:
        points = np.array(waypoints, dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidInput(f"waypoints are not numeric: {error}", field="waypoints") from None
    if points.ndim != 2 or points.shape[1] < 1:
        raise InvalidInput(
            f"waypoints must have shape (K, D), got {points.shape}", field="waypoints"
        )
    if points.shape[0] < 2:
        raise InvalidInput("at least 2 waypoints are needed", field="waypoints")
    bad_rows = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
    if bad_rows.size:
        raise InvalidInput("waypoint is NaN or infinite", field=f"waypoints[{bad_rows[0]}]")
    return points


def _validate_segment_times(segment_times_s: object, segment_count: int) -> np.ndarray:
    try:
        times = np.array(segment_times_s, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("segment times are not numeric", field="segment_times_s") from None
    if times.shape != (segment_count,):
        raise InvalidInput(
            f"segment times must have shape ({segment_count},), got {times.shape}",
            field="segment_times_s",
        )
    bad = np.flatnonzero(~np.isfinite(times) | (times <= 0.0))
    if bad.size:
        raise InvalidInput("segment time must be finite, > 0", field=f"segment_times_s[{bad[0]}]")
    return times


def min_derivative_trajectory(
    waypoints: np.ndarray, segment_times_s: np.ndarray, order: int
) -> PiecewisePolynomial:
    """Minimise Σ_d ∫ (x_d^(n))² dt through waypoints (K, D) in given segment times (eq. 6.1-6.2).

    Rest-to-rest (derivatives 1..n-1 zero at both ends), interior waypoints hit exactly,
    C^(2n-2) at interior knots. Columns are independent (x, y, z[, yaw] in metres / radians).
    Consecutive identical waypoints (all columns equal) are refused: they are almost always a
    data-entry error. Cost: O(S·n³) vectorised assembly plus one banded Cholesky solve.
    """
    order = validate_order(order)
    points = validate_waypoints(waypoints)
    segment_count = points.shape[0] - 1
    times = _validate_segment_times(segment_times_s, segment_count)
    duplicates = np.flatnonzero(np.all(points[1:] == points[:-1], axis=1))
    if duplicates.size:
        raise InvalidInput(
            "waypoint repeats the previous one", field=f"waypoints[{duplicates[0] + 1}]"
        )
    boundary_inv, _ = _hermite_matrices(order)
    free = order - 1  # unknown derivatives per interior knot
    beta = np.zeros((segment_count, 2 * order, points.shape[1]))  # τ-derivatives at both ends
    beta[:, 0] = points[:-1]
    beta[:, order] = points[1:]
    if free and segment_count > 1:
        derivatives = _solve_interior_derivatives(points, times, order)  # (S-1, n-1, D)
        powers = times[:, None] ** np.arange(1, order)[None, :]  # T^k: d/dt -> d/dτ
        beta[1:, 1:order] = derivatives * powers[1:, :, None]
        beta[:-1, order + 1 :] = derivatives * powers[:-1, :, None]
    coefficients = np.einsum("pa,sad->spd", boundary_inv, beta)
    knots = np.concatenate(([0.0], np.cumsum(times)))
    return PiecewisePolynomial(knots, coefficients, order)


def _solve_interior_derivatives(points: np.ndarray, times: np.ndarray, order: int) -> np.ndarray:
    """Derivatives 1..n-1 (SI) at interior knots minimising the cost, shape (S-1, n-1, D).

    Segment i costs uᵢᵀ Hᵢ uᵢ with uᵢ the physical boundary vector and
    Hᵢ[a, b] = G[a, b] · Tᵢ^(k_a + k_b + 1 - 2n) (k = derivative order of the entry). The sum over
    segments is block-tridiagonal in the interior unknowns; it is Jacobi-scaled (unknowns of very
    different units and segment lengths) and solved by banded Cholesky.
    """
    _, gram = _hermite_matrices(order)
    size, free = 2 * order, order - 1
    derivative_order = np.arange(size) % order
    exponent = 2 * order - 1 - (derivative_order[:, None] + derivative_order[None, :])  # of 1/T
    inverse_powers = (1.0 / times)[:, None] ** np.arange(2 * order)[None, :]  # (S, 2n)
    hessian = gram[None] * inverse_powers[:, exponent]  # (S, 2n, 2n)
    start = slice(1, order)
    end = slice(order + 1, size)
    diagonal = hessian[:-1, end, end] + hessian[1:, start, start]  # (S-1, m, m)
    coupling = hessian[1:-1, start, end]  # rows knot j, cols knot j+1, (S-2, m, m)
    ends = np.stack((points[:-1], points[1:]), axis=1)  # (S, 2, D)
    known_start = np.einsum("sak,skd->sad", hessian[:, start][:, :, [0, order]], ends)
    known_end = np.einsum("sak,skd->sad", hessian[:, end][:, :, [0, order]], ends)
    rhs = -(known_end[:-1] + known_start[1:]).reshape(-1, points.shape[1])

    unknowns = free * (points.shape[0] - 2)
    upper = 2 * free - 1
    band = np.zeros((upper + 1, unknowns))
    for a in range(free):
        for b in range(a, free):
            band[upper + a - b, b::free] = diagonal[:, a, b]
        for b in range(free):
            band[upper - (free + b - a), free + b :: free] = coupling[:, a, b]
    scale = 1.0 / np.sqrt(band[upper])
    for offset in range(1, upper + 1):
        band[upper - offset, offset:] *= scale[:-offset] * scale[offset:]
    band[upper] = 1.0
    scaled_rhs = rhs * scale[:, None]
    # LAPACK ptsv (scipy's path for bandwidth 1) rejects a 1×1 system; its diagonal is 1 here.
    single = unknowns == 1
    solution = scaled_rhs if single else solveh_banded(band, scaled_rhs, check_finite=False)
    return (solution * scale[:, None]).reshape(-1, free, points.shape[1])

