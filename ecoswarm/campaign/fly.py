"""The ``fly`` and ``fly-mavlink`` task runners: plan a campaign task's mission, fly it, one row.

``fly_task`` plans with ``companion.planner.plan_mission`` (planner ``auto``: no plan, the
waypoints flown as ArduCopter AUTO) and flies every vehicle in the in-process SITL in lockstep
(``ecoswarm.campaign.lockstep``): no sockets, no wall clock, seeded sensors, so the row is the
same for the same task except ``WALL_COLUMNS``. ``fly_mavlink_task`` flies one vehicle through
the full stack on loopback with the energy bench's machinery (``ecoswarm.energy_bench.fly``:
an in-process SITL behind its TCP MAVLink server, a real ``ecoswarm companion`` process, or a
pymavlink AUTO upload). Flown energy and duration run from arming to disarming in both kinds
(AUTO's estimate's span; the energy bench's own figure ends at touchdown). Neither raises: a
planning error, a refused command or a simulated-time cap is a row with status ``failed`` /
``timeout`` and the cause in ``failure``. The task's planner is the one flown (the mission's
``planner`` field is replaced by it).

Task options read here (besides the scenario and the planner's own): ``turbulence_m_s`` (the
SITL's SIM_WIND_TURB, seeded by the task's seed; default 0, off), ``sensor_noise`` (default
True: the SITL's seeded sensor noise; False: ideal sensors), and for ``fly-mavlink``
``speedup`` (simulated over wall time, default 10).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from companion.planner import (
    ENERGY_PLANNERS,
    MissionPlan,
    MissionSpec,
    local_waypoints,
    mission_frame,
    plan_mission,
    planning_obstacles,
)
from companion.planning.errors import PlanningError
from companion.planning.geometry import point_distances
from ecoswarm.campaign.lockstep import (
    FleetFlight,
    FlightError,
    FlightTimeout,
    fly_auto_mission,
    fly_plan,
)
from ecoswarm.campaign.task import Task, empty_row, worker_name

AUTO = "auto"  # the planner name of ArduCopter-style AUTO (no companion plan)
FLY_OPTIONS = ("turbulence_m_s", "sensor_noise", "speedup")  # read here, not by the planner


def _empty_row(task: Task) -> dict[str, Any]:
    return empty_row(task, worker_name())


def _fail(row: dict[str, Any], exc: BaseException,
          expected: tuple[type[BaseException], ...]) -> None:
    """The row of a task that raised ``exc``; one not of the ``expected`` kinds is named an
    internal error (a task is a row, whatever went wrong)."""
    row["status"] = "timeout" if isinstance(exc, FlightTimeout) else "failed"
    if isinstance(exc, PlanningError):
        where = f" ({exc.field})" if exc.field else ""
        row["failure"] = f"planning{where}: {type(exc).__name__}: {exc.message}"
    else:
        row["failure"] = f"{type(exc).__name__}: {exc}"[:600]
    if not isinstance(exc, expected):
        row["failure"] = "internal error: " + row["failure"]


def _option(task: Task, name: str, default: Any) -> Any:
    return task.options.get(name, default)


def _mission_row(row: dict[str, Any], spec: MissionSpec) -> None:
    row["n_vehicles"] = len(spec.vehicles)
    row["n_obstacles"] = len(spec.obstacles)


def _plan_figures(row: dict[str, Any], plan: MissionPlan, planner: str) -> None:
    energy = float(sum(vp.energy_wh for vp in plan.vehicles))
    # the plan kind's rule (runners.plan_figures): minenergy's objective is its energy
    cost = plan.info.get("cost")
    row["cost"] = energy if cost is None and planner in ENERGY_PLANNERS else cost
    row["planned_energy_wh"] = energy
    # the whole flight the energy covers: take-off, trajectory, settle, finish
    row["planned_duration_s"] = float(max(
        vp.reference.duration_s + sum(ph.duration_s for ph in vp.phases)
        for vp in plan.vehicles))
    row["path_length_m"] = float(sum(vp.length_m for vp in plan.vehicles))


def _auto_length_m(spec: MissionSpec) -> float:
    """The waypoint polyline AUTO flies, climb and descent excluded, summed over vehicles."""
    pts = local_waypoints(spec, mission_frame(spec))
    return float(sum(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)) for p in pts.values()))


def flight_figures(spec: MissionSpec, flight: FleetFlight) -> dict[str, float | None]:
    """Flown energy, duration, tracking, clearance and separation of a lockstep flight."""
    vs = flight.vehicles
    errors = np.concatenate([v.tracking_error_m for v in vs])
    out: dict[str, float | None] = {
        "flown_energy_wh": float(sum(v.energy_wh for v in vs)),
        "flown_duration_s": float(max(v.duration_s for v in vs)),
        "tracking_rms_m": float(np.sqrt(np.mean(errors ** 2))) if errors.size else None,
        "tracking_max_m": float(np.max(errors)) if errors.size else None,
        "min_clearance_m": None, "min_separation_m": None, "sim_time_s": flight.sim_time_s}
    if spec.obstacles:
        shapes = planning_obstacles(spec.obstacles, mission_frame(spec), 2)
        out["min_clearance_m"] = float(min(
            np.min(point_distances(o, v.true_enu_m[v.airborne, :2]))
            for o in shapes for v in vs if v.airborne.any()))
    if len(vs) > 1:  # lockstep: every vehicle sampled at the same times
        seps = [np.linalg.norm(a.true_enu_m - b.true_enu_m, axis=1)[a.airborne & b.airborne]
                for i, a in enumerate(vs) for b in vs[i + 1:]]
        seps = [s for s in seps if s.size]
        out["min_separation_m"] = float(min(np.min(s) for s in seps)) if seps else None
    return out


def fly_task(task: Task, spec: MissionSpec) -> dict[str, Any]:
    """Plan ``spec`` with ``task.planner`` and fly it in lockstep; one RESULT_COLUMNS row."""
    t_wall = time.perf_counter()
    row = _empty_row(task)
    try:
        _mission_row(row, spec)
        seed = int(task.seed)
        noise = bool(_option(task, "sensor_noise", True))
        turb = float(_option(task, "turbulence_m_s", 0.0))
        if task.planner == AUTO:
            row["path_length_m"] = _auto_length_m(spec)
            flight = fly_auto_mission(spec, seed, noise, turb)
        else:
            spec = replace(spec, planner=task.planner)
            t0 = time.perf_counter()
            plan = plan_mission(spec)
            row["solve_time_s"] = time.perf_counter() - t0
            _plan_figures(row, plan, spec.planner)
            flight = fly_plan(spec, plan, seed, noise, turb)
        row.update(flight_figures(spec, flight))
    except Exception as exc:  # noqa: BLE001 - a task is a row, whatever went wrong
        _fail(row, exc, (PlanningError, FlightError, ValueError, ArithmeticError))
    row["wall_time_s"] = time.perf_counter() - t_wall
    return row


# -- fly-mavlink ---------------------------------------------------------------------------------
def bench_mission(spec: MissionSpec):
    """The energy bench's ``Mission`` of a one-vehicle MissionSpec: local metres from its first
    waypoint, which is where the bench's SITL vehicle stands (THESIS_HOME)."""
    from ecoswarm.energy_bench.missions import Mission

    if len(spec.vehicles) != 1:
        raise ValueError(f"fly-mavlink flies one vehicle, the mission has {len(spec.vehicles)}")
    if spec.obstacles:
        raise ValueError("fly-mavlink flies the energy bench's missions, which have no "
                         f"obstacles; the mission has {len(spec.obstacles)}")
    if spec.finish != "land":
        raise ValueError(f"fly-mavlink flies finish 'land' (the energy bench's), not "
                         f"{spec.finish!r}")
    pts = local_waypoints(spec, mission_frame(spec))[spec.vehicles[0].sysid]
    return Mission(spec.name, spec.name, tuple((float(x), float(y), float(z))
                                               for x, y, z in pts))


