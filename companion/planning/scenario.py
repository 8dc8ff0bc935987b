"""Scenario schema (docs/scenario-schema.md): typed dataclasses and their JSON load/validate.

Frame: local Cartesian around a home point, x = east, y = north, z = up, metres; GPS is converted
to this frame at the edges (GCS / companion), never here. Every rule violation raises a typed
``PlanningError`` whose ``field`` names the JSON path at fault. Which planners exist and what
each needs of a scenario (``Requirements``) is the registry's (``companion.planning.registry``);
the functions here take that table as an argument and know no planner by name.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from companion.planning.errors import Infeasible, InsideObstacle, InvalidInput
from companion.planning.geometry import (
    Box,
    Circle,
    Cylinder,
    Obstacle,
    face_clearance,
    grown_obstacle,
    point_distance,
    point_inside_inflated,
)


@dataclass(frozen=True)
class Requirements:
    """What a planner needs of a scenario beyond the schema, checked by ``validate``."""

    start_to_goal_only: bool = False  # exactly two points per vehicle (no via waypoints)
    max_steps: int | None = None  # most δt steps over the horizon (a grid-based planner)
    reachable_in_horizon: bool = False  # start → goal reachable rest to rest in horizon_s


@dataclass(frozen=True)
class Limits:
    """Norm limits on speed (m/s) and acceleration (m/s²), eq. 7.7."""

    v_max_m_s: float
    a_max_m_s2: float


@dataclass(frozen=True)
class Options:
    """Planner knobs; all optional in JSON. Times in seconds, distances in metres."""

    time_limit_s: float = 20.0   # hard wall on every solver call (SCIP, OMPL, Clarabel)
    mip_gap: float = 1e-4        # relative gap at which SCIP stops and reports "optimal"
    corridor_m: float = 1.0      # IRRTOPT*: largest corridor radius d of eq. 7.9
    irrt_margin_m: float = 0.3   # IRRTOPT*: extra clearance of the IRRT* path over safety
    irrt_time_s: float = 0.012   # OMPL Informed RRT* budget per vehicle (wall time)
    irrt_iterations: int = 0     # > 0: that many IRRT* iterations instead (load-independent)
    irrt_max_time_s: float = 2.0  # extensions of that budget while no path exists (Unreachable)
    seed: int = 1                # OMPL RNG seed (once per process; per plan with iterations)
    polygon_sides: int = 8       # sides of the polygon circumscribing circles in OPTACC
    optacc_substeps: int = 0     # OPTACC pieces per step in one half-space; 0: ceil(δt/0.5 s)


@dataclass(frozen=True)
class EnergyMission:
    """``minenergy`` fields (top level in JSON, all optional): corridor half-width and waypoint
    radius (m), constant wind (m/s, the scenario frame), time budget (s, None: free)."""

    corridor_m: float = 2.0
    waypoint_radius_m: float = 1.0
    wind_m_s: tuple[float, ...] | None = None
    time_budget_s: float | None = None


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle: ``waypoints`` (K, D) in metres, first = start, last = goal (rest to rest)."""

    id: str
    waypoints: np.ndarray
    fields: tuple[str, ...] = ()  # JSON field of each point, for error messages

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]


Clearance = Literal["continuous", "samples"]
CLEARANCES: tuple[str, ...] = ("continuous", "samples")


@dataclass(frozen=True)
class Scenario:
    """A planning problem: planner, δt grid over ``horizon_s``, limits, obstacles, vehicles.

    ``clearance`` says what ``safety_distance_m`` means (docs/scenario-schema.md):
    ``"continuous"`` — the whole trajectory, between samples included, keeps it from every
    obstacle surface; ``"samples"`` — thesis eq. 7.8: the δt samples lie outside each obstacle
    grown by it (boxes face by face, square corners; circles and cylinders by radius and caps).
    """

    planner: str
    dt_s: float
    horizon_s: float
    limits: Limits
    safety_distance_m: float
    obstacles: tuple[Obstacle, ...]
    vehicles: tuple[VehicleSpec, ...]
    separation_m: float | None = None
    options: Options = Options()
    name: str = ""
    energy: EnergyMission = EnergyMission()
    clearance: Clearance = "continuous"

    @property
    def dim(self) -> int:
        return int(self.vehicles[0].waypoints.shape[1])

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon_s / self.dt_s))


