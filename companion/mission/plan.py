"""The one planning entry for an operator mission: ``companion.planner.plan_mission`` (its
dimension, horizon retry, separation and clearance margins), timed, and its figures as
``PlanOut``. The companion's /plans and /missions and the GCS preview call this.

Starts: the companion measures each vehicle's position in the mission frame from its own
links; the GCS knows GPS fixes (``Fix``) and turns them into the same starts with
``starts_from_fixes``. A vehicle on the ground starts at its first waypoint's altitude (it
takes off there first); one in the air where it is.

Beside each planned energy stands the same waypoints' estimate flown as the autopilot's AUTO
(``auto_estimate``: the in-process SITL, ~1 s of CPU per vehicle and minute of flight), for
every planner: it is the comparison. It runs in the caller's thread (the plan's worker
thread), within ``AUTO_BUDGET_S`` of wall time for all vehicles together; ``MissionIn``'s
``auto_estimate`` false skips it. An estimate that cannot be had is None, never an error.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from companion.geo import MissionFrame
from companion.mission.auto_estimate import AutoEstimate, auto_estimate
from companion.mission.collect import battery_wh, plan_collect
from companion.mission.schema import (
    MissionIn,
    PathPoint,
    PhaseOut,
    PlanOut,
    VehiclePlanOut,
    VisitOut,
)
from companion.planner import MissionPlan, MissionSpec, mission_frame, plan_mission

AUTO_BUDGET_S = 12.0  # wall time for all vehicles' AUTO estimates of one plan (preview: 30 s)


@dataclass(frozen=True)
class Fix:
    """A vehicle's position as telemetry reports it."""

    lat_deg: float
    lon_deg: float
    alt_rel_m: float | None = None  # above home
    flying: bool = False


@dataclass(frozen=True)
class TimedPlan:
    plan: MissionPlan
    solve_time_s: float  # wall time of the planning call


def starts_from_fixes(spec: MissionSpec, frame: MissionFrame,
                      fixes: Mapping[int, Fix]) -> dict[int, np.ndarray]:
    out = {}
    for v in spec.vehicles:
        fix = fixes.get(v.sysid)
        if fix is None:
            continue
        x, y = frame.to_local(fix.lat_deg, fix.lon_deg)
        first = v.waypoints[0].alt_m if v.waypoints else spec.altitude_m
        z = fix.alt_rel_m if fix.flying and fix.alt_rel_m is not None else first
        out[v.sysid] = np.array([x, y, z])
    return out


def plan_spec(spec: MissionSpec, frame: MissionFrame | None = None,
              starts: Mapping[int, np.ndarray] | None = None) -> TimedPlan:
    """Blocking (seconds for OPT*): call it in a worker thread. Raises PlanningError."""
    t0 = time.perf_counter()
    if spec.kind == "collect":  # batteries: the mission's, else the airframe's
        plan = plan_collect(spec, frame or mission_frame(spec), dict(starts or {}),
                            {v.sysid: battery_wh() for v in spec.vehicles})
        return TimedPlan(plan, time.perf_counter() - t0)
    plan = plan_mission(spec, frame or mission_frame(spec), dict(starts) if starts else None)
    return TimedPlan(plan, time.perf_counter() - t0)


def auto_figures(spec: MissionSpec, plan: MissionPlan,
                 budget_s: float = AUTO_BUDGET_S) -> dict[int, AutoEstimate | None]:
    """Each vehicle's AUTO estimate from where its plan starts (None: not to be had)."""
    if spec.kind == "collect":  # no waypoint list to fly as AUTO
        return {}
    deadline = time.perf_counter() + budget_s
    return {v.sysid: auto_estimate(spec, v.sysid, plan.frame, v.waypoints_m[0], deadline)
            for v in plan.vehicles}


def vehicle_figures(plan: MissionPlan, with_path: bool = True, spec: MissionSpec | None = None,
                    auto: bool = True) -> list[VehiclePlanOut]:
    """The plan's figures per vehicle; with ``spec`` and ``auto`` also the AUTO estimate."""
    autos = auto_figures(spec, plan) if spec is not None and auto else {}
    out = []
    for v in plan.vehicles:
        a = autos.get(v.sysid)
        out.append(VehiclePlanOut(
            sysid=v.sysid, duration_s=v.reference.duration_s, length_m=v.length_m,
            energy_wh=v.energy_wh, path_energy_wh=v.path_energy_wh,
            phases=[PhaseOut(**p.summary()) for p in v.phases],
            cruise_speed_m_s=v.cruise_speed_m_s, mean_power_w=v.mean_power_w,
            auto_energy_wh=None if a is None else a.energy_wh,
            auto_duration_s=None if a is None else a.duration_s,
            path=[PathPoint(**p) for p in plan.path(v.sysid)] if with_path else [],
            visits=visit_figures(plan, v.sysid)))
    return out


def visit_figures(plan: MissionPlan, sysid: int) -> list[VisitOut]:
    """A collect plan's visits of one vehicle (none for a waypoint plan)."""
    out = []
    for vis in plan.info.get("visits", {}).get(sysid, ()):
        lat, lon = plan.frame.to_geo(vis.pass_east_m, vis.pass_north_m)
        out.append(VisitOut(sensor=vis.sensor, index=vis.sensor_index, lat=lat, lon=lon,
                            dwell_s=vis.dwell_s, expected_kb=vis.expected_kb,
                            arrive_s=vis.arrive_s, leave_s=vis.leave_s))
    return out


def plan_out(spec: MissionSpec, timed: TimedPlan, auto: bool = True) -> PlanOut:
    plan = timed.plan
    return PlanOut(planner=spec.planner, status=str(plan.info.get("status", "optimal")),
                   solve_time_s=timed.solve_time_s, duration_s=plan.duration_s,
                   min_separation_m=plan.min_separation_m,
                   min_clearance_m=plan.min_clearance_m, clearance=spec.clearance,
                   min_sample_clearance_m=plan.min_sample_clearance_m,
                   vehicles=vehicle_figures(plan, spec=spec, auto=auto))


def preview(mission: MissionIn, fixes: Mapping[int, Fix] | None = None) -> PlanOut:
    """Plan ``mission`` from ``fixes`` (else from each first waypoint), nothing stored."""
    spec = mission.to_spec()
    frame = mission_frame(spec)
    return plan_out(spec, plan_spec(spec, frame, starts_from_fixes(spec, frame, fixes or {})),
                    auto=mission.auto_estimate)
