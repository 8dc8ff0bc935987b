"""The campaign's scenario generator: a pure function of (parameters, seed) -> ``MissionSpec``.

Everything is drawn from ``numpy.random.default_rng(seed)`` in a fixed order, so a scenario is
the same on every machine and for every planner (the planner is not drawn: sweeping planners
compares them on the same missions). Local frame at vehicle 1's first waypoint: x east, y north,
z up above home (m), converted to GPS around ``HOME`` (the SITL's default home).

- Missions (``mission``): ``line`` (start to goal: what the OPT*/IRRTOPT* planners plan),
  ``polygon`` (a closed loop of n vertices on a jittered circle), ``zigzag`` (a lawn-mower
  survey, ``energy_bench.missions.zigzag``), ``walk`` (n waypoints, random turns). The
  horizontal path length is drawn uniformly in ``length_m`` and the shape scaled to it; the
  heading is uniform.
- Obstacles (thesis §7.5): the space C_space is the bounding box of every vehicle's waypoints
  grown by ``space_margin_m``; obstacles (circles of radius, or axis-aligned squares of half
  side, uniform in ``obstacle_size_m``) are placed uniformly in it until their summed area
  reaches ``obstacle_density`` × area(C_space) (C_obst / C_space; overlaps are rejected, so
  the sum is the covered area). A candidate closer than ``safety_distance_m`` + the planner's
  tracking allowance + ``WAYPOINT_ROOM_M`` to any waypoint is re-drawn, and with
  ``keep_clear`` "legs" (the default except for ``line``) one closer than that + ``leg_room_m``
  to any leg of the polyline (the waypoint planners do not avoid obstacles, they check them;
  ``leg_room_m`` is room for the polynomials' corner overshoot); after
  ``MAX_DRAWS_PER_OBSTACLE`` failed draws per obstacle the field stops short (the achieved
  density is ``achieved_density``), never an endless loop.
- Wind: ``wind_speed_m_s`` from ``wind_from_deg`` (None: uniform per seed), the operator's
  estimate in the mission; the fly runners blow the same wind in the SITL.
- Formations: ``n_vehicles`` fly the same shape, offset perpendicular to the first leg by
  ``formation_spacing_m`` (a line abreast), sysids 1..N.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from companion.geo import MissionFrame
from companion.planner import (
    TRACKING_ALLOWANCE_M,
    MissionSpec,
    ObstacleSpec,
    VehicleMissionSpec,
    WaypointSpec,
)
from companion.planning.geometry import Box, Circle, Obstacle, face_clearance, polyline_clearance
from ecoswarm.energy_bench.missions import zigzag

HOME_LAT_DEG, HOME_LON_DEG = 44.418163, 26.086555  # firmware_sitl.testing.THESIS_HOME
WAYPOINT_ROOM_M = 0.5  # extra room between any waypoint and an obstacle (m)
MAX_DRAWS_PER_OBSTACLE = 200
MissionShape = Literal["line", "polygon", "zigzag", "walk"]
ObstacleKind = Literal["circle", "box", "mixed"]


class ScenarioParams(BaseModel):
    """The generator's parameters (every one may be swept as a factor). Units in the names."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    mission: MissionShape = "polygon"
    length_m: tuple[float, float] = Field((60.0, 120.0), description="path length range (m)")
    n_waypoints: tuple[int, int] = Field((4, 6), description="vertices (polygon, walk), rows "
                                                            "(zigzag); ignored by line")
    altitude_m: float = Field(10.0, ge=0.5, le=120.0)
    obstacle_density: float = Field(0.0, ge=0.0, le=0.6, description="C_obst / C_space")
    obstacle_size_m: tuple[float, float] = Field((1.0, 4.0), description="radius or half side")
    obstacle_kind: ObstacleKind = "mixed"
    keep_clear: Literal["auto", "waypoints", "legs"] = "auto"  # auto: legs, line: waypoints
    leg_room_m: float = Field(2.0, ge=0.0, le=100.0)
    space_margin_m: float = Field(5.0, ge=0.0, le=1000.0)
    wind_speed_m_s: float = Field(0.0, ge=0.0, le=15.0)
    wind_from_deg: float | None = Field(None, ge=0.0, lt=360.0)
    n_vehicles: int = Field(1, ge=1, le=10)
    formation_spacing_m: float = Field(5.0, gt=0.0, le=100.0)
    safety_distance_m: float = Field(1.0, gt=0.0, le=50.0)
    v_max_m_s: float = Field(5.0, gt=0.0, le=20.0)
    a_max_m_s2: float = Field(2.0, gt=0.0, le=10.0)
    dt_s: float = Field(0.5, gt=0.0, le=5.0, description="OPT*/IRRTOPT* step δt")
    finish: Literal["hold", "land", "rtl"] = "hold"
    setpoint_rate_hz: float = Field(10.0, gt=0.0, le=100.0)

    @field_validator("length_m", "n_waypoints", "obstacle_size_m")
    @classmethod
    def _range(cls, v: tuple, info: ValidationInfo) -> tuple:
        lo, hi = v
        if not (0 < lo <= hi):
            raise ValueError(f"must be a range 0 < low <= high, got {[lo, hi]}")
        if info.field_name == "length_m" and hi > 20_000.0:
            raise ValueError("above 20 km is not a campaign mission")
        if info.field_name == "n_waypoints" and info.data.get("mission") == "polygon" \
                and lo < 3:
            raise ValueError("a polygon needs n_waypoints >= 3")
        return v


