"""Planner outputs: per-vehicle sampled trajectories and the plan result (docs/scenario-schema.md).

Frame: the scenario's local frame (x east, y north, z up, metres, seconds from mission start).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

SUBSTEPS = 24  # dense points per δt step of the continuous checks (≥ 20, issue 12)


@dataclass(frozen=True)
class VehicleTrajectory:
    """Samples of one vehicle on the δt grid, plus a dense polyline for the continuous checks.

    ``acceleration_m_s2[k]`` is held from ``t_s[k]`` to ``t_s[k+1]`` when ``held_acceleration``
    (discrete double integrator, eq. 7.5); the last sample carries zero acceleration (at rest).
    """

    id: str
    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    dense_t_s: np.ndarray
    dense_position_m: np.ndarray
    held_acceleration: bool

    @property
    def path_length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.dense_position_m, axis=0), axis=1)))


def held_trajectory(vid: str, dt_s: float, r: np.ndarray, v: np.ndarray,
                    u: np.ndarray) -> VehicleTrajectory:
    """Build a trajectory from the discrete states r, v (K+1, D) and held inputs u (K, D).

    The dense polyline evaluates the exact piecewise-quadratic motion at ``SUBSTEPS`` points per
    step: r(t_k + τ) = r_k + v_k τ + u_k τ²/2.
    """
    k = len(u)
    t = dt_s * np.arange(k + 1)
    tau = dt_s * np.arange(SUBSTEPS) / SUBSTEPS
    dense = (r[:-1, None, :] + v[:-1, None, :] * tau[None, :, None]
             + 0.5 * u[:, None, :] * tau[None, :, None] ** 2).reshape(-1, r.shape[1])
    dense = np.vstack([dense, r[-1:]])
    dense_t = np.append((t[:-1, None] + tau[None, :]).ravel(), t[-1])
    acc = np.vstack([u, np.zeros((1, r.shape[1]))])
    return VehicleTrajectory(vid, t, r, v, acc, dense_t, dense, True)


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one planning call. ``cost`` is Σ‖u_t‖² over the δt steps (eq. 7.6, not ×δt)."""

    status: str
    planner: str
    cost: float
    solve_time_s: float
    vehicles: tuple[VehicleTrajectory, ...]
    gap: float | None = None
    min_separation_m: float | None = None
    min_clearance_m: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    clearance: str = "continuous"  # the scenario's clearance semantics the checks applied
    min_sample_clearance_m: float | None = None  # smallest face clearance of a δt sample
    bound: float | None = None  # proven lower bound on the optimum for ``clearance`` (OPT*)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict following the result schema of docs/scenario-schema.md."""
        return {
            "schema": "ecoswarm.plan-result/1",
            "status": self.status,
            "planner": self.planner,
            "cost": self.cost,
            "gap": self.gap,
            "solve_time_s": self.solve_time_s,
            "min_separation_m": self.min_separation_m,
            "min_clearance_m": self.min_clearance_m,
            "clearance": self.clearance,
            "min_sample_clearance_m": self.min_sample_clearance_m,
            "bound": self.bound,
            "info": self.info,
            "vehicles": [
                {
                    "id": v.id,
                    "path_length_m": v.path_length_m,
                    "held_acceleration": v.held_acceleration,
                    "samples": [
                        {"t_s": float(v.t_s[k]), "position": v.position_m[k].tolist(),
                         "velocity": v.velocity_m_s[k].tolist(),
                         "acceleration": v.acceleration_m_s2[k].tolist()}
                        for k in range(len(v.t_s))
                    ],
                }
                for v in self.vehicles
            ],
        }


def discrete_cost(u_list: list[np.ndarray]) -> float:
    """Thesis cost Σ_i Σ_t ‖u_t‖² over every vehicle and step (eq. 7.6), unscaled by δt."""
    return float(sum(np.sum(u * u) for u in u_list))
