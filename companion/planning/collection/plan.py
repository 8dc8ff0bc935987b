"""The collection planner: route (OR-Tools), pass points and dwells (SOCP), reference (legs).

``plan_collection(problem)``:
1. ``problem.validate`` (typed errors naming the sensor or vehicle);
2. ``routing.solve_routes``: which vehicle takes which sensors, in which order, within each
   battery less its reserve (energy arc costs, makespan as the global span);
3. per route ``passes.pass_candidates``: where in each disk to pass, at which speed (cruise,
   the slow collection speed, or stopping) and how long to dwell, for a few choices of which
   sensors pass slowly or stop;
4. per route and candidate the legs between pass points, around obstacles
   (``detour.shortest_path``), timed by ``trajectory.timeline`` at the vehicle's layer
   (module ``problem``: layers keep the separation); priced by the trajectory energy estimate
   (``companion.planning.energy``, wind included) plus the autopilot's take-off and landing
   (``flight_phases``); the candidate of least priced energy + time (``time_weight``) kept;
5. a vehicle whose priced plan leaves less than its reserve raises ``CollectionError``.
The plan (``CollectionPlan``) is what a companion flies as a waypoint mission: each vehicle's
reference trajectory (``reference()``: a ``companion.reference.SampledReference`` in the
mission frame, starting at its home at its layer after take-off, ending there before LAND) and
its visits (sensor, pass point, dwell, expected kB, arrival and leave times).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from companion.planning import flight_phases
from companion.planning.collection.cost import CostModel
from companion.planning.collection.detour import corners, shortest_path
from companion.planning.collection.passes import Passes, pass_candidates
from companion.planning.collection.problem import CollectionError, CollectionProblem, validate
from companion.planning.collection.routing import Routes, solve_routes, upload_s
from companion.planning.collection.routing import phases as layer_phases
from companion.planning.collection.trajectory import Timeline, timeline
from companion.planning.energy import TrajectorySamples
from companion.planning.flight_phases import PhaseEnergy
from companion.reference import SampledReference

MAKESPAN_WEIGHT = 6.0  # the router's makespan price, × hover energy of the same time
TIME_WEIGHT = 1.0  # the price of each route's time (cruise speed, SOCP), × hover energy
PRICE_EVERY = 10  # the pass candidates are compared on every 10th sample (5 Hz)


@dataclass(frozen=True, slots=True)
class Visit:
    """One sensor on a route: where the vehicle passes (mission frame, m), how long it stops
    (s, 0 = passes without stopping), what it expects (kB), when it is there (s on its
    reference: arrives at / leaves the pass point)."""

    sensor: str
    sensor_index: int
    pass_east_m: float
    pass_north_m: float
    dwell_s: float
    expected_kb: float
    arrive_s: float
    leave_s: float
    vertex: int  # index in the route's vertices
    stop: bool  # comes to rest there (a dwell, or the braking ramps carry the upload)


@dataclass(frozen=True, eq=False)
class VehicleCollectionPlan:
    sysid: int
    layer_m: float  # altitude above home (m)
    visits: tuple[Visit, ...]
    timeline: Timeline  # the reference after take-off (mission frame ENU)
    path_energy_wh: float  # the reference, priced
    phases: tuple[PhaseEnergy, ...]  # take-off and landing
    battery_wh: float
    reserve_wh: float
    status: str  # the SOCP's
    mean_power_w: float  # over the reference
    cruise_speed_m_s: float

    @property
    def energy_wh(self) -> float:
        return self.path_energy_wh + flight_phases.total_wh(list(self.phases))

    @property
    def duration_s(self) -> float:
        """Arming to touchdown (s)."""
        return self.timeline.duration_s + sum(p.duration_s for p in self.phases)

    @property
    def reserve_left_wh(self) -> float:
        return self.battery_wh - self.energy_wh

    def reference(self) -> SampledReference:
        tl = self.timeline
        return SampledReference(tl.t_s, tl.position_m, tl.velocity_m_s, tl.acceleration_m_s2,
                                tuple(float(t) for t in tl.arrive_s[1:]))


@dataclass(frozen=True, eq=False)
class CollectionPlan:
    problem: CollectionProblem
    vehicles: tuple[VehicleCollectionPlan, ...]  # those with sensors to visit
    solve_time_s: float
    routing: Routes | None
    kind: str = "plan"  # or "baseline"

    @property
    def energy_wh(self) -> float:
        return sum(v.energy_wh for v in self.vehicles)

    @property
    def makespan_s(self) -> float:
        return max(v.duration_s for v in self.vehicles)

    @property
    def min_separation_m(self) -> float | None:
        """Smallest planned distance between two vehicles on their references (m)."""
        if len(self.vehicles) < 2:
            return None
        end = max(v.timeline.duration_s for v in self.vehicles)
        t = np.arange(0.0, end + 0.1, 0.1)
        pos = [np.column_stack([np.interp(t, v.timeline.t_s, v.timeline.position_m[:, i])
                                for i in range(3)]) for v in self.vehicles]
        return float(min(np.min(np.linalg.norm(a - b, axis=1))
                         for i, a in enumerate(pos) for b in pos[i + 1:]))


def route_vertices(problem: CollectionProblem, home: np.ndarray, passes: np.ndarray,
                   corner_pts: np.ndarray | None,
                   start: np.ndarray | None = None) -> tuple[np.ndarray, list[int]]:
    """(K, 2) vertices start (default: home) → passes → home with detours around the
    obstacles; the vertex index of each pass."""
    first = np.asarray(home if start is None else start, float)[:2]
    stops = [first] + list(passes) + [np.asarray(home, float)[:2]]
    out, where = [stops[0]], []
    for i in range(1, len(stops)):
        path = (shortest_path(problem.obstacles, stops[i - 1], stops[i],
                              problem.safety_distance_m, corner_pts)
                if problem.obstacles else np.array([stops[i - 1], stops[i]]))
        out += list(path[1:])
        if i < len(stops) - 1:
            where.append(len(out) - 1)
    return np.array(out), where


def slow_caps(passes: Passes, where: list[int], cost: CostModel
              ) -> tuple[tuple[int, float, float], ...]:
    """The timeline's speed caps of a route's slow passes: (vertex, zone half-length m,
    the collection speed m/s)."""
    return tuple((where[i], float(passes.credit_m[i]), cost.collect_speed_m_s)
                 for i in np.flatnonzero(passes.slow_mask))


def route_timeline(problem: CollectionProblem, k: int, passes: Passes, cost: CostModel,
                   corner_pts: np.ndarray | None = None) -> tuple[Timeline, list[int]]:
    """Vehicle k's reference home → ``passes`` → home at its layer, around the obstacles;
    each pass point's vertex index."""
    verts2, where = route_vertices(problem, problem.vehicles[k].home_m, passes.points_m,
                                   corner_pts)
    dwell, stop = np.zeros(len(verts2)), np.zeros(len(verts2), bool)
    dwell[where], stop[where] = passes.dwell_s, passes.stop
    verts = np.column_stack([verts2, np.full(len(verts2), problem.layer_m(k))])
    return timeline(verts, dwell, cost.speed_m_s, problem.a_max_m_s2, stop,
                    slow_caps(passes, where, cost)), where