def scenario_params(params: ScenarioParams | Mapping[str, Any]) -> ScenarioParams:
    return params if isinstance(params, ScenarioParams) else ScenarioParams(**dict(params))


def _shape(p: ScenarioParams, rng: np.random.Generator) -> np.ndarray:
    """(K, 2) horizontal waypoints starting at the origin, length ``length`` before scaling."""
    lo, hi = p.n_waypoints
    if p.mission == "line":
        pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    elif p.mission == "polygon":
        n = int(rng.integers(lo, hi + 1))
        ang = np.sort(rng.uniform(0.0, 2 * math.pi, n))
        ang = np.linspace(0.0, 2 * math.pi, n, endpoint=False) * 0.5 + ang * 0.5  # spread
        rad = rng.uniform(0.7, 1.3, n)
        ring = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        pts = np.vstack([ring, ring[:1]]) - ring[0]
    elif p.mission == "zigzag":
        rows = max(2, int(rng.integers(lo, hi + 1)))
        spacing = rng.uniform(0.1, 0.4)
        pts = np.array(zigzag(rows, 1.0, spacing, 0.0))[:, :2]
    else:  # walk
        n = max(2, int(rng.integers(lo, hi + 1)))
        heading = np.cumsum(np.concatenate([[0.0], rng.uniform(-2.0, 2.0, n - 2)]))
        legs = rng.uniform(0.5, 1.5, n - 1)
        steps = np.column_stack([legs * np.cos(heading), legs * np.sin(heading)])
        pts = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    length = float(rng.uniform(*p.length_m))
    own = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    theta = rng.uniform(0.0, 2 * math.pi)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    return (pts * (length / own)) @ rot.T


def _formation(p: ScenarioParams, shape: np.ndarray) -> list[np.ndarray]:
    first = shape[1] - shape[0]
    perp = np.array([-first[1], first[0]]) / max(float(np.linalg.norm(first)), 1e-9)
    return [shape + k * p.formation_spacing_m * perp for k in range(p.n_vehicles)]


def _obstacles(p: ScenarioParams, routes: list[np.ndarray],
               rng: np.random.Generator) -> list[Obstacle]:
    pts = np.vstack(routes)
    lo, hi = pts.min(axis=0) - p.space_margin_m, pts.max(axis=0) + p.space_margin_m
    area = float(np.prod(np.maximum(hi - lo, 1e-9)))
    target, covered = p.obstacle_density * area, 0.0
    room = p.safety_distance_m + TRACKING_ALLOWANCE_M + WAYPOINT_ROOM_M
    legs = p.keep_clear == "legs" or (p.keep_clear == "auto" and p.mission != "line")
    out: list[Obstacle] = []
    draws = 0
    while covered < target and draws < MAX_DRAWS_PER_OBSTACLE * (len(out) + 1):
        draws += 1
        size = float(rng.uniform(*p.obstacle_size_m))
        centre = rng.uniform(lo, hi)
        circle = p.obstacle_kind == "circle" or (p.obstacle_kind == "mixed" and
                                                 rng.random() < 0.5)
        o: Obstacle
        if circle:
            o = Circle((float(centre[0]), float(centre[1])), size)
            o_area = math.pi * size * size
        else:
            o = Box((float(centre[0] - size), float(centre[1] - size)),
                    (float(centre[0] + size), float(centre[1] + size)))
            o_area = 4.0 * size * size
        if float(np.min(face_clearance(o, pts))) < room or any(_overlap(o, q) for q in out):
            continue
        if legs and any(float(np.min(polyline_clearance((o,), r))) < room + p.leg_room_m
                        for r in routes):
            continue
        out.append(o)
        covered += o_area
    return out


