"""Final checks every trajectory passes before it is returned (raise ``ConstraintViolation``).

- limits: ‖v‖ ≤ v_max and ‖a‖ ≤ a_max on every sample (with held accelerations the velocity is
  linear between samples, so sample checks are exact for the discrete planners);
- obstacles, by the scenario's ``clearance`` semantics (docs/scenario-schema.md):
  ``"continuous"``: the exact distance of every chord of the dense polyline (``SUBSTEPS`` ≥ 20
  points per δt step) to each obstacle must be ≥ the safety distance minus ``chord_tol_m``, the
  largest distance between the true motion and its dense chords (a_max·h²/8, h the dense step);
  ``"samples"`` (thesis eq. 7.8): every δt sample lies outside the obstacle grown by the safety
  distance (``geometry.grown_obstacle``: boxes face by face);
- separation, continuously: the closest approach of every pair on each dense sub-interval,
  with both vehicles moving linearly on it, in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.errors import ConstraintViolation
from companion.planning.geometry import Obstacle, face_clearance, polyline_min_distance
from companion.planning.result import VehicleTrajectory

REL_TOL = 1e-5  # solver feasibility tolerance, relative to the limit
ABS_TOL_M = 1e-5


def chord_tolerance_m(dense_t_s: np.ndarray, a_max_m_s2: float) -> float:
    """Max gap between a path with |a| ≤ a_max and the chords of its samples (a·h²/8)."""
    h = float(np.max(np.diff(dense_t_s))) if len(dense_t_s) > 1 else 0.0
    return a_max_m_s2 * h * h / 8.0


def check_limits(tr: VehicleTrajectory, v_max_m_s: float, a_max_m_s2: float) -> None:
    v = np.linalg.norm(tr.velocity_m_s, axis=1)
    a = np.linalg.norm(tr.acceleration_m_s2, axis=1)
    if np.any(v > v_max_m_s * (1 + REL_TOL) + 1e-6):
        k = int(np.argmax(v))
        raise ConstraintViolation(f"vehicle {tr.id}: speed {v[k]:.4f} m/s > v_max at "
                                  f"t={tr.t_s[k]:.2f} s", field="limits.v_max_m_s")
    if np.any(a > a_max_m_s2 * (1 + REL_TOL) + 1e-6):
        k = int(np.argmax(a))
        raise ConstraintViolation(f"vehicle {tr.id}: acceleration {a[k]:.4f} m/s² > a_max at "
                                  f"t={tr.t_s[k]:.2f} s", field="limits.a_max_m_s2")


def check_endpoints(tr: VehicleTrajectory, start: np.ndarray, goal: np.ndarray,
                    tol_m: float = 1e-4) -> None:
    if np.linalg.norm(tr.position_m[0] - start) > tol_m or \
            np.linalg.norm(tr.position_m[-1] - goal) > tol_m:
        raise ConstraintViolation(f"vehicle {tr.id}: trajectory misses its start or goal",
                                  field="vehicles")


def check_obstacles(tr: VehicleTrajectory, obstacles: tuple[Obstacle, ...], safety_m: float,
                    a_max_m_s2: float, clearance: str = "continuous") -> tuple[float, float]:
    """Raise ``ConstraintViolation`` naming the obstacle unless ``tr`` keeps ``safety_m`` in
    the ``clearance`` semantics; returns (smallest distance of the continuous path, m;
    smallest ``face_clearance`` of the δt samples, m), inf without obstacles."""
    tol = chord_tolerance_m(tr.dense_t_s, a_max_m_s2) + ABS_TOL_M
    path_min = sample_min = np.inf
    for j, obs in enumerate(obstacles):
        dist, k = polyline_min_distance(obs, tr.dense_position_m)
        at_samples = face_clearance(obs, tr.position_m)
        path_min, sample_min = min(path_min, dist), min(sample_min, float(np.min(at_samples)))
        if clearance == "continuous" and dist < safety_m - tol:
            raise ConstraintViolation(
                f"vehicle {tr.id}: path comes within {dist:.4f} m of obstacle {j} (safety "
                f"{safety_m} m, continuous) near t={tr.dense_t_s[k]:.2f} s",
                field=f"obstacles[{j}]")
        if clearance == "samples" and np.min(at_samples) < safety_m - ABS_TOL_M:
            k = int(np.argmin(at_samples))
            raise ConstraintViolation(
                f"vehicle {tr.id}: sample at t={tr.t_s[k]:.2f} s lies inside obstacle {j} "
                f"grown by {safety_m} m (clearance: samples, eq. 7.8)", field=f"obstacles[{j}]")
    return float(path_min), float(sample_min)


def min_pair_distance(a: VehicleTrajectory, b: VehicleTrajectory) -> float:
    """Closest approach (m) of two trajectories on a common dense time grid, linear in between."""
    if a.dense_t_s.shape != b.dense_t_s.shape or np.any(np.abs(a.dense_t_s - b.dense_t_s) > 1e-9):
        raise ConstraintViolation(f"vehicles {a.id}, {b.id} are not on a common time grid",
                                  field="vehicles")
    d0 = a.dense_position_m[:-1] - b.dense_position_m[:-1]
    d1 = a.dense_position_m[1:] - b.dense_position_m[1:]
    e = d1 - d0
    ee = np.sum(e * e, axis=1)
    tau = np.where(ee > 1e-15, np.clip(-np.sum(d0 * e, axis=1) / np.maximum(ee, 1e-15), 0, 1), 0)
    closest = d0 + tau[:, None] * e
    return float(np.min(np.linalg.norm(closest, axis=1)))


def check_separation(trs: tuple[VehicleTrajectory, ...], separation_m: float,
                     a_max_m_s2: float) -> float:
    """Raise if any pair comes closer than separation (minus chord tolerances); return the min."""
    best = np.inf
    for i in range(len(trs)):
        for j in range(i + 1, len(trs)):
            dist = min_pair_distance(trs[i], trs[j])
            best = min(best, dist)
            tol = 2 * chord_tolerance_m(trs[i].dense_t_s, a_max_m_s2) + ABS_TOL_M
            if dist < separation_m - tol:
                raise ConstraintViolation(f"vehicles {trs[i].id} and {trs[j].id} come within "
                                          f"{dist:.3f} m < separation {separation_m} m",
                                          field="separation_m")
    return float(best)


def check_all(trs: tuple[VehicleTrajectory, ...], specs, limits, obstacles, safety_m: float,
              separation_m: float | None, clearance: str = "continuous") -> float | None:
    """Run every check; returns the min separation (m) when there are several vehicles."""
    return _check(trs, specs, limits, obstacles, safety_m, separation_m, clearance)[0]


@dataclass(frozen=True)
class Checked:
    """What the final check measured (m; None where it does not apply)."""

    min_separation_m: float | None  # closest approach of two vehicles (continuous)
    min_clearance_m: float | None  # closest approach of a continuous path to an obstacle
    min_sample_clearance_m: float | None  # smallest face_clearance of a δt sample
    clearance: str = "continuous"  # the semantics checked

    def result_fields(self) -> dict:
        """The ``PlanResult`` keyword arguments these measurements fill."""
        return {"min_separation_m": self.min_separation_m,
                "min_clearance_m": self.min_clearance_m,
                "min_sample_clearance_m": self.min_sample_clearance_m,
                "clearance": self.clearance}


def _check(trs, specs, limits, obstacles, safety_m, separation_m, clearance):
    path_min = sample_min = np.inf
    for tr, spec in zip(trs, specs, strict=True):
        check_endpoints(tr, spec.start, spec.goal)
        check_limits(tr, limits.v_max_m_s, limits.a_max_m_s2)
        a, b = check_obstacles(tr, obstacles, safety_m, limits.a_max_m_s2, clearance)
        path_min, sample_min = min(path_min, a), min(sample_min, b)
    sep = check_separation(trs, separation_m or 0.0, limits.a_max_m_s2) if len(trs) > 1 \
        else None
    return sep, path_min, sample_min


def check_scenario(trs: tuple[VehicleTrajectory, ...], sc) -> Checked:
    """Every check of ``sc`` (a ``scenario.Scenario``) on ``trs``, its ``clearance`` semantics
    included; raises ``ConstraintViolation`` or returns what was measured."""
    sep, path_min, sample_min = _check(trs, sc.vehicles, sc.limits, sc.obstacles,
                                       sc.safety_distance_m, sc.separation_m, sc.clearance)
    if not sc.obstacles:
        return Checked(sep, None, None, sc.clearance)
    return Checked(sep, path_min, sample_min, sc.clearance)