def price(tl: Timeline, wind_enu_m_s: np.ndarray, every: int = 1):
    """The reference's energy estimate (``companion.planning.energy``, the SITL's aero model),
    on every ``every``-th sample (the candidates' comparison: 10 is within 0.5 %)."""
    return TrajectorySamples(tl.t_s[::every], tl.position_m[::every],
                             tl.velocity_m_s[::every], tl.acceleration_m_s2[::every]
                             ).fast(wind_m_s=wind_enu_m_s)


def build_vehicle(problem: CollectionProblem, k: int, order: tuple[int, ...], passes: Passes,
                  cost: CostModel, status: str, corner_pts: np.ndarray | None = None,
                  ) -> VehicleCollectionPlan:
    """Vehicle k's reference through ``passes`` (pass points and dwells, in ``order``)."""
    veh = problem.vehicles[k]
    layer = problem.layer_m(k)
    tl, where = route_timeline(problem, k, passes, cost, corner_pts)
    est = price(tl, problem.wind_enu_m_s)
    sensors = problem.sensors
    visits = tuple(Visit(sensors[j].name, j, float(passes.points_m[i, 0]),
                         float(passes.points_m[i, 1]), float(passes.dwell_s[i]),
                         sensors[j].data_kb, float(tl.arrive_s[where[i]]),
                         float(tl.leave_s[where[i]]), where[i], bool(passes.stop[i]))
                   for i, j in enumerate(order))
    phases = layer_phases(layer)
    return VehicleCollectionPlan(veh.sysid, layer, visits, tl, est.energy_wh, phases,
                                 veh.battery_wh, problem.reserve.of(veh.battery_wh), status,
                                 est.mean_power_w, cost.speed_m_s)


def plan_route(problem: CollectionProblem, k: int, order: tuple[int, ...], cost: CostModel,
               time_weight: float, corner_pts: np.ndarray | None = None,
               ) -> VehicleCollectionPlan:
    """Vehicle k's route in ``order``: each pass candidate (``passes.pass_candidates``) built
    and priced as flown, the least energy + route time (at ``time_weight`` × hover) kept."""
    idx = list(order)
    radii = np.array([problem.disk_radius_m(problem.sensors[j], k) for j in idx])
    found = pass_candidates(problem.vehicles[k].home_m, problem.sensor_xy_m()[idx], radii,
                            upload_s(problem, k)[idx], cost, problem.obstacles,
                            problem.safety_distance_m, problem.socp_time_limit_s, time_weight)
    per_s = time_weight * cost.hover_wh_per_s  # the route's time, priced as the SOCP does

    def cost_of(p: Passes) -> float:
        tl, _ = route_timeline(problem, k, p, cost, corner_pts)
        return price(tl, problem.wind_enu_m_s, PRICE_EVERY).energy_wh + per_s * tl.duration_s

    best = found[0] if len(found) == 1 else min(found, key=cost_of)
    return build_vehicle(problem, k, order, best, cost, best.status, corner_pts)


def check_reserves(plan: CollectionPlan) -> None:
    for v in plan.vehicles:
        if v.reserve_left_wh < v.reserve_wh:
            raise CollectionError(
                f"the planned flight needs {v.energy_wh:.1f} Wh of {v.battery_wh:g} Wh, leaving "
                f"{v.reserve_left_wh:.1f} Wh < the reserve {v.reserve_wh:.1f} Wh",
                vehicle=v.sysid, field="reserve")


def plan_collection(problem: CollectionProblem, makespan_weight: float = MAKESPAN_WEIGHT,
                    time_weight: float = TIME_WEIGHT) -> CollectionPlan:
    """The plan of the module docstring; raises CollectionError (or another PlanningError)."""
    t0 = time.perf_counter()
    validate(problem)
    cost = CostModel.of(problem.v_max_m_s, problem.a_max_m_s2, time_weight)
    routes = solve_routes(problem, cost, makespan_weight)
    corner_pts = (corners(problem.obstacles, problem.safety_distance_m)
                  if problem.obstacles else None)
    plans = [plan_route(problem, k, order, cost, time_weight, corner_pts)
             for k, order in enumerate(routes.order) if order]
    plan = CollectionPlan(problem, tuple(plans), time.perf_counter() - t0, routes)
    check_reserves(plan)
    return plan
