"""Plan a GPS mission with companion.planning: GPS → mission frame → planner → references.

Polynomial planners (minvel..minsnap) fly every waypoint in 3-D through
``plan_min_derivative`` (allocation "per_segment" by default: the binding limit is reached, so
the flight is shorter and hover energy lower) and pass the planning library's final checks
(limits, obstacles, separation). OPT*/IRRTOPT* planners plan start → goal in 2-D at the
vehicle's altitude through ``plan_scenario``; their horizon is chosen here from the
rest-to-rest time and grown when the planner says it is too short. Obstacles: a circle is a
planning Circle (2-D) or an unbounded vertical Cylinder (3-D); a polygon or box is replaced by
the axis-aligned box around its vertices in the mission frame (conservative). Plans keep
``tracking_allowance_m`` more than the mission's safety distance from obstacles and twice it
more than its separation between vehicles, so that tracking error does not eat the margin that
is monitored live. ``clearance`` says what that distance means, for every planner as in a
scenario (docs/scenario-schema.md): ``continuous``, the whole path, or ``samples`` (thesis
eq. 7.8), the δt samples (``dt_s``) outside each obstacle grown by it; every plan passes the
final obstacle check (``checks.check_obstacles``) in that semantics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from companion.geo import MissionFrame
from companion.planning import flight_phases
from companion.planning.checks import check_all, check_obstacles
from companion.planning.energy import EnergyEstimate, TrajectorySamples
from companion.planning.errors import Infeasible, InvalidInput, PlanningError
from companion.planning.flight_phases import PhaseEnergy
from companion.planning.geometry import Box, Circle, Cylinder
from companion.planning.minenergy.scenario_plan import sampled_vehicle_trajectory
from companion.planning.registry import plan_scenario, planners_of_kind
from companion.planning.result import SUBSTEPS, VehicleTrajectory
from companion.planning.scenario import (
    Limits,
    Options,
    Scenario,
    VehicleSpec,
    clearance_equivalent,
)
from companion.reference import HeldReference, PolynomialReference, Reference, SampledReference
from ecoswarm_common.farm import Sensor

ENERGY_PLANNERS = planners_of_kind("energy")
POLYNOMIAL_PLANNERS = planners_of_kind("polynomial")
DISCRETE_PLANNERS = planners_of_kind("discrete")
PLANNERS = ENERGY_PLANNERS + POLYNOMIAL_PLANNERS + DISCRETE_PLANNERS
MISSION_KINDS = ("waypoints", "collect")  # collect: companion.mission.collect
Z_FLOOR_M, Z_CEILING_M = -100.0, 10_000.0  # vertical extent of 2-D obstacles in 3-D plans
PATH_DT_S = 0.5
TRACKING_ALLOWANCE_M = 0.15  # planned margin for tracking error, per vehicle (m)
MERGE_START_M = 3.0  # a first waypoint this close (GPS accuracy) to the vehicle is its start


@dataclass(frozen=True)
class WaypointSpec:
    lat_deg: float
    lon_deg: float
    alt_m: float  # above the vehicle's home


@dataclass(frozen=True)
class ObstacleSpec:
    kind: str  # "circle" | "polygon" | "box"
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    radius_m: float = 0.0
    vertices: tuple[tuple[float, float], ...] = ()  # (lat, lon)


@dataclass(frozen=True)
class VehicleMissionSpec:
    sysid: int
    waypoints: tuple[WaypointSpec, ...]  # a collect mission's may be empty
    battery_wh: float | None = None  # collect: usable battery (None: the vehicle's)


@dataclass(frozen=True)
class MissionSpec:
    name: str
    planner: str
    v_max_m_s: float
    a_max_m_s2: float
    safety_distance_m: float
    altitude_m: float
    finish: str
    setpoint_rate_hz: float
    vehicles: tuple[VehicleMissionSpec, ...]
    obstacles: tuple[ObstacleSpec, ...] = ()
    separation_m: float | None = None  # between vehicles; default: safety_distance_m
    allocation: str = "per_segment"
    dt_s: float = 0.5  # OPT*/IRRTOPT* step
    tracking_allowance_m: float = TRACKING_ALLOWANCE_M
    # minenergy (corridor_m also keeps the polynomial planners near the polyline when set)
    corridor_m: float | None = None  # None: minenergy's 2 m, no corridor for polynomials
    waypoint_radius_m: float = 1.0
    time_budget_s: float | None = None
    wind_speed_m_s: float = 0.0  # the operator's wind estimate, for the energy planner
    wind_from_deg: float = 0.0  # direction it blows from, degrees clockwise from north
    # what safety_distance_m means, for every planner alike (docs/scenario-schema.md):
    # "continuous" (the whole path) or "samples" (thesis eq. 7.8: the δt samples, dt_s)
    clearance: str = "continuous"
    planning_options: Options | None = None  # OPT*/IRRTOPT* knobs (None: the defaults)
    # collect missions (kind "collect", companion.mission.collect): the farm's sensors in the
    # SITL farm file's order, and what each battery keeps on landing (fraction of it)
    kind: str = "waypoints"
    sensors: tuple[Sensor, ...] = ()
    reserve_fraction: float = 0.2
    # a member's share of a formation's collect mission (one companion per vehicle, the GCS
    # coordinator assigns: gcs/members.py): its layer index and its sensors (farm indices) in
    # visiting order; None: this companion plans the whole formation itself
    member_layer: int | None = None
    member_sensors: tuple[int, ...] = ()

    @property
    def min_separation_m(self) -> float:
        """What the vehicles must keep in flight (monitored live)."""
        return self.separation_m if self.separation_m is not None else self.safety_distance_m

    @property
    def planned_separation_m(self) -> float:
        """What the plan keeps: each vehicle may be off its trajectory by the allowance."""
        return self.min_separation_m + 2.0 * self.tracking_allowance_m

    @property
    def planned_safety_m(self) -> float:
        return self.safety_distance_m + self.tracking_allowance_m

    @property
    def wind_enu_m_s(self) -> np.ndarray:
        """Wind velocity (ENU m/s, where the air moves to) from speed and from-direction."""
        to = math.radians(self.wind_from_deg) + math.pi
        return np.array([self.wind_speed_m_s * math.sin(to), self.wind_speed_m_s * math.cos(to),
                         0.0])


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's plan. ``energy_wh`` covers the whole flight, arming to touchdown: the
    planned trajectory (``path_energy_wh``) and the parts the autopilot flies (``phases``:
    take-off, landing or RTL, on the ground); ``mean_power_w`` is the trajectory's."""

    sysid: int
    reference: Reference
    waypoints_m: np.ndarray  # (K, 3) mission frame, first = start
    length_m: float
    energy_wh: float
    mean_power_w: float
    path_energy_wh: float = math.nan
    phases: tuple[PhaseEnergy, ...] = ()
    cruise_speed_m_s: float | None = None
    profile: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # t s, speed m/s, power W