def _arm_to_disarm(samples: list) -> tuple[float, float]:
    """Energy (Wh) and duration (s) from the arming tick to the disarm after the flight, the
    span of ``fly`` and of AUTO's estimate (the energy bench's own ends at touchdown)."""
    arm = next(i for i, s in enumerate(samples) if s.armed)
    air = [i for i in range(arm, len(samples)) if not samples[i].contact]
    last = air[-1] if air else arm
    end = next((i for i in range(last, len(samples)) if not samples[i].armed),
               len(samples) - 1)
    before = samples[arm - 1] if arm > 0 else samples[arm]
    return samples[end].energy_wh - before.energy_wh, samples[end].t_s - before.t_s


def fly_mavlink_task(task: Task, spec: MissionSpec) -> dict[str, Any]:
    """One vehicle through the full stack on loopback (energy bench); one RESULT_COLUMNS row."""
    from ecoswarm.energy_bench import fly as bench_fly
    from ecoswarm.energy_bench.metrics import MetricsError, flight_metrics
    from ecoswarm.energy_bench.run import BASE_PARAMS, Wind, time_limit_s
    from ecoswarm.energy_bench.sitl import InProcessSitl

    t_wall = time.perf_counter()
    row = _empty_row(task)
    try:
        _mission_row(row, spec)
        mission = bench_mission(spec)
        speedup = float(_option(task, "speedup", 10.0))
        wind = Wind(spec.wind_speed_m_s, spec.wind_from_deg % 360.0,
                    float(_option(task, "turbulence_m_s", 0.0)))
        params: dict[str, float] = {**BASE_PARAMS, **wind.params()}
        if task.planner == AUTO:
            params.update(WPNAV_SPEED=spec.v_max_m_s, WPNAV_ACCEL=spec.a_max_m_s2, WP_STOP=0)
            row["path_length_m"] = _auto_length_m(spec)
        limit = time_limit_s(mission, task.planner)
        with InProcessSitl(speedup, params, seed=int(task.seed),
                           noise=bool(_option(task, "sensor_noise", True))) as sitl:
            if task.planner == AUTO:
                out = bench_fly.fly_auto(sitl, mission, limit)
            else:
                out = bench_fly.fly_companion(sitl, mission, task.planner, spec.v_max_m_s,
                                              spec.a_max_m_s2, speedup, limit,
                                              (spec.wind_speed_m_s, spec.wind_from_deg))
            samples = list(sitl.recorder.samples)
            home_down = sitl.vehicle.home_ned()[2]
            row["sim_time_s"] = sitl.time_s
        row.update(status=out.status if out.status in ("ok", "timeout") else "failed",
                   failure=out.reason, solve_time_s=out.solve_time_s,
                   planned_energy_wh=out.planned_wh)
        m = flight_metrics(samples, mission, home_down)
        energy_wh, duration_s = _arm_to_disarm(samples)
        row.update(flown_energy_wh=energy_wh, flown_duration_s=duration_s,
                   tracking_rms_m=m.track_rms_m, tracking_max_m=None)
        if out.companion.get("tracking_max_m") is not None:
            row["tracking_max_m"] = float(out.companion["tracking_max_m"])
    except Exception as exc:  # noqa: BLE001 - a task is a row, whatever went wrong
        _fail(row, exc, (bench_fly.FlightError, MetricsError, ValueError, TimeoutError,
                         OSError))
    row["wall_time_s"] = time.perf_counter() - t_wall
    return row


def run_task(task: Task, spec: MissionSpec) -> Mapping[str, Any]:
    """The runner of ``task.kind`` for the fly kinds."""
    if task.kind == "fly":
        return fly_task(task, spec)
    if task.kind == "fly-mavlink":
        return fly_mavlink_task(task, spec)
    raise ValueError(f"kind {task.kind!r} is not a fly kind")


__all__ = ["AUTO", "FLY_OPTIONS", "bench_mission", "flight_figures", "fly_mavlink_task",
           "fly_task", "run_task"]
