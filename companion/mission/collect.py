"""Collect missions (``MissionIn.kind = "collect"``): the collection planner as a mission plan.

A collect mission names the farm's sensors and the vehicles, no waypoints. Planning it builds a
``CollectionProblem`` (``companion.planning.collection``) from the mission — each vehicle's
start (its measured position, or a first waypoint standing for it) is its home, its battery is
the mission's ``battery_wh`` or the vehicle's own, the reserve is ``reserve_pct`` — and turns
``plan_collection``'s ``CollectionPlan`` into the ``MissionPlan`` every mission is flown as
(``companion.executor``): per vehicle the reference after take-off at its altitude layer, the
vertices it passes, the priced energy. The visits (sensor, pass point, dwell, times on the
reference) ride along in ``MissionPlan.info["visits"]`` for the in-flight watch
(``companion.collect_watch``).

``replan_collection``: the same planner in flight, from where the flying vehicles are, over
what the sensors still hold (kB, from the vehicles' reports), each vehicle with the energy its
battery still holds; a vehicle no longer in the flight keeps its layer index (so nobody changes
altitude) but takes nothing. The router and the pass-point SOCP are the planner's own
(``routing.solve_routes``, ``passes.solve_passes``); only the route's ends differ: it starts
where the vehicle is and ends over its home, where the autopilot lands.

Errors: ``CollectionError`` (a ``PlanningError``, 422 naming the sensor or vehicle and the
cause); a vehicle whose position and first waypoint are both unknown is an ``InvalidInput``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

import numpy as np

from companion.collection import collection_problem, mission_plan
from companion.geo import MissionFrame
from companion.planner import MissionPlan, MissionSpec, VehiclePlan
from companion.planning import flight_phases
from companion.planning.collection.cost import CostModel
from companion.planning.collection.detour import corners
from companion.planning.collection.passes import Passes, solve_passes
from companion.planning.collection.plan import (
    MAKESPAN_WEIGHT,
    TIME_WEIGHT,
    CollectionPlan,
    Visit,
    ball_exit_s,
    check_reserves,
    plan_collection,
    plan_route,
    route_vertices,
    slow_caps,
)
from companion.planning.collection.problem import (
    CollectionError,
    CollectionProblem,
    CollectionVehicle,
    Reserve,
)
from companion.planning.collection.routing import Routes, solve_routes, upload_s
from companion.planning.collection.trajectory import Timeline, timeline
from companion.planning.energy import TrajectorySamples
from companion.planning.errors import InvalidInput
from companion.reference import SampledReference
from ecoswarm_common.farm import Farm

NOMINAL_CELL_V = 3.7  # LiPo nominal cell voltage: BATT_CAPACITY (mAh) × cells × this = Wh
DONE_FRACTION = 1e-6  # a sensor with less than this fraction of its data left is complete
SHED_TRIES = 6  # a replan that cannot carry every sensor leaves out a quarter, this often


def battery_wh(capacity_mah: float | None = None, airframe: str = "f450") -> float:
    """A pack's nominal energy (Wh): ``capacity_mah`` (a vehicle's BATT_CAPACITY; None: the
    airframe file's) × the airframe's cells × NOMINAL_CELL_V."""
    from firmware_sitl.airframe import load_airframe

    pack = load_airframe(airframe).battery
    mah = pack.capacity_mah if capacity_mah is None else capacity_mah
    return mah / 1000.0 * pack.cells * NOMINAL_CELL_V


def homes_from_starts(spec: MissionSpec, frame: MissionFrame,
                      starts: Mapping[int, np.ndarray]) -> dict[int, np.ndarray]:
    """Each vehicle's home (x east, y north, m): its measured start, else its first waypoint;
    InvalidInput naming the vehicle when neither is known."""
    out = {}
    for i, v in enumerate(spec.vehicles):
        if v.sysid in starts:
            out[v.sysid] = np.asarray(starts[v.sysid], float)[:2]
        elif v.waypoints:
            out[v.sysid] = np.array(frame.to_local(v.waypoints[0].lat_deg,
                                                   v.waypoints[0].lon_deg))
        else:
            raise InvalidInput(f"vehicle {v.sysid}: its position is not known (not connected "
                               "or no fix); give a first waypoint as its home",
                               field=f"vehicles[{i}].waypoints")
    return out


def mission_problem(spec: MissionSpec, frame: MissionFrame, homes: Mapping[int, np.ndarray],
                    batteries_wh: Mapping[int, float]) -> CollectionProblem:
    """The planner's problem for ``spec`` (mission frame ``frame``, homes in it), built by
    ``companion.collection.collection_problem``."""
    battery = {}
    for i, v in enumerate(spec.vehicles):
        wh = v.battery_wh if v.battery_wh is not None else batteries_wh.get(v.sysid)
        if wh is None:
            raise InvalidInput(f"vehicle {v.sysid}: battery energy unknown (set battery_wh)",
                               field=f"vehicles[{i}].battery_wh")
        battery[v.sysid] = float(wh)
    gps = {v.sysid: frame.to_geo(*homes[v.sysid][:2]) for v in spec.vehicles}
    return collection_problem(
        Farm(spec.name, spec.sensors), gps, battery, Reserve(fraction=spec.reserve_fraction),
        spec.obstacles, frame, altitude_m=spec.altitude_m,
        separation_m=max(spec.planned_separation_m, 1.0), v_max_m_s=spec.v_max_m_s,
        a_max_m_s2=spec.a_max_m_s2, safety_distance_m=spec.planned_safety_m,
        wind_speed_m_s=spec.wind_speed_m_s, wind_from_deg=spec.wind_from_deg)


def plan_collect(spec: MissionSpec, frame: MissionFrame, starts: Mapping[int, np.ndarray],
                 batteries_wh: Mapping[int, float]) -> MissionPlan:
    """Plan a collect mission from the vehicles' ``starts`` (mission frame). Raises
    PlanningError (CollectionError names the sensor or vehicle)."""
    problem = mission_problem(spec, frame, homes_from_starts(spec, frame, starts), batteries_wh)
    if spec.member_layer is not None:
        return to_mission_plan(plan_member(problem, spec.member_layer, spec.member_sensors))
    return to_mission_plan(plan_collection(problem))


def plan_member(problem: CollectionProblem, layer: int, order: tuple[int, ...],
                ) -> CollectionPlan:
    """One member's plan on board (one companion per vehicle): ``problem``'s one vehicle at
    the formation's layer ``layer`` through its assigned sensors (farm indices) in the GCS's
    ``order`` — the pass points, speeds and dwells and the reference for that fixed order,
    as ``plan_collection`` makes them per route (``plan.plan_route``). CollectionError names
    a sensor the layer's disk cannot reach, or the reserve the route would eat into."""
    t0 = time.perf_counter()
    layered = _Layered(**_problem_fields(problem),
                       layers=(problem.altitude_m + layer * problem.separation_m,))
    cost = CostModel.of(problem.v_max_m_s, problem.a_max_m_s2, TIME_WEIGHT)
    corner_pts = corners(problem.obstacles, problem.safety_distance_m) \
        if problem.obstacles else None
    idx = list(order)
    radii = np.array([layered.disk_radius_m(layered.sensors[j], 0) for j in idx])
    for j, r in zip(idx, radii, strict=True):
        if not r > 0.0:
            raise CollectionError(f"its radio does not reach layer {layer} "
                                  f"({layered.layer_m(0):g} m) with the tracking margin",
                                  sensor=layered.sensors[j].name, field="range_m")
    plans = (plan_route(layered, 0, order, cost, TIME_WEIGHT, corner_pts),) if idx else ()
    plan = CollectionPlan(layered, plans, time.perf_counter() - t0, None)
    check_reserves(plan)
    return plan