@dataclass(frozen=True)
class MissionPlan:
    frame: MissionFrame
    vehicles: tuple[VehiclePlan, ...]
    min_separation_m: float | None
    min_clearance_m: float | None  # closest approach of the continuous path to an obstacle
    info: dict = field(default_factory=dict)
    min_sample_clearance_m: float | None = None  # smallest face clearance of a δt sample

    @property
    def duration_s(self) -> float:
        return max(v.reference.duration_s for v in self.vehicles)

    def vehicle(self, sysid: int) -> VehiclePlan:
        return next(v for v in self.vehicles if v.sysid == sysid)

    def path(self, sysid: int, alt_offset_m: float = 0.0) -> list[dict]:
        v = self.vehicle(sysid)
        ts = np.append(np.arange(0.0, v.reference.duration_s, PATH_DT_S), v.reference.duration_s)
        out = []
        for t in ts:
            s = v.reference.sample(float(t))
            lat, lon = self.frame.to_geo(s.position_m[0], s.position_m[1])
            power = None if v.profile is None else float(np.interp(t, v.profile[0],
                                                                   v.profile[2]))
            out.append({"t_s": round(float(t), 3), "lat": lat, "lon": lon,
                        "alt_m": s.position_m[2] + alt_offset_m,
                        "speed_m_s": float(np.linalg.norm(s.velocity_m_s)), "power_w": power})
        return out