def _finite(x: float) -> bool:
    """Finite as a float: a JSON integer of 400 digits is not (float() overflows)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


TOP_LEVEL_KEYS = frozenset({
    "schema", "name", "planner", "dt_s", "horizon_s", "limits", "safety_distance_m",
    "clearance", "separation_m", "obstacles", "vehicles", "options",
    "corridor_m", "waypoint_radius_m", "wind_m_s", "time_budget_s"})
LIMIT_KEYS = frozenset({"v_max_m_s", "a_max_m_s2"})
OBSTACLE_KEYS = {"box": frozenset({"kind", "min", "max"}),
                 "circle": frozenset({"kind", "center", "radius_m"}),
                 "cylinder": frozenset({"kind", "center", "radius_m", "z_min_m", "z_max_m"})}
VEHICLE_KEYS = frozenset({"id", "start", "waypoints", "goal"})


def _known_keys(d: dict, known: frozenset[str] | set[str], path: str) -> None:
    """An unknown key is an error naming it: a typo (``clearence``) must not change nothing
    silently."""
    for key in d:
        if key not in known:
            raise InvalidInput(f"unknown field {key!r}; known: {sorted(known)}",
                               field=f"{path}{key}")


def _num(d: dict, key: str, path: str, *, positive: bool = True, allow_zero: bool = False) -> float:
    if key not in d:
        raise InvalidInput(f"missing required field {key!r}", field=f"{path}{key}")
    x = d[key]
    if isinstance(x, bool) or not isinstance(x, int | float) or not _finite(x):
        raise InvalidInput(f"{key} must be a finite number, got {x!r}", field=f"{path}{key}")
    if positive and (x < 0 or (x == 0 and not allow_zero)):
        raise InvalidInput(f"{key} must be > 0, got {x}", field=f"{path}{key}")
    return float(x)


def _vec(x: Any, field: str, dims: tuple[int, ...] = (2, 3)) -> np.ndarray:
    ok = isinstance(x, list) and len(x) in dims and all(
        isinstance(c, int | float) and not isinstance(c, bool) and _finite(c) for c in x)
    if not ok:
        raise InvalidInput(f"expected {dims} finite coordinates (m), got {x!r}", field=field)
    return np.asarray(x, dtype=float)


def _obstacle(o: Any, path: str) -> Obstacle:
    if not isinstance(o, dict) or "kind" not in o:
        raise InvalidInput("obstacle must be an object with a 'kind'", field=path)
    kind = o["kind"]
    if isinstance(kind, str) and kind in OBSTACLE_KEYS:
        _known_keys(o, OBSTACLE_KEYS[kind], f"{path}.")
    if kind == "box":
        lo, hi = _vec(o.get("min"), f"{path}.min"), _vec(o.get("max"), f"{path}.max")
        if lo.shape != hi.shape or np.any(hi <= lo):
            raise InvalidInput("box needs max > min on every axis", field=f"{path}.max")
        return Box(tuple(lo.tolist()), tuple(hi.tolist()))
    if kind == "circle":
        c = _vec(o.get("center"), f"{path}.center", (2,))
        return Circle((float(c[0]), float(c[1])), _num(o, "radius_m", f"{path}."))
    if kind == "cylinder":
        c = _vec(o.get("center"), f"{path}.center", (2,))
        z0, z1 = _num(o, "z_min_m", f"{path}.", positive=False), _num(o, "z_max_m", f"{path}.",
                                                                          positive=False)
        if z1 <= z0:
            raise InvalidInput("cylinder needs z_max_m > z_min_m", field=f"{path}.z_max_m")
        return Cylinder((float(c[0]), float(c[1])), _num(o, "radius_m", f"{path}."), z0, z1)
    raise InvalidInput(f"unknown obstacle kind {kind!r} (box, circle, cylinder)",
                       field=f"{path}.kind")


def _vehicle(v: Any, i: int) -> VehicleSpec:
    path = f"vehicles[{i}]"
    if not isinstance(v, dict) or not isinstance(v.get("id"), str | int):
        raise InvalidInput("vehicle must be an object with an 'id'", field=f"{path}.id")
    _known_keys(v, VEHICLE_KEYS, f"{path}.")
    pts: list[np.ndarray] = []
    names: list[str] = []
    if "start" in v:
        names.append(f"{path}.start")
        pts.append(_vec(v["start"], names[-1]))
    wps = v.get("waypoints", [])
    if not isinstance(wps, list):
        raise InvalidInput("waypoints must be a list of points", field=f"{path}.waypoints")
    for j, w in enumerate(wps):
        names.append(f"{path}.waypoints[{j}]")
        pts.append(_vec(w, names[-1]))
    if "goal" in v:
        names.append(f"{path}.goal")
        pts.append(_vec(v["goal"], names[-1]))
    if len(pts) < 2:
        raise InvalidInput("need start and goal, or at least two waypoints", field=path)
    if len({p.shape for p in pts}) != 1:
        raise InvalidInput("all points of a vehicle need the same dimension", field=path)
    arr = np.vstack(pts)
    if np.any(np.linalg.norm(np.diff(arr, axis=0), axis=1) < 1e-6):
        raise InvalidInput("consecutive duplicate waypoints", field=f"{path}.waypoints")
    return VehicleSpec(str(v["id"]), arr, tuple(names))


def scenario_from_dict(d: Any, planners: Mapping[str, Requirements]) -> Scenario:
    """Validate a parsed JSON scenario and build a ``Scenario``; ``planners`` names the known
    planners and what each requires. Raises typed errors."""
    if not isinstance(d, dict):
        raise InvalidInput("scenario must be a JSON object", field="")
    _known_keys(d, TOP_LEVEL_KEYS, "")
    planner = d.get("planner")
    if not isinstance(planner, str) or planner not in planners:
        raise InvalidInput(f"planner must be one of {tuple(planners)}, got {planner!r}",
                           field="planner")
    dt, horizon = _num(d, "dt_s", ""), _num(d, "horizon_s", "")
    lim = d.get("limits")
    if not isinstance(lim, dict):
        raise InvalidInput("missing object 'limits'", field="limits")
    _known_keys(lim, LIMIT_KEYS, "limits.")
    limits = Limits(_num(lim, "v_max_m_s", "limits."), _num(lim, "a_max_m_s2", "limits."))
    safety = _num(d, "safety_distance_m", "", allow_zero=True)
    clearance = d.get("clearance", "continuous")
    if not isinstance(clearance, str) or clearance not in CLEARANCES:
        raise InvalidInput(f"clearance must be one of {CLEARANCES}, got {clearance!r}",
                           field="clearance")
    obs = d.get("obstacles", [])
    if not isinstance(obs, list):
        raise InvalidInput("obstacles must be a list", field="obstacles")
    obstacles = tuple(_obstacle(o, f"obstacles[{i}]") for i, o in enumerate(obs))
    vs = d.get("vehicles")
    if not isinstance(vs, list) or not vs:
        raise InvalidInput("need a non-empty list 'vehicles'", field="vehicles")
    vehicles = tuple(_vehicle(v, i) for i, v in enumerate(vs))
    if len({v.id for v in vehicles}) != len(vehicles):
        raise InvalidInput("vehicle ids must be unique", field="vehicles")
    sep = _num(d, "separation_m", "") if "separation_m" in d else None
    if len(vehicles) > 1 and sep is None:
        raise InvalidInput("separation_m is required with two or more vehicles",
                           field="separation_m")
    opts = d.get("options", {})
    if not isinstance(opts, dict):
        raise InvalidInput("options must be an object", field="options")
    _known_keys(opts, set(Options.__dataclass_fields__), "options.")
    ints = ("seed", "polygon_sides", "optacc_substeps", "irrt_iterations")
    options = Options(**{k: (int(_num(opts, k, "options.", allow_zero=True)) if k in ints
                             else _num(opts, k, "options.")) for k in opts})
    sc = Scenario(planner, dt, horizon, limits, safety, obstacles, vehicles, sep, options,
                  str(d.get("name", "")), _energy_mission(d), clearance)
    validate(sc, planners[planner])
    return sc


def _energy_mission(d: dict) -> EnergyMission:
    wind = None
    if "wind_m_s" in d:
        wind = tuple(_vec(d["wind_m_s"], "wind_m_s").tolist())
    return EnergyMission(
        _num(d, "corridor_m", "", allow_zero=True) if "corridor_m" in d else 2.0,
        _num(d, "waypoint_radius_m", "", allow_zero=True) if "waypoint_radius_m" in d else 1.0,
        wind,
        _num(d, "time_budget_s", "") if "time_budget_s" in d else None)


def load_scenario(path: str | Path, planners: Mapping[str, Requirements]) -> Scenario:
    """Read and validate a scenario JSON file (``planners`` as for ``scenario_from_dict``)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"cannot read scenario: {exc}", field=None) from exc
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidInput(f"not valid JSON: {exc}", field=None) from exc
    except RecursionError:
        raise InvalidInput("not valid JSON: nested too deeply", field=None) from None
    return scenario_from_dict(d, planners)


