"""Minimum-derivative trajectories kept inside a corridor around the operator's polyline.

Through sparse waypoints one polynomial per leg swings far outside the polyline (GUIDE.md §3:
40 m square, min snap ~20 m out). ``plan_in_corridor`` keeps the thesis's objective and adds
knots: it plans through the waypoints, measures every sample's distance to its own leg (the
straight segment between the two waypoints it flies between), and where a piece of the
trajectory leaves the corridor it inserts a knot on the polyline half way (by arc length)
between that piece's knots, then plans again — the knot-insertion of Richter, Bry and Roy
(2016) with the corridor instead of obstacles as the trigger. Knots lie on the polyline, so the
corridor always holds in the limit; near a corner the trajectory turns in a tighter space and
the time rescaling of ``timing.plan_min_derivative`` slows it down, which is the honest cost of
the corridor.

``energy_time_scale`` chooses a uniform time stretch k >= 1 of a limit-tight trajectory that
minimises the forward-flight energy estimate (a stretched trajectory keeps its path, v scales
1/k): energy-optimal time allocation for a fixed path shape.

Frames and units: local ENU metres, seconds, as ``companion.planning.timing``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from companion.planning.errors import Infeasible, InvalidInput
from companion.planning.polynomial import PiecewisePolynomial
from companion.planning.timing import Allocation, plan_min_derivative

MAX_KNOT_ROUNDS = 10  # each round at most doubles the knots of the pieces that stray
CHECK_POINTS_PER_PIECE = 48
MAX_TIME_SCALE = 4.0  # slowest stretch considered by the energy allocation


@dataclass(frozen=True)
class CorridorPlan:
    """A trajectory and where its knots are: ``knots_m`` (N, D) on the polyline, ``leg_of_knot``
    the polyline leg each knot-to-knot piece lies on, ``max_deviation_m`` from its legs."""

    trajectory: PiecewisePolynomial
    knots_m: np.ndarray
    leg_of_piece: np.ndarray
    max_deviation_m: float
    knot_rounds: int


def distance_to_segment_m(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) of points (N, D) to the segment a-b (D,)."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _piece_deviation(traj: PiecewisePolynomial, waypoints: np.ndarray,
                     leg_of_piece: np.ndarray) -> np.ndarray:
    """Largest distance (m) of each knot-to-knot piece from the polyline leg it belongs to."""
    dims = waypoints.shape[1]
    tau = np.linspace(0.0, 1.0, CHECK_POINTS_PER_PIECE + 1)
    out = np.empty(leg_of_piece.size)
    knots = traj.knot_times_s
    for j, leg in enumerate(leg_of_piece):
        t = knots[j] + tau * (knots[j + 1] - knots[j])
        pts = traj.sample(t)[:, :dims]
        out[j] = distance_to_segment_m(pts, waypoints[leg], waypoints[leg + 1]).max()
    return out


Retime = Callable[[PiecewisePolynomial, np.ndarray], PiecewisePolynomial]


def plan_in_corridor(waypoints: np.ndarray, order: int, v_max_m_s: float, a_max_m_s2: float,
                     corridor_m: float, allocation: Allocation = "per_segment",
                     retime: Retime | None = None) -> CorridorPlan:
    """Minimum-derivative trajectory through ``waypoints`` (K, 1..3) that stays within
    ``corridor_m`` of each leg (module docstring). ``retime(trajectory, knots)``, if given,
    re-times each round's trajectory through the same knots before the corridor is checked
    (minenergy lengthens the pieces that climb or descend too fast), so knots go where the
    re-timed trajectory strays. Raises InvalidInput / Infeasible."""
    corridor = float(corridor_m)
    if not np.isfinite(corridor) or corridor <= 0.0:
        raise InvalidInput(f"corridor_m must be finite and > 0, got {corridor_m!r}",
                           field="corridor_m")
    wps = np.asarray(waypoints, dtype=float)
    knots = wps.copy()
    # arc-length position of every knot on the polyline, and the leg its following piece is on
    leg_length = np.linalg.norm(np.diff(wps, axis=0), axis=1)
    leg_start = np.concatenate(([0.0], np.cumsum(leg_length)))
    arc = leg_start.copy()
    for rounds in range(MAX_KNOT_ROUNDS + 1):
        traj = plan_min_derivative(knots, order, v_max_m_s, a_max_m_s2, allocation=allocation)
        if retime is not None:
            traj = retime(traj, knots)
        leg_of_piece = np.clip(np.searchsorted(leg_start, arc[:-1], side="right") - 1, 0,
                               leg_length.size - 1)
        deviation = _piece_deviation(traj, wps, leg_of_piece)
        stray = np.flatnonzero(deviation > corridor)
        if stray.size == 0:
            return CorridorPlan(traj, knots, leg_of_piece, float(deviation.max()), rounds)
        if rounds == MAX_KNOT_ROUNDS:
            break
        new_arc = 0.5 * (arc[stray] + arc[stray + 1])
        arc = np.sort(np.concatenate((arc, new_arc)))
        knots = _points_at_arc(wps, leg_start, arc)
    raise Infeasible(
        f"the trajectory still leaves the {corridor:g} m corridor by "
        f"{float(deviation.max()) - corridor:.2f} m after {MAX_KNOT_ROUNDS} rounds of knots; "
        "widen corridor_m or use the minenergy planner", field="corridor_m")


def _points_at_arc(wps: np.ndarray, leg_start: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """Points (N, D) on the polyline at arc lengths ``arc`` (m); waypoints stay exact."""
    leg = np.clip(np.searchsorted(leg_start, arc, side="right") - 1, 0, len(wps) - 2)
    length = leg_start[leg + 1] - leg_start[leg]
    f = np.clip((arc - leg_start[leg]) / np.maximum(length, 1e-12), 0.0, 1.0)
    return wps[leg] + f[:, None] * (wps[leg + 1] - wps[leg])


def energy_time_scale(trajectory: PiecewisePolynomial, energy_wh) -> tuple[float, float]:
    """Uniform time stretch k in [1, MAX_TIME_SCALE] minimising ``energy_wh(traj)`` (a callable
    giving Wh for a trajectory), by bounded Brent search; returns (k, energy at k, Wh)."""
    result = minimize_scalar(lambda k: energy_wh(trajectory.scaled(k)), bounds=(1.0,
                             MAX_TIME_SCALE), method="bounded", options={"xatol": 1e-2})
    k = float(result.x)
    at_one = energy_wh(trajectory)
    if at_one <= float(result.fun):
        return 1.0, at_one
    return k, float(result.fun)