def mission_frame(spec: MissionSpec) -> MissionFrame:
    """At the first vehicle's first waypoint; a collect mission without one: its first sensor."""
    if not spec.vehicles[0].waypoints and spec.sensors:
        return MissionFrame(spec.sensors[0].lat_deg, spec.sensors[0].lon_deg)
    w = spec.vehicles[0].waypoints[0]
    return MissionFrame(w.lat_deg, w.lon_deg)


def local_waypoints(spec: MissionSpec, frame: MissionFrame) -> dict[int, np.ndarray]:
    out = {}
    for v in spec.vehicles:
        out[v.sysid] = np.array([(*frame.to_local(w.lat_deg, w.lon_deg), w.alt_m)
                                 for w in v.waypoints])
    return out


def planning_obstacles(obs: tuple[ObstacleSpec, ...], frame: MissionFrame, dim: int) -> tuple:
    out = []
    for i, o in enumerate(obs):
        if o.kind == "circle":
            c = frame.to_local(o.lat_deg, o.lon_deg)
            out.append(Circle(c, o.radius_m) if dim == 2 else
                       Cylinder(c, o.radius_m, Z_FLOOR_M, Z_CEILING_M))
        elif o.kind in ("polygon", "box"):
            pts = np.array([frame.to_local(lat, lon) for lat, lon in o.vertices])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            if np.any(hi - lo < 1e-3):
                raise InvalidInput("polygon has no area", field=f"obstacles[{i}].vertices")
            if dim == 2:
                out.append(Box(tuple(lo.tolist()), tuple(hi.tolist())))
            else:
                out.append(Box((*lo.tolist(), Z_FLOOR_M), (*hi.tolist(), Z_CEILING_M)))
        else:
            raise InvalidInput(f"unknown obstacle kind {o.kind!r}", field=f"obstacles[{i}].kind")
    return tuple(out)


def _route(points: np.ndarray, start: np.ndarray | None) -> np.ndarray:
    if start is None:
        return points
    rest = points
    if len(rest) and np.linalg.norm(rest[0] - start) < MERGE_START_M:
        rest = rest[1:]
    return np.vstack([start[None, :], rest])


def _poly_trajectory(vid: str, poly: object, duration: float, dim: int,
                     step_s: float = 0.1) -> VehicleTrajectory:
    t = np.append(np.arange(0.0, duration - 1e-9, step_s), duration)
    dense_t = np.append(np.arange(0.0, duration - 1e-9, step_s / SUBSTEPS), duration)
    own = poly.duration_s  # type: ignore[attr-defined]
    pos, vel, acc, _ = poly.sample_all(np.minimum(t, own))  # type: ignore[attr-defined]
    moving = (t <= own)[:, None]
    dense = poly.sample(np.minimum(dense_t, own))  # type: ignore[attr-defined]
    return VehicleTrajectory(vid, t, pos[:, :dim], vel[:, :dim] * moving,
                             acc[:, :dim] * moving, dense_t, dense[:, :dim], False)


def _min_derivative(spec: MissionSpec, pts: np.ndarray, order: int):
    """The polynomial of one vehicle: in the corridor if ``corridor_m`` is set; with
    allocation "energy" the limit-tight trajectory slowed to its least-energy time scale."""
    from companion.planning.polycorridor import energy_time_scale, plan_in_corridor
    from companion.planning.timing import plan_min_derivative

    allocation = "per_segment" if spec.allocation == "energy" else spec.allocation
    if spec.corridor_m is not None:
        poly = plan_in_corridor(pts, order, spec.v_max_m_s, spec.a_max_m_s2, spec.corridor_m,
                                allocation=allocation).trajectory  # type: ignore[arg-type]
    else:
        poly = plan_min_derivative(pts, order, spec.v_max_m_s, spec.a_max_m_s2,
                                   allocation=allocation)  # type: ignore[arg-type]
    if spec.allocation == "energy":
        wind = spec.wind_enu_m_s
        k, _ = energy_time_scale(poly, lambda p: TrajectorySamples.from_polynomial(
            p, 0.05).fast(wind_m_s=wind).energy_wh)
        poly = poly.scaled(k)
    return poly


