"""Which vehicle takes which sensors, in which order: OR-Tools' vehicle routing.

Nodes: one depot per vehicle (its home: the route starts and ends there) and one node per
sensor. For vehicle k the arc i → j costs the energy (``cost.CostModel``) of flying from node
i to sensor j's centre at cruise (around obstacles: ``detour.shortest_path``), one stop, and
the full upload there at the slowest rate the plan counts on (``slowest_rate_kb_s``); the arc
home costs the flight and the stop. That is an upper bound of what the pass-point SOCP
(``passes.py``) then achieves on the same order (the centre, at rest for the whole upload, is
one of its feasible points), so the capacity is never optimistic:
- dimension "energy" (units of 0.1 mWh), capacity per vehicle = CAPACITY_FACTOR × (battery −
  reserve − take-off and landing), spent at the upper bound; when no assignment fits that
  (a wide farm whose out-and-back legs fill the batteries) the search is run again spending
  the estimates below ("estimate" tier, ``Routes.capacity``): the plan's priced reserve
  check (``plan.check_reserves``) then has the last word;
- each vehicle that flies pays its take-off and landing once (a fixed cost of the vehicle);
- the search's arc cost and the dimension "time" (0.1 s) are estimates of what the SOCP makes
  of an arc (``_estimates``: legs shortened by half the disks' radii, no stop where a disk
  holds its upload in passing); the time's global span (the makespan) is priced at
  ``makespan_weight`` × the hover energy of the same time, so the longest route shortens too;
- a sensor out of a vehicle's layer's reach is removed from that vehicle's choices.
Search: PATH_CHEAPEST_ARC (if it finds no first solution within the capacities, the
insertion heuristics), then guided local search, always within the time limit. A sensor
no vehicle can reach and return from (at the estimate) raises ``CollectionError`` naming it;
no assignment within the batteries in either tier raises it for the farm.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from companion.planning import flight_phases
from companion.planning.collection.cost import CostModel
from companion.planning.collection.detour import corners, path_length_m, shortest_path
from companion.planning.collection.problem import CollectionError, CollectionProblem

UNITS_PER_WH = 10_000  # energy dimension: 0.1 mWh
UNITS_PER_S = 10  # time dimension: 0.1 s
CAPACITY_FACTOR = 0.95  # the router keeps 5 % of the usable energy for what it does not price
ESTIMATE_CUT = 0.5  # of each disk radius, off the centre-to-centre legs in the estimates
CORNER_STOPS = 0.5  # a pass without stopping slows for its corner: half a stop, guessed
PROBE_SHARE = 0.25  # of the routing time limit, for each tier's first solution
FIRST_SOLUTIONS = ("PATH_CHEAPEST_ARC", "PARALLEL_CHEAPEST_INSERTION", "LOCAL_CHEAPEST_INSERTION")


@dataclass(frozen=True, slots=True)
class Routes:
    """Per vehicle (problem order) the sensor indices in visiting order; the search's figures."""

    order: tuple[tuple[int, ...], ...]
    energy_wh: tuple[float, ...]  # the router's energy per route (of its tier), no phases
    time_s: tuple[float, ...]
    solve_time_s: float
    status: str
    capacity: str = "bound"  # the tier whose energies fitted the batteries: bound or estimate


def node_points(problem: CollectionProblem) -> np.ndarray:
    """(k + n, 2): the vehicles' homes then the sensors, mission frame (m)."""
    return np.vstack([np.array([v.home_m for v in problem.vehicles]), problem.sensor_xy_m()])


def distance_matrix_m(problem: CollectionProblem, pts: np.ndarray) -> np.ndarray:
    """Flight distance (m) between every two nodes, around the obstacles."""
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    if not problem.obstacles:
        return d
    c = corners(problem.obstacles, problem.safety_distance_m)
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            path = shortest_path(problem.obstacles, pts[i], pts[j], problem.safety_distance_m, c)
            if len(path) > 2:
                d[i, j] = d[j, i] = path_length_m(path)
    return d


@lru_cache(maxsize=64)
def phases(layer_m: float) -> tuple[flight_phases.PhaseEnergy, ...]:
    """The autopilot's take-off to the layer and landing from it (priced once per layer)."""
    return tuple(flight_phases.takeoff(layer_m) + flight_phases.landing(layer_m))


def phases_wh(layer_m: float) -> float:
    return flight_phases.total_wh(list(phases(layer_m)))


def phases_s(layer_m: float) -> float:
    return sum(p.duration_s for p in phases(layer_m))


