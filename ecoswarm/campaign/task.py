"""One campaign task and its result row: the contract between the spec, the runners and Dask.

A task is a pure function of its ``Task`` (all randomness from ``seed``): the same task gives
the same row, except the wall-clock columns (``WALL_COLUMNS``). Its ``key`` is the hash of the
spec's identity and the task's parameters, so a re-run skips tasks whose key is in the
results, and a killed campaign loses nothing.

Kinds:

- ``plan``: generate the scenario, plan it; cost, planned energy, solve time, min clearance and
  separation of the plan.
- ``fly``: plan, then fly every vehicle in the in-process SITL stepped in lockstep (no sockets,
  no wall clock); flown energy from the battery, tracking RMS/max against the plan, min
  clearance/separation of the true trajectories. Planner ``auto`` flies ArduCopter-style AUTO
  (``companion.mission.auto_estimate``).
- ``fly-mavlink``: the full stack on loopback (SITL and companion processes, real MAVLink).
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

Kind = Literal["plan", "fly", "fly-mavlink"]
KINDS: tuple[str, ...] = ("plan", "fly", "fly-mavlink")
Status = Literal["ok", "failed", "timeout"]


@dataclass(frozen=True, slots=True)
class Task:
    """One point of the sweep: what to generate, how to plan it, what to do with it."""

    spec_hash: str  # the campaign spec's identity (results directory name)
    kind: str  # one of KINDS
    planner: str  # a companion planner name, or "auto"
    seed: int  # scenario and planner randomness
    repetition: int
    scenario: Mapping[str, Any]  # generator parameters (JSON-able), see ecoswarm.campaign.scenarios
    options: Mapping[str, Any] = field(default_factory=dict)  # swept planner/mission options
    time_limit_s: float = 120.0  # wall time for the planner (and the flight, in sim-time caps)

    @property
    def key(self) -> str:
        """Hash of everything that decides the row (hex, 20 characters)."""
        doc = {"spec": self.spec_hash, "kind": self.kind, "planner": self.planner,
               "seed": self.seed, "repetition": self.repetition,
               "scenario": self.scenario, "options": self.options,
               "time_limit_s": self.time_limit_s}
        text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


# The result row, in column order: name -> (pyarrow type name, unit / meaning). Every runner
# returns exactly these keys (None where a figure does not apply, e.g. flown energy of a plan).
RESULT_COLUMNS: dict[str, tuple[str, str]] = {
    "key": ("string", "Task.key"),
    "spec_hash": ("string", ""),
    "kind": ("string", ""),
    "planner": ("string", ""),
    "seed": ("int64", ""),
    "repetition": ("int64", ""),
    "scenario": ("string", "JSON of Task.scenario"),
    "options": ("string", "JSON of Task.options"),
    "status": ("string", "ok | failed | timeout"),
    "failure": ("string", "the cause, '' when ok"),
    "cost": ("float64", "the planner's own objective"),
    "planned_energy_wh": ("float64", "Wh, sum over vehicles"),
    "flown_energy_wh": ("float64", "Wh from the SITL battery, sum over vehicles"),
    "planned_duration_s": ("float64", "s, longest vehicle"),
    "flown_duration_s": ("float64", "s simulated, longest vehicle"),
    "solve_time_s": ("float64", "wall s of the planner"),
    "tracking_rms_m": ("float64", "true position vs plan, all vehicles"),
    "tracking_max_m": ("float64", ""),
    "min_clearance_m": ("float64", "from obstacle surfaces, plan (plan) or truth (fly)"),
    "min_separation_m": ("float64", "between vehicles, plan or truth"),
    "path_length_m": ("float64", "planned, sum over vehicles"),
    "n_vehicles": ("int64", ""),
    "n_obstacles": ("int64", ""),
    "sim_time_s": ("float64", "simulated seconds flown (fly kinds)"),
    "wall_time_s": ("float64", "wall s of the whole task"),
    "worker": ("string", "the Dask worker (or 'local')"),
}
WALL_COLUMNS = ("solve_time_s", "wall_time_s", "worker")  # differ between runs of one task


def empty_row(task: Task, worker: str = "local") -> dict[str, Any]:
    """A row of ``task`` with its inputs filled in, every figure None, status ok."""
    row: dict[str, Any] = dict.fromkeys(RESULT_COLUMNS)
    row.update(key=task.key, spec_hash=task.spec_hash, kind=task.kind, planner=task.planner,
               seed=int(task.seed), repetition=int(task.repetition),
               scenario=json.dumps(task.scenario, sort_keys=True),
               options=json.dumps(task.options, sort_keys=True), status="ok", failure="",
               worker=worker)
    return row


def worker_name() -> str:
    """The Dask worker running this (its address), or "local"."""
    if "distributed" not in sys.modules:  # not on a worker (and importing it costs seconds)
        return "local"
    from distributed import get_worker

    try:
        return str(get_worker().address)
    except ValueError:
        return "local"