def _obstacle_to_dict(o: Obstacle) -> dict[str, Any]:
    if isinstance(o, Box):
        return {"kind": "box", "min": list(o.min_m), "max": list(o.max_m)}
    if isinstance(o, Circle):
        return {"kind": "circle", "center": list(o.center_m), "radius_m": o.radius_m}
    return {"kind": "cylinder", "center": list(o.center_m), "radius_m": o.radius_m,
            "z_min_m": o.z_min_m, "z_max_m": o.z_max_m}


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """The JSON form of a scenario (inverse of ``scenario_from_dict``); only non-default
    options are written."""
    d: dict[str, Any] = {
        "schema": "ecoswarm.scenario/1", "name": sc.name, "planner": sc.planner,
        "dt_s": sc.dt_s, "horizon_s": sc.horizon_s,
        "limits": {"v_max_m_s": sc.limits.v_max_m_s, "a_max_m_s2": sc.limits.a_max_m_s2},
        "safety_distance_m": sc.safety_distance_m,
        "clearance": sc.clearance,
        "obstacles": [_obstacle_to_dict(o) for o in sc.obstacles],
        "vehicles": [{"id": v.id, "start": v.start.tolist(),
                      "waypoints": [w.tolist() for w in v.waypoints[1:-1]],
                      "goal": v.goal.tolist()} for v in sc.vehicles],
        "options": {k: v for k, v in sc.options.__dict__.items()
                    if v != getattr(Options(), k)},
    }
    if sc.separation_m is not None:
        d["separation_m"] = sc.separation_m
    for k, v in sc.energy.__dict__.items():
        if v != getattr(EnergyMission(), k):
            d[k] = list(v) if isinstance(v, tuple) else v
    return d