def _plan_polynomial(spec: MissionSpec, routes: dict[int, np.ndarray], obstacles: tuple,
                     ) -> tuple[list[VehiclePlan], float | None, float | None]:
    from companion.planning.polynomial import PLANNER_ORDERS

    order = PLANNER_ORDERS[spec.planner]
    polys = {}
    for sysid, pts in routes.items():
        try:
            polys[sysid] = _min_derivative(spec, pts, order)
        except PlanningError as exc:
            raise type(exc)(f"vehicle {sysid}: {exc.message}",
                            field=_vfield(spec, sysid, exc)) from exc
    duration = max(p.duration_s for p in polys.values())
    trs = tuple(_poly_trajectory(str(s), p, duration, 3) for s, p in polys.items())
    specs = [VehicleSpec(str(s), routes[s]) for s in polys]
    samples = spec.clearance == "samples"  # limits on the 0.1 s grid, obstacles on δt's
    min_sep = check_all(trs, specs, Limits(spec.v_max_m_s, spec.a_max_m_s2),
                        () if samples else obstacles, spec.planned_safety_m,
                        spec.planned_separation_m)
    if samples:
        trs = tuple(_poly_trajectory(str(s), p, duration, 3, spec.dt_s)
                    for s, p in polys.items())
    clear = _final_clearance(spec, trs, obstacles)
    plans = []
    for sysid, poly in polys.items():
        est = TrajectorySamples.from_polynomial(poly, 0.02).fast(wind_m_s=spec.wind_enu_m_s)
        ref = PolynomialReference(poly)
        length = float(np.sum(np.linalg.norm(np.diff(ref.positions(
            np.linspace(0, ref.duration_s, 400)), axis=0), axis=1)))
        plans.append(_whole_flight(spec, sysid, ref, routes[sysid], length, est))
    return plans, min_sep, clear


def _final_clearance(spec: MissionSpec, trs, obstacles: tuple) -> tuple[float, float] | None:
    """The final obstacle check of ``trs`` in the mission's ``clearance`` semantics (raises
    ``ConstraintViolation``); (closest approach of the continuous paths m, smallest face
    clearance of a δt sample m), None without obstacles."""
    if not obstacles:
        return None
    got = [check_obstacles(tr, obstacles, spec.planned_safety_m, spec.a_max_m_s2,
                           spec.clearance) for tr in trs]
    return min(g[0] for g in got), min(g[1] for g in got)


def _finish_phases(spec: MissionSpec, end_m: np.ndarray, home_m: np.ndarray,
                   lands_at_end: bool) -> list[PhaseEnergy]:
    """What the autopilot flies after the trajectory: LAND here, RTL, or nothing (hold)."""
    height = float(end_m[2] - home_m[2])
    if lands_at_end or spec.finish == "land":
        return flight_phases.landing(height)
    if spec.finish == "rtl":
        return flight_phases.rtl(end_m, home_m)
    return []


def _whole_flight(spec: MissionSpec, sysid: int, ref: Reference, points: np.ndarray,
                  length_m: float, est: EnergyEstimate, lands_at_end: bool = False,
                  cruise_m_s: float | None = None) -> VehiclePlan:
    """A vehicle's plan priced over the whole flight: take-off to the trajectory's start (from
    the ground below it), the trajectory, the finish (module flight_phases)."""
    start = np.asarray(points[0], float)
    home = np.array([start[0], start[1], 0.0])
    end = np.asarray(ref.sample(ref.duration_s + 1.0).position_m, float)
    finish = _finish_phases(spec, end, home, lands_at_end)
    settle = [flight_phases.hover(flight_phases.END_SETTLE_S, float(end[2] - home[2]),
                                  "end settle")] if finish else []
    phases = flight_phases.takeoff(float(start[2])) + settle + finish
    total = est.energy_wh + flight_phases.total_wh(phases)
    t = est.t_s
    speed = np.array([np.linalg.norm(ref.sample(float(x)).velocity_m_s) for x in
                      np.linspace(0.0, ref.duration_s, min(len(t), 400))])
    grid = np.linspace(0.0, ref.duration_s, speed.size)
    profile = (grid, speed, np.interp(grid, t, est.power_w))
    return VehiclePlan(sysid, ref, points, length_m, total, est.mean_power_w, est.energy_wh,
                       tuple(phases), cruise_m_s, profile)