def _overlap(a: Obstacle, b: Obstacle) -> bool:
    (alo, ahi), (blo, bhi) = a.bounds(), b.bounds()
    return bool(np.all(alo < bhi) and np.all(blo < ahi))  # bounding boxes: conservative


def achieved_density(spec: MissionSpec, params: ScenarioParams | Mapping[str, Any]) -> float:
    """C_obst / C_space of a generated mission (≤ the asked density when the field stopped
    short)."""
    p = scenario_params(params)
    frame = MissionFrame(HOME_LAT_DEG, HOME_LON_DEG)
    pts = np.array([frame.to_local(w.lat_deg, w.lon_deg) for v in spec.vehicles
                    for w in v.waypoints])
    lo, hi = pts.min(axis=0) - p.space_margin_m, pts.max(axis=0) + p.space_margin_m
    total = 0.0
    for o in spec.obstacles:
        if o.kind == "circle":
            total += math.pi * o.radius_m ** 2
        else:
            q = np.array([frame.to_local(a, b) for a, b in o.vertices])
            total += float(np.prod(q.max(axis=0) - q.min(axis=0)))
    return total / float(np.prod(hi - lo))


def generate(params: ScenarioParams | Mapping[str, Any], seed: int, planner: str = "minacc",
             name: str = "", **mission_fields: Any) -> MissionSpec:
    """The mission of ``seed`` under ``params`` for ``planner``. ``mission_fields`` are extra
    ``MissionSpec`` fields (planner options such as ``allocation``, ``corridor_m``). Pure:
    the same arguments give the same (equal) MissionSpec. ValueError on bad parameters."""
    p = scenario_params(params)
    rng = np.random.default_rng(int(seed))
    shape = _shape(p, rng)
    routes = _formation(p, shape)
    obstacles = _obstacles(p, routes, rng)
    wind_from = float(rng.uniform(0.0, 360.0)) if p.wind_from_deg is None else p.wind_from_deg
    frame = MissionFrame(HOME_LAT_DEG, HOME_LON_DEG)

    def wp(x: float, y: float) -> WaypointSpec:
        lat, lon = frame.to_geo(x, y)
        return WaypointSpec(lat, lon, p.altitude_m)

    vehicles = tuple(VehicleMissionSpec(k + 1, tuple(wp(float(x), float(y)) for x, y in r))
                     for k, r in enumerate(routes))
    obs_specs = []
    for o in obstacles:
        if isinstance(o, Circle):
            lat, lon = frame.to_geo(*o.center_m)
            obs_specs.append(ObstacleSpec("circle", lat, lon, radius_m=o.radius_m))
        else:
            (x0, y0), (x1, y1) = o.min_m, o.max_m
            corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
            obs_specs.append(ObstacleSpec("box", vertices=tuple(frame.to_geo(x, y)
                                                                for x, y in corners)))
    return MissionSpec(name=name or f"{p.mission} seed {seed}", planner=planner,
                       v_max_m_s=p.v_max_m_s, a_max_m_s2=p.a_max_m_s2,
                       safety_distance_m=p.safety_distance_m, altitude_m=p.altitude_m,
                       finish=p.finish, setpoint_rate_hz=p.setpoint_rate_hz, vehicles=vehicles,
                       obstacles=tuple(obs_specs), dt_s=p.dt_s,
                       wind_speed_m_s=p.wind_speed_m_s, wind_from_deg=wind_from,
                       **mission_fields)