def _problem_fields(problem: CollectionProblem) -> dict:
    """A problem's fields but a layered one's layers (so it can be layered anew)."""
    return {f.name: getattr(problem, f.name) for f in fields(problem) if f.name != "layers"}


def to_mission_plan(cplan: CollectionPlan) -> MissionPlan:
    """The collection plan as the plan every mission is flown as
    (``companion.collection.mission_plan``), with what a replan in flight needs."""
    plan = mission_plan(cplan)
    status = "optimal" if all(v.status in ("optimal", "empty") for v in cplan.vehicles) \
        else "feasible"
    return replace(plan, info={**plan.info, "status": status,
                               "homes": {v.sysid: v.home_m for v in cplan.problem.vehicles},
                               "problem": cplan.problem})


# -- in flight ---------------------------------------------------------------------------------
def replan_collection(plan: MissionPlan, here: Mapping[int, np.ndarray],
                      remaining_kb: Mapping[int, float],
                      energy_left_wh: Mapping[int, float]) -> MissionPlan:
    """A new plan for the vehicles in ``here`` (mission frame, m) over the sensors' remaining
    data (kB by sensor index), each with ``energy_left_wh`` in its battery (module docstring).
    What the batteries cannot carry is left out (``_fit``), named in ``info["uncollected"]``;
    CollectionError only when not even one sensor fits."""
    problem: CollectionProblem = plan.info["problem"]
    homes: dict[int, np.ndarray] = plan.info["homes"]
    left = [(i, s) for i, s in enumerate(problem.sensors)
            if remaining_kb.get(i, s.data_kb) > DONE_FRACTION * s.data_kb]
    reserve = {v.sysid: problem.reserve.of(v.battery_wh) for v in problem.vehicles}
    common = min(reserve.values())
    flying = [(k, v) for k, v in enumerate(problem.vehicles) if v.sysid in here]
    vehicles = []
    for k, v in flying:  # the energy it may spend from here, over the common reserve; the
        # router charges a take-off it no longer flies: credited back
        takeoff = flight_phases.total_wh(flight_phases.takeoff(problem.layer_m(k)))
        wh = max(energy_left_wh.get(v.sysid, v.battery_wh) - reserve[v.sysid], 0.0) + takeoff
        xy = here[v.sysid][:2]
        vehicles.append(CollectionVehicle(v.sysid, float(xy[0]), float(xy[1]),
                                          common + max(wh, 1e-6)))
    # only the flying vehicles, each at its own layer (nobody changes altitude)
    sub = _Layered(**_problem_fields(problem), layers=tuple(problem.layer_m(k) for k, _ in flying))
    sub = replace(sub, vehicles=tuple(vehicles), reserve=Reserve(wh=common))
    orders: list[tuple[int, ...]] = [() for _ in vehicles]
    cost = CostModel.of(problem.v_max_m_s, problem.a_max_m_s2, TIME_WEIGHT)
    uncollected: list[str] = []
    if left:
        sub, left, uncollected, routes = _fit(sub, left, remaining_kb, cost)
        orders = list(routes.order)
    corner_pts = corners(sub.obstacles, sub.safety_distance_m) if sub.obstacles else None
    out, visits = [], {}
    for k, v in enumerate(sub.vehicles):
        layer = sub.layer_m(k)
        order = orders[k]
        idx = list(order)
        xy = sub.sensor_xy_m()
        if idx:
            radii = np.array([sub.disk_radius_m(sub.sensors[j], k) for j in idx])
            passes = solve_passes(v.home_m, xy[idx], radii, upload_s(sub, k)[idx], cost,
                                  sub.obstacles, sub.safety_distance_m, sub.socp_time_limit_s,
                                  TIME_WEIGHT)
            points, dwell, stops = passes.points_m, passes.dwell_s, passes.stop
        else:
            passes = None
            points, dwell, stops = np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool)
        tl, where = _route(sub, np.asarray(here[v.sysid], float), homes[v.sysid], points,
                           dwell, stops, layer, cost, corner_pts, passes)
        visits[v.sysid] = tuple(
            Visit(sub.sensors[j].name, left[j][0], float(points[n, 0]), float(points[n, 1]),
                  float(dwell[n]), sub.sensors[j].data_kb, float(tl.arrive_s[where[n]]),
                  float(tl.leave_s[where[n]]), where[n], bool(stops[n]),
                  ball_exit_s(tl, points[n], float(passes.credit_m[n]),
                              float(tl.leave_s[where[n]])))
            for n, j in enumerate(idx))
        est = TrajectorySamples(tl.t_s, tl.position_m, tl.velocity_m_s,
                                tl.acceleration_m_s2).fast(wind_m_s=problem.wind_enu_m_s)
        landing = tuple(flight_phases.landing(layer))
        ref = SampledReference(tl.t_s, tl.position_m, tl.velocity_m_s, tl.acceleration_m_s2,
                               tuple(float(t) for t in tl.arrive_s[1:]))
        duration = max(tl.duration_s, 1e-6)
        out.append(VehiclePlan(v.sysid, ref, tl.vertices_m, tl.length_m,
                               est.energy_wh + flight_phases.total_wh(list(landing)),
                               est.energy_wh * 3600.0 / duration, est.energy_wh, landing))
    info = {**plan.info, "visits": visits, "uncollected": uncollected}
    return MissionPlan(plan.frame, tuple(out), _min_separation(out), None, info)