def _plan_minenergy(spec: MissionSpec, routes: dict[int, np.ndarray], obstacles: tuple,
                    from_ground: bool) -> tuple[list[VehiclePlan], float | None, float | None,
                                                dict]:
    """minenergy per vehicle (companion.planning.minenergy): from the ground below the start
    (take-off to the lift-off height, climb along the first leg) to a landing below the last
    waypoint (finish land), home (rtl: the planner flies the way back, descending) or a hover."""
    from companion.planning.minenergy.plan import EnergyLimits, plan_min_energy

    finish = {"land": "land", "rtl": "rtl", "hold": "hover"}[spec.finish]
    # from the ground the plan ends low over the landing point (rtl: home); a replan in the
    # air flies what is left of such a plan, which ends there too: the autopilot LANDs there
    lands = finish in ("land", "rtl")
    corridor = 2.0 if spec.corridor_m is None else spec.corridor_m
    around, safety = clearance_equivalent(obstacles, spec.planned_safety_m, spec.clearance)
    plans, info = [], {"status": "optimal", "solve_time_s": 0.0}
    trs = []
    for sysid, pts in routes.items():
        home = np.array([pts[0, 0], pts[0, 1], 0.0]) if from_ground else None
        wps = pts[1:] if from_ground else pts
        if len(wps) < 2 and from_ground:
            wps = pts
        try:
            me = plan_min_energy(wps, EnergyLimits(spec.v_max_m_s, spec.a_max_m_s2),
                                 corridor_m=corridor, waypoint_radius_m=spec.waypoint_radius_m,
                                 wind_enu_m_s=spec.wind_enu_m_s,
                                 time_budget_s=spec.time_budget_s, obstacles=around,
                                 safety_distance_m=safety, home_enu_m=home,
                                 finish=finish if from_ground else "hover")
        except PlanningError as exc:
            raise type(exc)(f"vehicle {sysid}: {exc.message}",
                            field=_operator_field(spec, sysid, exc, len(wps))) from exc
        tr = me.trajectory
        ref = SampledReference(tr.t_s, tr.position_m, tr.velocity_m_s, tr.acceleration_m_s2,
                               me.waypoint_times_s)
        est = tr.to_energy_samples().fast(wind_m_s=spec.wind_enu_m_s)
        length = float(np.sum(np.linalg.norm(np.diff(tr.position_m, axis=0), axis=1)))
        plans.append(_whole_flight(spec, sysid, ref, me.points_m, length, est,
                                   lands_at_end=lands,
                                   cruise_m_s=me.cruise_speed_m_s))
        trs.append((sysid, tr))
        info["solve_time_s"] += me.solve_time_s
        info.setdefault("corridor", {})[sysid] = {
            "max_deviation_m": me.max_corridor_deviation_m,
            "max_waypoint_miss_m": me.max_waypoint_miss_m, "solver": me.solver_status,
            "minimum_time_s": me.minimum_time_s}
        if me.solver_status != "optimal":
            info["status"] = me.solver_status
    info["finish_action"] = "LAND" if lands else None
    clear = _final_clearance(spec, [sampled_vehicle_trajectory(str(s), tr, spec.dt_s, 3)
                                    for s, tr in trs], obstacles)
    sep = None
    if len(trs) > 1:
        sep = _min_separation([tr for _, tr in trs])
    return plans, sep, clear, info