def upload_s(problem: CollectionProblem, k: int) -> np.ndarray:
    """(n,) full upload time (s) of each sensor for vehicle k at its slowest counted rate; inf
    where the vehicle's layer is out of the sensor's reach."""
    out = []
    for s in problem.sensors:
        ok = problem.disk_radius_m(s, k) > 0.0
        out.append(s.data_kb / problem.slowest_rate_kb_s(s, k) if ok else np.inf)
    return np.array(out)


def solve_routes(problem: CollectionProblem, cost: CostModel,
                 makespan_weight: float = 1.0) -> Routes:
    """The routes of the module docstring; raises CollectionError."""
    t0 = time.perf_counter()
    k, n = len(problem.vehicles), len(problem.sensors)
    dist = distance_matrix_m(problem, node_points(problem))
    bound, guess, seconds, capacity = [], [], [], []
    uploads = [upload_s(problem, v) for v in range(k)]
    for v in range(k):
        dwell = np.concatenate([np.zeros(k), uploads[v]])
        dwell = np.where(np.isfinite(dwell), dwell, 0.0)
        bound.append(_units(cost.leg_wh(dist, dwell[None, :]), UNITS_PER_WH))
        e_est, t_est = _estimates(problem, cost, dist, dwell, v)
        guess.append(_units(e_est, UNITS_PER_WH))
        seconds.append(_units(t_est, UNITS_PER_S))
        veh = problem.vehicles[v]
        usable = veh.battery_wh - problem.reserve.of(veh.battery_wh) - phases_wh(
            problem.layer_m(v))
        capacity.append(int(CAPACITY_FACTOR * max(usable, 0.0) * UNITS_PER_WH))
    _check_reachable(problem, guess, capacity, uploads)
    limit = min(problem.routing_time_limit_s, 0.3 + 0.02 * n)
    deadline = time.perf_counter() + limit
    # the upper bound first (a plan that surely fits); the estimates when it fits nothing.
    # A first solution only, within PROBE_SHARE of the limit, says whether the bound fits;
    # the search of the tier that fits has what is left of the limit.
    args = (problem, guess, seconds, capacity, uploads, makespan_weight, cost)
    for tier, spend in (("bound", bound), ("estimate", guess)):
        if tier == "bound" and _search(spend, *args, PROBE_SHARE * limit,
                                       first_only=True) is None:
            continue
        found = _search(spend, *args, max(deadline - time.perf_counter(), 0.05))
        if found is not None:
            order, e_wh, t_s, status = found
            return Routes(order, e_wh, t_s, time.perf_counter() - t0, status, tier)
    need = sum(int(guess[0][0, k + j]) + int(guess[0][k + j, 0]) for j in range(n))
    raise CollectionError(
        f"no assignment of the {n} sensors fits the vehicles' batteries within "
        f"{limit:.1f} s of search (usable {sum(capacity) / UNITS_PER_WH:.1f} Wh in all; "
        f"the sensors one by one from the first home would need {need / UNITS_PER_WH:.1f} "
        "Wh)", field="vehicles")


def _units(x: np.ndarray, per: int) -> np.ndarray:
    return np.rint(x * per).astype(np.int64)