def _fit(sub: CollectionProblem, left: list, remaining_kb: Mapping[int, float],
         cost: CostModel) -> tuple[CollectionProblem, list, list[str], Routes]:
    """Route the sensors ``left`` ((farm index, Sensor)) over ``sub``'s vehicles; when the
    batteries cannot carry them all, the ones farthest from every vehicle are left out, a
    quarter at a time (at most ``SHED_TRIES`` times): the others still collect what they can
    and the plan says what is left (``uncollected``, sensor names)."""
    starts = np.array([v.home_m for v in sub.vehicles])
    xy = {i: np.array(sub.frame.to_local(s.lat_deg, s.lon_deg)) for i, s in left}
    near_first = sorted(left, key=lambda e: float(np.min(np.linalg.norm(
        starts - xy[e[0]], axis=1))))
    keep = len(near_first)
    for attempt in range(SHED_TRIES + 1):
        kept = near_first[:keep]
        trial = replace(sub, farm=Farm(sub.farm.name, tuple(
            replace(s, data_kb=remaining_kb.get(i, s.data_kb)) for i, s in kept)))
        try:
            routes = solve_routes(trial, cost, MAKESPAN_WEIGHT)
        except CollectionError:
            if attempt == SHED_TRIES or keep <= 1:
                raise
            keep = max(1, (3 * keep) // 4)
            continue
        kept_idx = {i for i, _ in kept}
        ordered = [e for e in left if e[0] in kept_idx]  # the farm's order, as routed
        trial = replace(trial, farm=Farm(sub.farm.name, tuple(
            replace(s, data_kb=remaining_kb.get(i, s.data_kb)) for i, s in ordered)))
        routes = _reindex(routes, kept, ordered)
        return trial, ordered, [s.name for i, s in left if i not in kept_idx], routes
    raise AssertionError("unreachable")


def _reindex(routes: Routes, routed: list, ordered: list) -> Routes:
    """The routes' sensor indices (into ``routed``) as indices into ``ordered``."""
    where = {e[0]: n for n, e in enumerate(ordered)}
    order = tuple(tuple(where[routed[j][0]] for j in o) for o in routes.order)
    return replace(routes, order=order)


@dataclass(frozen=True)
class _Layered(CollectionProblem):
    """A problem over some of the vehicles, each keeping the layer it flies."""

    layers: tuple[float, ...] = ()

    def layer_m(self, k: int) -> float:
        return self.layers[k]


def _route(problem: CollectionProblem, start_m: np.ndarray, home_m: np.ndarray,
           points_m: np.ndarray, dwell_s: np.ndarray, stop: np.ndarray, layer_m: float,
           cost: CostModel, corner_pts: np.ndarray | None,
           passes: Passes | None = None) -> tuple[Timeline, list[int]]:
    """start (3-D) → pass points → over home at the layer, around obstacles (slowed through
    the disks ``passes`` passes slowly); the timeline and each pass point's vertex index."""
    verts, where = route_vertices(problem, home_m, points_m, corner_pts, start=start_m)
    v3 = np.column_stack([verts, np.full(len(verts), layer_m)])
    v3[0, 2] = start_m[2]
    dwell, stops = np.zeros(len(v3)), np.zeros(len(v3), bool)
    dwell[where], stops[where] = dwell_s, stop
    caps = () if passes is None else slow_caps(passes, where, cost)
    return timeline(v3, dwell, cost.speed_m_s, problem.a_max_m_s2, stops, caps), where


def _min_separation(vehicles: list[VehiclePlan]) -> float | None:
    if len(vehicles) < 2:
        return None
    end = max(v.reference.duration_s for v in vehicles)
    t = np.arange(0.0, end + 0.1, 0.1)
    pos = [v.reference.positions(t) for v in vehicles]
    return float(min(np.min(np.linalg.norm(a - b, axis=1))
                     for i, a in enumerate(pos) for b in pos[i + 1:]))


def complete(data_kb: float, remaining_kb: float) -> bool:
    return remaining_kb <= DONE_FRACTION * data_kb or math.isclose(remaining_kb, 0.0,
                                                                    abs_tol=1e-3)