def _min_separation(trs: list) -> float:
    """Smallest distance between any two vehicles at common times (m), 50 Hz samples, each at
    rest at its end after it arrives."""
    t = np.arange(0.0, max(tr.duration_s for tr in trs) + 0.02, 0.02)
    pos = [np.column_stack([np.interp(t, tr.t_s, tr.position_m[:, i]) for i in range(3)])
           for tr in trs]
    return float(min(np.min(np.linalg.norm(a - b, axis=1))
                     for i, a in enumerate(pos) for b in pos[i + 1:]))


def _operator_field(spec: MissionSpec, sysid: int, exc: PlanningError, planned: int) -> str:
    """The operator's field for a minenergy error: its ``waypoints[k]`` index the planned
    waypoints, which are the operator's last ``planned`` ones (a first waypoint at the start
    is merged into it)."""
    import re

    i = next(k for k, v in enumerate(spec.vehicles) if v.sysid == sysid)
    m = re.fullmatch(r"waypoints\[(\d+)\]", exc.field or "")
    if m:
        offset = len(spec.vehicles[i].waypoints) - planned
        return f"vehicles[{i}].waypoints[{int(m.group(1)) + max(offset, 0)}]"
    return _vfield(spec, sysid, exc)


def _vfield(spec: MissionSpec, sysid: int, exc: PlanningError) -> str:
    i = next(k for k, v in enumerate(spec.vehicles) if v.sysid == sysid)
    return f"vehicles[{i}].waypoints" if exc.field in (None, "waypoints") else \
        (exc.field or "")


def _horizon(spec: MissionSpec, routes: dict[int, np.ndarray]) -> float:
    longest = max(float(np.linalg.norm(p[-1, :2] - p[0, :2])) for p in routes.values())
    v, a = spec.v_max_m_s, spec.a_max_m_s2
    t = 2.0 * math.sqrt(longest / a) if longest < v * v / a else longest / v + v / a
    return max(2.0, 1.5 * t + 2.0)


def _plan_discrete(spec: MissionSpec, routes: dict[int, np.ndarray], obstacles: tuple,
                   ) -> tuple[list[VehiclePlan], float | None, float | None, dict]:
    for i, (sysid, pts) in enumerate(routes.items()):
        if len(pts) != 2:
            raise InvalidInput(f"{spec.planner} plans start to goal: vehicle {sysid} needs "
                               "exactly one waypoint after its start",
                               field=f"vehicles[{i}].waypoints")
    dt = spec.dt_s
    horizon = math.ceil(_horizon(spec, routes) / dt) * dt
    vehicles = tuple(VehicleSpec(str(s), p[:, :2]) for s, p in routes.items())
    last: PlanningError | None = None
    for _ in range(4):
        sc = Scenario(spec.planner, dt, horizon, Limits(spec.v_max_m_s, spec.a_max_m_s2),
                      spec.planned_safety_m, obstacles, vehicles,
                      spec.planned_separation_m if len(vehicles) > 1 else None,
                      spec.planning_options or Options(), spec.name,
                      clearance=spec.clearance)  # type: ignore[arg-type]
        try:
            result = plan_scenario(sc)
            break
        except Infeasible as exc:
            last = exc
            horizon = math.ceil(max(horizon * 1.4, horizon + 2 * dt) / dt) * dt
    else:
        raise last or Infeasible("no horizon found", field="vehicles")
    plans = []
    for tr, (sysid, pts) in zip(result.vehicles, routes.items(), strict=True):
        z = float(pts[0, 2])
        ref = HeldReference(tr.t_s, tr.position_m, tr.velocity_m_s, tr.acceleration_m_s2, z)
        est = TrajectorySamples.from_held(tr.t_s, tr.position_m, tr.velocity_m_s,
                                          tr.acceleration_m_s2, dt_s=0.02).fast(
            wind_m_s=spec.wind_enu_m_s[:2])
        plans.append(_whole_flight(spec, sysid, ref, pts, tr.path_length_m, est))
    info = {"status": result.status, "solve_time_s": result.solve_time_s,
            "horizon_s": horizon, "gap": result.gap, "cost": result.cost}
    clear = None if result.min_clearance_m is None else (result.min_clearance_m,
                                                         result.min_sample_clearance_m)
    return plans, result.min_separation_m, clear, info


