"""Run one campaign task: ``run_task(task) -> row`` (exactly ``RESULT_COLUMNS``, never raises).

- ``plan``: generate the scenario (``scenarios.generate``), ``companion.planner.plan_mission``;
  cost (the planner's objective: Σ‖u‖² for OPT*/IRRTOPT*, the planned energy for minenergy,
  None for the polynomials, whose objective the mission planner does not report), planned
  energy and duration, solve time, min clearance and separation of the plan, path length.
- ``fly`` / ``fly-mavlink``: ``ecoswarm.campaign.fly.fly_task`` / ``fly_mavlink_task``
  (``(task, spec: MissionSpec) -> dict`` of row figures), imported when first needed.

Determinism: numpy's global RNG is seeded with the task's seed and OMPL is reseeded per plan in
iteration mode (the spec's ``irrt_samples`` -> ``Options.irrt_iterations``; campaigns default
to ``DEFAULT_IRRT_SAMPLES`` when a task sets neither ``irrt_samples`` nor ``irrt_time_s``),
so a ``plan`` task gives the same row in any process, except ``WALL_COLUMNS`` and tasks whose
solver hits ``time_limit_s`` (SCIP, Clarabel stop on the wall clock). A failure is a row:
status ``failed`` (or ``timeout`` for a solver time limit) and ``failure``
"<ErrorClass>: <message>".
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np

from companion.planner import ENERGY_PLANNERS, MissionSpec, plan_mission
from companion.planning.errors import SolverTimeout
from companion.planning.scenario import Options
from ecoswarm.campaign.scenarios import generate
from ecoswarm.campaign.spec import OPTIONS_TO_PLANNING
from ecoswarm.campaign.task import RESULT_COLUMNS, Task, empty_row, worker_name

DEFAULT_IRRT_SAMPLES = 100  # IRRT* iterations when a task sets no IRRT* budget
MISSION_FIELDS = {f.name for f in fields(MissionSpec)}


class RunnerMissing(RuntimeError):
    """The task's kind needs a runner that is not installed (``ecoswarm.campaign.fly``)."""


def mission_of(task: Task) -> MissionSpec:
    """The task's mission: its scenario for its seed, its planner and options."""
    opts = dict(task.options)
    planning: dict[str, Any] = {"seed": int(task.seed), "time_limit_s": float(task.time_limit_s)}
    for name, target in OPTIONS_TO_PLANNING.items():
        if name in opts:
            planning[target] = opts.pop(name)
    if "irrt_iterations" not in planning and "irrt_time_s" not in planning:
        planning["irrt_iterations"] = DEFAULT_IRRT_SAMPLES
    extra = {k: v for k, v in opts.items() if k in MISSION_FIELDS}
    return generate(task.scenario, task.seed, task.planner, planning_options=Options(**planning),
                    **extra)


def plan_figures(task: Task, spec: MissionSpec) -> dict[str, Any]:
    t0 = time.perf_counter()
    plan = plan_mission(spec)
    solve = time.perf_counter() - t0
    energy = float(sum(v.energy_wh for v in plan.vehicles))
    cost = plan.info.get("cost")
    if cost is None and spec.planner in ENERGY_PLANNERS:
        cost = energy
    return {"cost": None if cost is None else float(cost), "planned_energy_wh": energy,
            "planned_duration_s": float(plan.duration_s), "solve_time_s": solve,
            "min_clearance_m": _num(plan.min_clearance_m),
            "min_separation_m": _num(plan.min_separation_m),
            "path_length_m": float(sum(v.length_m for v in plan.vehicles))}


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _fly_runner(kind: str) -> Callable[[Task, MissionSpec], dict]:
    name = {"fly": "fly_task", "fly-mavlink": "fly_mavlink_task"}[kind]
    try:
        from ecoswarm.campaign import fly
    except ImportError as exc:
        raise RunnerMissing(f"kind {kind!r} needs ecoswarm.campaign.fly, which is not "
                            f"installed ({exc})") from exc
    fn = getattr(fly, name, None)
    if fn is None:
        raise RunnerMissing(f"ecoswarm.campaign.fly has no {name}")
    return fn


def run_task(task: Task) -> dict[str, Any]:
    """The task's row; a failure (bad scenario, planner error, missing runner) is a row."""
    t0 = time.perf_counter()
    row = empty_row(task, worker_name())
    try:
        np.random.seed(int(task.seed) % 2 ** 32)
        spec = mission_of(task)
        row["n_vehicles"] = len(spec.vehicles)
        row["n_obstacles"] = len(spec.obstacles)
        if task.kind == "plan":
            figures = plan_figures(task, spec)
        elif task.kind in ("fly", "fly-mavlink"):
            figures = _fly_runner(task.kind)(task, spec)
        else:
            raise ValueError(f"unknown task kind {task.kind!r}")
        unknown = set(figures) - set(RESULT_COLUMNS)
        if unknown:
            raise ValueError(f"runner returned unknown columns {sorted(unknown)}")
        row.update(figures)
    except SolverTimeout as exc:
        row.update(status="timeout", failure=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 - a failure (PlanningError or other) is a row
        row.update(status="failed", failure=f"{type(exc).__name__}: {exc}")
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def noop_task(task: Task) -> dict[str, Any]:
    """A trivial task through the same path (the bench's scheduler-overhead probe)."""
    row = empty_row(task, worker_name())
    row["wall_time_s"] = 0.0
    return row
