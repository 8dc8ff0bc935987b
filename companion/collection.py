"""The collection planner at the companion's edges: GPS in, a flyable ``MissionPlan`` out.

``companion.planning.collection`` works in the mission frame with the planners' obstacles; this
module builds its problem from what an operator gives (a farm file's sensors, each vehicle's
home as GPS, the mission's obstacle specs: ``companion.planner.planning_obstacles``) and turns
its plan into the ``companion.planner.MissionPlan`` the companion already flies: per vehicle
a ``VehiclePlan`` whose reference starts at home at the vehicle's layer (after the autopilot's
take-off) and ends there (then LAND), priced with its take-off and landing phases. The visits
(sensor, pass point, dwell, expected kB, times) ride in ``info["visits"]``.
"""

from __future__ import annotations

from dataclasses import replace

from companion.geo import MissionFrame
from companion.planner import MissionPlan, ObstacleSpec, VehiclePlan, planning_obstacles
from companion.planning.collection.plan import CollectionPlan
from companion.planning.collection.problem import CollectionProblem, CollectionVehicle, Reserve
from ecoswarm_common.farm import Farm


def collection_problem(farm: Farm, homes: dict[int, tuple[float, float]],
                       battery_wh: dict[int, float], reserve: Reserve,
                       obstacles: tuple[ObstacleSpec, ...] = (),
                       frame: MissionFrame | None = None, **options) -> CollectionProblem:
    """``homes``: sysid → (lat, lon) of its home; ``battery_wh``: sysid → usable Wh. The
    mission frame's origin is the first home unless given."""
    first = next(iter(homes.values()))
    frame = frame or MissionFrame(*first)
    vehicles = tuple(CollectionVehicle(s, *frame.to_local(*homes[s]), battery_wh[s])
                     for s in homes)
    return CollectionProblem(farm, frame, vehicles, reserve,
                             obstacles=planning_obstacles(obstacles, frame, 2), **options)


def mission_plan(plan: CollectionPlan) -> MissionPlan:
    vehicles = tuple(
        VehiclePlan(vp.sysid, vp.reference(), vp.timeline.vertices_m, vp.timeline.length_m,
                    vp.energy_wh, vp.mean_power_w, vp.path_energy_wh, vp.phases,
                    vp.cruise_speed_m_s)
        for vp in plan.vehicles)
    visits = {vp.sysid: [replace(v) for v in vp.visits] for vp in plan.vehicles}
    return MissionPlan(plan.problem.frame, vehicles, plan.min_separation_m, None,
                       {"kind": "collection", "solve_time_s": plan.solve_time_s,
                        "finish_action": "LAND", "visits": visits,
                        "layers_m": {vp.sysid: vp.layer_m for vp in plan.vehicles}})