def plan_mission(spec: MissionSpec, frame: MissionFrame | None = None,
                 starts: dict[int, np.ndarray] | None = None,
                 remaining: dict[int, np.ndarray] | None = None,
                 obstacles: tuple[ObstacleSpec, ...] | None = None) -> MissionPlan:
    """Plan ``spec``; ``starts`` (mission frame) replace or precede each first waypoint;
    ``remaining`` replaces the waypoints (a replan in flight). Raises PlanningError."""
    if spec.planner not in PLANNERS:
        raise InvalidInput(f"planner must be one of {PLANNERS}", field="planner")
    frame = frame or mission_frame(spec)
    points = remaining or local_waypoints(spec, frame)
    routes = {s: _route(p, None if starts is None else starts.get(s)) for s, p in points.items()}
    for i, (sysid, pts) in enumerate(routes.items()):
        if len(pts) < 2:
            raise InvalidInput(f"vehicle {sysid}: needs somewhere to go (≥ 2 points with the "
                               "start)", field=f"vehicles[{i}].waypoints")
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(steps < 1e-3):
            raise InvalidInput(f"vehicle {sysid}: two consecutive waypoints coincide",
                               field=f"vehicles[{i}].waypoints")
    obs_specs = spec.obstacles if obstacles is None else obstacles
    info: dict = {}
    if spec.planner in ENERGY_PLANNERS:
        obs = planning_obstacles(obs_specs, frame, 3)
        plans, sep, clear, info = _plan_minenergy(spec, routes, obs, remaining is None)
    elif spec.planner in POLYNOMIAL_PLANNERS:
        obs = planning_obstacles(obs_specs, frame, 3)
        plans, sep, clear = _plan_polynomial(spec, routes, obs)
    else:
        obs = planning_obstacles(obs_specs, frame, 2)
        plans, sep, clear, info = _plan_discrete(spec, routes, obs)
    if remaining is not None:  # a replan in the air: what is left of the flight
        plans = [_in_the_air(p) for p in plans]
    path_m, sample_m = clear if clear is not None else (None, None)
    return MissionPlan(frame, tuple(plans), sep, path_m, info, sample_m)


def _in_the_air(vp: VehiclePlan) -> VehiclePlan:
    """The plan without the take-off it no longer flies (``energy_wh`` from here)."""
    left = tuple(ph for ph in vp.phases if ph.name not in flight_phases.TAKEOFF_PHASES)
    return replace(vp, phases=left, energy_wh=vp.path_energy_wh + flight_phases.total_wh(left))


def with_obstacle(spec: MissionSpec, obstacle: ObstacleSpec) -> MissionSpec:
    return replace(spec, obstacles=spec.obstacles + (obstacle,))


def replan_from(spec: MissionSpec, plan: MissionPlan, here: dict[int, np.ndarray], tau_s: float,
                obstacles: tuple[ObstacleSpec, ...]) -> MissionPlan:
    """A new plan from the vehicles' positions ``here`` (mission frame) through the waypoints
    the current plan has not reached by trajectory time ``tau_s``."""
    remaining = {}
    for s in here:
        vp = plan.vehicle(s)
        times = vp.reference.waypoint_times_s
        todo = [vp.waypoints_m[k + 1] for k, t in enumerate(times) if t > tau_s + 1e-6]
        if not todo:
            todo = [vp.waypoints_m[-1]]
        remaining[s] = np.vstack([here[s][None, :], np.array(todo)])
    return plan_mission(spec, plan.frame, None, remaining, obstacles)


def plan_figures(plan: MissionPlan) -> list[dict]:
    return [{"sysid": v.sysid, "duration_s": v.reference.duration_s, "length_m": v.length_m,
             "energy_wh": v.energy_wh, "path_energy_wh": v.path_energy_wh,
             "mean_power_w": v.mean_power_w} for v in plan.vehicles]