def dump_scenario(sc: Scenario, path: str | Path) -> None:
    """Write a scenario JSON file."""
    Path(path).write_text(json.dumps(scenario_to_dict(sc), indent=2) + "\n")


def rest_to_rest_reach_m(t_s: float, v_max: float, a_max: float) -> float:
    """Longest rest-to-rest straight distance in time t under |v| ≤ v_max, |a| ≤ a_max (m)."""
    if t_s <= 2.0 * v_max / a_max:
        return a_max * t_s * t_s / 4.0
    return v_max * t_s - v_max * v_max / a_max


def clearance_equivalent(obstacles: tuple[Obstacle, ...], safety_m: float, clearance: str,
                         ) -> tuple[tuple[Obstacle, ...], float]:
    """(obstacles, safety distance m) for a planner that keeps a clearance along its whole
    path to honour ``clearance``: as given for ``continuous``; for ``samples`` the obstacles
    grown as eq. 7.8 grows them (``geometry.grown_obstacle``) with no further margin, so every
    point of the path, the samples a fortiori, lies outside them."""
    if clearance == "continuous":
        return tuple(obstacles), safety_m
    return tuple(grown_obstacle(o, safety_m) for o in obstacles), 0.0


def continuous_equivalent(sc: Scenario) -> tuple[tuple[Obstacle, ...], float]:
    """``clearance_equivalent`` of the scenario's obstacles, safety distance and clearance."""
    return clearance_equivalent(sc.obstacles, sc.safety_distance_m, sc.clearance)


