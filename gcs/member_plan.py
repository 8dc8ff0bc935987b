"""The formation's assignment for one companion per vehicle (run in a process of its own).

``gcs.members`` flies a collect mission with one companion per vehicle; the assignment (who
takes which sensor, in which order, on which layer) is made here, once for the formation, by
the companion's own planner (``companion.mission.collect.plan_collect``: OR-Tools' router, the
pass-point SOCP), and again at a handoff by the same in-flight replan a single companion runs
(``replan_collection``: from where the remaining members are, with what their batteries hold,
over every sensor not yet complete). Only the assignment leaves this module: each member plans
its own pass points and trajectory on board (``companion.mission.collect.plan_member``).

Both functions block for seconds (OR-Tools and cvxpy hold the GIL): ``gcs.members`` calls them
in a spawned process, so the GCS's telemetry and heartbeats are not starved.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from companion.mission.collect import plan_collect, replan_collection
from companion.mission.plan import Fix, starts_from_fixes
from companion.mission.schema import MissionIn
from companion.planner import MissionPlan, mission_frame


@dataclass(frozen=True)
class Share:
    """One member's share: its layer index and its sensors (farm indices) in visiting order."""

    sysid: int
    layer: int
    sensors: tuple[int, ...]


@dataclass(frozen=True)
class Assignment:
    plan: MissionPlan  # the formation's (kept for the handoff's replan)
    shares: tuple[Share, ...]  # every planned member, those given no sensor included
    uncollected: tuple[str, ...] = ()  # a handoff the batteries cannot carry: left out


def formation_assignment(body: dict, fixes: Mapping[int, Fix],
                         batteries_wh: Mapping[int, float]) -> Assignment:
    """The formation's plan from the vehicles' fixes; PlanningError (CollectionError names
    the sensor or vehicle) when it cannot be made."""
    spec = MissionIn.model_validate(body).to_spec()
    frame = mission_frame(spec)
    plan = plan_collect(spec, frame, starts_from_fixes(spec, frame, fixes), batteries_wh)
    problem = plan.info["problem"]
    return Assignment(plan, tuple(_share(plan, k, v.sysid)
                                  for k, v in enumerate(problem.vehicles)))


def handoff_assignment(plan: MissionPlan, here: Mapping[int, np.ndarray],
                       remaining_kb: Mapping[int, float],
                       energy_left_wh: Mapping[int, float]) -> Assignment:
    """Every sensor not yet complete over the members in ``here`` (mission frame, m), each on
    its own layer with ``energy_left_wh``: ``replan_collection``'s assignment."""
    new = replan_collection(plan, here, remaining_kb, energy_left_wh)
    layer = {v.sysid: k for k, v in enumerate(plan.info["problem"].vehicles)}
    return Assignment(plan, tuple(_share(new, layer[s], s) for s in here),
                      tuple(new.info.get("uncollected") or ()))


@dataclass(frozen=True)
class Refused:
    """A PlanningError as a value (an exception with keyword fields does not cross a process
    boundary intact): its message and the field it names."""

    message: str
    field: str | None


def solve(fn, *args):  # noqa: ANN001, ANN201 - Assignment | Refused
    """``fn(*args)`` with a PlanningError returned as ``Refused`` (the process pool's entry)."""
    from companion.planning.errors import PlanningError

    try:
        return fn(*args)
    except PlanningError as exc:
        return Refused(exc.message, exc.field)


def local_m(plan: MissionPlan, fix: Fix) -> np.ndarray:
    """A vehicle's fix in the formation plan's mission frame (x east, y north, z up, m)."""
    x, y = plan.frame.to_local(fix.lat_deg, fix.lon_deg)
    return np.array([x, y, fix.alt_rel_m or 0.0])


def _share(plan: MissionPlan, layer: int, sysid: int) -> Share:
    visits = plan.info.get("visits", {}).get(sysid, ())
    return Share(sysid, layer, tuple(int(v.sensor_index) for v in visits))
