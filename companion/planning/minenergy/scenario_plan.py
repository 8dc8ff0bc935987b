"""Scenario adapter of ``minenergy`` (docs/scenario-schema.md): one plan per vehicle, sampled on
the δt grid, checked like every planner's output. ``cost`` is the energy (Wh) of the planned
flight (aero law on the samples); ``horizon_s`` bounds the duration. Vehicles plan
independently (no separation constraint: a formation is refused unless its plans keep it)."""

from __future__ import annotations

import numpy as np

from companion.planning.checks import check_scenario
from companion.planning.errors import Infeasible
from companion.planning.minenergy.plan import EnergyLimits, plan_min_energy
from companion.planning.minenergy.trajectory import SampledTrajectory
from companion.planning.planner_entry import PlannerEntry
from companion.planning.result import SUBSTEPS, PlanResult, VehicleTrajectory
from companion.planning.scenario import Requirements, Scenario, continuous_equivalent


def _resample(tr: SampledTrajectory, t: np.ndarray, dim: int) -> list[np.ndarray]:
    tc = np.minimum(t, tr.duration_s)
    cols = []
    for arr in (tr.position_m, tr.velocity_m_s, tr.acceleration_m_s2):
        out = np.column_stack([np.interp(tc, tr.t_s, arr[:, i]) for i in range(dim)])
        cols.append(out)
    moving = (t <= tr.duration_s)[:, None]
    return [cols[0], cols[1] * moving, cols[2] * moving]


def sampled_vehicle_trajectory(vid: str, tr: SampledTrajectory, dt_s: float, dim: int,
                               duration_s: float | None = None) -> VehicleTrajectory:
    """``tr`` on the δt grid (the samples of ``clearance: "samples"``) up to ``duration_s``
    (default: its own; at rest at its end after it), densely (``SUBSTEPS`` per δt) for the
    continuous checks."""
    duration = tr.duration_s if duration_s is None else duration_s
    t = np.append(np.arange(0.0, duration - 1e-9, dt_s), duration)
    dense_t = np.append(np.arange(0.0, duration - 1e-9, dt_s / SUBSTEPS), duration)
    pos, vel, acc = _resample(tr, t, dim)
    dense = _resample(tr, dense_t, dim)[0]
    return VehicleTrajectory(vid, t, pos, vel, acc, dense_t, dense, held_acceleration=False)


def plan_minenergy(sc: Scenario) -> PlanResult:
    e = sc.energy
    lim = EnergyLimits(sc.limits.v_max_m_s, sc.limits.a_max_m_s2)
    obstacles, safety_m = continuous_equivalent(sc)
    plans = [plan_min_energy(v.waypoints, lim, corridor_m=e.corridor_m,
                             waypoint_radius_m=e.waypoint_radius_m, wind_enu_m_s=e.wind_m_s,
                             time_budget_s=e.time_budget_s, obstacles=obstacles,
                             safety_distance_m=safety_m,
                             time_limit_s=sc.options.time_limit_s) for v in sc.vehicles]
    duration = max(p.duration_s for p in plans)
    if duration > sc.horizon_s + 1e-9:
        raise Infeasible(f"the minenergy trajectory needs {duration:.2f} s > horizon_s",
                         field="horizon_s")
    trs_t = tuple(sampled_vehicle_trajectory(spec.id, p.trajectory, sc.dt_s, sc.dim, duration)
                  for spec, p in zip(sc.vehicles, plans, strict=True))
    checked = check_scenario(trs_t, sc)
    energy = float(sum(p.energy_wh for p in plans))
    info = {"duration_s": duration, "cost_note": "energy (Wh) of the planned flights",
            "vehicles": [{"energy_wh": p.energy_wh, "mean_power_w": p.mean_power_w,
                          "duration_s": p.duration_s, "cruise_speed_m_s": p.cruise_speed_m_s,
                          "max_corridor_deviation_m": p.max_corridor_deviation_m,
                          "max_waypoint_miss_m": p.max_waypoint_miss_m,
                          "minimum_time_s": p.minimum_time_s, "time_stretch": p.time_stretch,
                          "solver_status": p.solver_status, "iterations": p.iterations,
                          "stations": p.stations} for p in plans]}
    return PlanResult("optimal" if all(p.solver_status == "Solve_Succeeded" for p in plans)
                      else "feasible", sc.planner, energy, sum(p.solve_time_s for p in plans),
                      trs_t, gap=None, **checked.result_fields(),
                      info=info)


PLANNER_ENTRIES = (PlannerEntry("minenergy", "energy", Requirements(), plan_minenergy),)