def _search(spend: list[np.ndarray], problem: CollectionProblem, guess: list[np.ndarray],
            seconds: list[np.ndarray], capacity: list[int], uploads: list[np.ndarray],
            makespan_weight: float, cost: CostModel, limit_s: float, first_only: bool = False):
    """One OR-Tools model and search within ``limit_s`` in all: ``spend`` per vehicle against
    its ``capacity`` (the "energy" dimension), ``guess`` the arc cost, ``seconds`` the "time"
    dimension whose global span is priced; ``first_only``: stop at the first solution. (order,
    energy Wh, time s, status) or None when nothing fits."""
    k, n = len(problem.vehicles), len(problem.sensors)
    manager = pywrapcp.RoutingIndexManager(k + n, k, list(range(k)), list(range(k)))
    routing = pywrapcp.RoutingModel(manager)

    # matrices, not Python callbacks: the search reads them in C++ (10× the moves per second)
    e_idx = [routing.RegisterTransitMatrix(m.tolist()) for m in spend]
    g_idx = [routing.RegisterTransitMatrix(m.tolist()) for m in guess]
    t_idx = [routing.RegisterTransitMatrix(m.tolist()) for m in seconds]
    for v in range(k):
        routing.SetArcCostEvaluatorOfVehicle(g_idx[v], v)
        # a vehicle that flies pays its take-off and landing once (a route with no sensor
        # stays on the ground)
        routing.SetFixedCostOfVehicle(int(round(phases_wh(problem.layer_m(v)) * UNITS_PER_WH)),
                                      v)
    routing.AddDimensionWithVehicleTransitAndCapacity(e_idx, 0, capacity, True, "energy")
    horizon = int(max(int(m.max()) for m in seconds) * (n + 2))
    routing.AddDimensionWithVehicleTransitAndCapacity(t_idx, 0, [horizon] * k, True, "time")
    span = makespan_weight * cost.hover_wh_per_s / UNITS_PER_S * UNITS_PER_WH
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(max(int(round(span)), 1))
    for j in range(n):
        banned = [v for v in range(k) if not np.isfinite(uploads[v][j])]
        if banned:
            routing.VehicleVar(manager.NodeToIndex(k + j)).RemoveValues(banned)
    solution, deadline = None, time.perf_counter() + limit_s
    for first in FIRST_SOLUTIONS:  # the next only when the previous finds no first solution
        left = deadline - time.perf_counter()
        if left <= 0.0:
            break
        params = pywrapcp.DefaultRoutingSearchParameters()
        params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first)
        params.local_search_metaheuristic = (
            routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
        params.time_limit.FromMilliseconds(max(int(left * 1000), 20))
        if first_only:
            params.solution_limit = 1
        solution = routing.SolveWithParameters(params)
        if solution is not None:
            break
    if solution is None:
        return None
    order, e_wh, t_s = [], [], []
    ed, td = routing.GetDimensionOrDie("energy"), routing.GetDimensionOrDie("time")
    for v in range(k):
        idx, seq = routing.Start(v), []
        while not routing.IsEnd(idx):
            node = manager.IndexToNode(idx)
            if node >= k:
                seq.append(node - k)
            idx = solution.Value(routing.NextVar(idx))
        order.append(tuple(seq))
        e_wh.append(solution.Value(ed.CumulVar(idx)) / UNITS_PER_WH)
        t_s.append(solution.Value(td.CumulVar(idx)) / UNITS_PER_S)
    return tuple(order), tuple(e_wh), tuple(t_s), _status(routing.status())


def _estimates(problem: CollectionProblem, cost: CostModel, dist: np.ndarray,
               dwell: np.ndarray, v: int) -> tuple[np.ndarray, np.ndarray]:
    """What the SOCP will likely make of each arc for vehicle v (the search's objective; the
    capacity keeps the upper bound): the legs shortened by half of both disks' radii, no stop
    and no dwell where the disk holds the upload in passing (``passes.pass_credit_s``), a stop
    and what the disk does not give otherwise."""
    from companion.planning.collection.passes import SAFETY, SAFETY_S, pass_credit_s

    k = len(problem.vehicles)
    radii = np.concatenate([np.zeros(k), [max(problem.disk_radius_m(s, v), 0.0)
                                          for s in problem.sensors]])
    legs = np.maximum(dist - ESTIMATE_CUT * (radii[:, None] + radii[None, :]), 0.0)
    need = np.where(dwell > 0, SAFETY * dwell + SAFETY_S, 0.0)
    rest = np.maximum(need - pass_credit_s(radii, cost.speed_m_s), 0.0)
    stops = np.where(rest > 0, 1.0, CORNER_STOPS)
    stops[:k] = 1.0  # home: from and to rest
    # leaving home: the take-off and the landing (layer-dependent), in the time only
    phases = np.zeros((len(dist), 1))
    phases[v] = phases_s(problem.layer_m(v))
    return (cost.leg_wh(legs, rest[None, :], stops[None, :]),
            cost.leg_s(legs, rest[None, :], stops[None, :]) + phases)


def _status(code: int) -> str:
    names = {1: "success", 2: "fail", 3: "timeout", 4: "invalid", 5: "infeasible",
             7: "optimal"}
    return names.get(int(code), f"status {int(code)}")


def _check_reachable(problem: CollectionProblem, energy: list[np.ndarray],
                     capacity: list[int], uploads: list[np.ndarray]) -> None:
    """Each sensor alone, out and back from some home that can take it, must fit (at the
    estimated energy: the priced plan's reserve check has the last word)."""
    k = len(problem.vehicles)
    for j, s in enumerate(problem.sensors):
        needs = [(int(energy[v][v, k + j]) + int(energy[v][k + j, v]), v) for v in range(k)
                 if np.isfinite(uploads[v][j])]
        if needs and all(e > capacity[v] for e, v in needs):
            e, v = min(needs)
            veh = problem.vehicles[v]
            raise CollectionError(
                f"no vehicle can reach it and come back with its reserve: vehicle {veh.sysid} "
                f"needs {e / UNITS_PER_WH:.1f} Wh for it alone and can spend "
                f"{capacity[v] / UNITS_PER_WH:.1f} Wh (battery {veh.battery_wh:g} Wh, reserve "
                f"{problem.reserve.of(veh.battery_wh):.1f} Wh)", sensor=s.name,
                field=f"sensors[{j}]")