def _check_point_clear(sc: Scenario, o: Obstacle, j: int, p: np.ndarray, name: str) -> None:
    """A start, goal or waypoint must keep the safety distance in the scenario's clearance
    semantics. Inside the obstacle itself the point is at fault (its field is named); only
    within the safety distance, it is the safety distance that blocks it (``safety_distance_m``
    is named, the point in the message)."""
    d = sc.safety_distance_m
    blocked = face_clearance(o, p)[0] < d if sc.clearance == "samples" else \
        point_inside_inflated(o, p, d)
    if not blocked:
        return
    if point_inside_inflated(o, p, 0.0):
        raise InsideObstacle(f"{name} lies inside obstacle {j}", field=name)
    how = ("outside the obstacle grown face by face (clearance: samples)"
           if sc.clearance == "samples" else "from the obstacle surface (clearance: continuous)")
    raise InsideObstacle(f"safety_distance_m = {d} m blocks {name}: it is "
                         f"{point_distance(o, p):.3f} m from obstacle {j} but needs {d} m "
                         f"{how}; lower safety_distance_m or move the point",
                         field="safety_distance_m")


def validate(sc: Scenario, requires: Requirements) -> None:
    """Cross-field checks: dimensions, grid, obstacles vs points, and what the planner
    ``requires`` (start → goal only, a bounded grid, reachability within the horizon)."""
    if sc.clearance not in CLEARANCES:
        raise InvalidInput(f"clearance must be one of {CLEARANCES}, got {sc.clearance!r}",
                           field="clearance")
    dim = sc.dim
    for i, v in enumerate(sc.vehicles):
        if v.waypoints.shape[1] != dim:
            raise InvalidInput("all vehicles need the same dimension", field=f"vehicles[{i}]")
    for j, o in enumerate(sc.obstacles):
        if o.dim != dim:
            raise InvalidInput(f"{type(o).__name__.lower()} obstacle does not fit a {dim}D scene",
                               field=f"obstacles[{j}]")
    n = sc.horizon_s / sc.dt_s
    if not math.isfinite(n) or abs(n - round(n)) > 1e-6 or round(n) < 2:
        raise InvalidInput("horizon_s must be a multiple (≥ 2) of dt_s", field="dt_s")
    if requires.max_steps is not None and round(n) > requires.max_steps:
        raise InvalidInput(f"more than {requires.max_steps} steps: choose a larger dt_s",
                           field="dt_s")
    for i, v in enumerate(sc.vehicles):
        for k, p in enumerate(v.waypoints):
            name = v.fields[k] if len(v.fields) == len(v.waypoints) else f"vehicles[{i}]"
            for j, o in enumerate(sc.obstacles):
                _check_point_clear(sc, o, j, p, name)
        if requires.start_to_goal_only and len(v.waypoints) != 2:
            raise InvalidInput(f"{sc.planner} plans start to goal only: give start and goal",
                               field=f"vehicles[{i}].waypoints")
        if requires.reachable_in_horizon:
            dist = float(np.linalg.norm(v.goal - v.start))
            reach = rest_to_rest_reach_m(sc.horizon_s, sc.limits.v_max_m_s, sc.limits.a_max_m_s2)
            if dist > reach:
                raise Infeasible(f"vehicle {v.id}: {dist:.2f} m start-goal exceeds the "
                                 f"{reach:.2f} m reachable rest-to-rest in {sc.horizon_s} s",
                                 field="horizon_s")
    if sc.separation_m is not None and len(sc.vehicles) > 1:
        for a in range(len(sc.vehicles)):
            for b in range(a + 1, len(sc.vehicles)):
                for which in (0, -1):
                    pa, pb = sc.vehicles[a].waypoints[which], sc.vehicles[b].waypoints[which]
                    if np.linalg.norm(pa - pb) < sc.separation_m:
                        raise Infeasible(f"vehicles {sc.vehicles[a].id} and {sc.vehicles[b].id}"
                                         " start or end closer than separation_m",
                                         field="separation_m")

