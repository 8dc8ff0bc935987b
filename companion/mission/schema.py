"""The operator-level mission as pydantic models: input (``MissionIn``) and plan output
(``PlanOut``), used by the companion's HTTP API and by the GCS (which re-exports them).

Coordinates are WGS-84 degrees; ``alt_m`` is metres above each vehicle's home (take-off point,
ArduPilot's GLOBAL_RELATIVE_ALT frame). NaN and infinities are refused everywhere (422 naming
the field), as are coordinates out of range. Bounds are chosen once, here:

- ``v_max_m_s`` ≤ 20 m/s: ArduCopter's WPNAV_SPEED range (20–2000 cm/s), and beyond what an
  F450 on its airframe file can hold level; ``a_max_m_s2`` ≤ 10 m/s²: ~45° tilt, about the
  thrust margin of that airframe (the planner's hard limits must be flyable).
- ``sysid`` 1–254: 0 is broadcast and 255 is the GCS by convention.
- altitudes 0.5–120 m above home: 120 m (400 ft) is the open-category ceiling; the GCS checks
  its (lower, configurable) fence ceiling on top.
- circle radius ≤ 5000 m: what the .plan importer accepts; larger keep-outs are a fence.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from companion.planner import (
    PLANNERS,
    MissionSpec,
    ObstacleSpec,
    VehicleMissionSpec,
    WaypointSpec,
)
from companion.planning.scenario import Clearance

Planner = Literal[PLANNERS]  # type: ignore[valid-type]  # one tuple names every planner
Finish = Literal["hold", "land", "rtl"]
Allocation = Literal["per_segment", "uniform", "thesis", "energy"]
Lat = Annotated[float, Field(ge=-90.0, le=90.0, description="latitude, degrees WGS-84")]
Lon = Annotated[float, Field(ge=-180.0, le=180.0, description="longitude, degrees WGS-84")]
Altitude = Annotated[float, Field(ge=0.5, le=120.0, description="m above home (take-off point)")]
V_MAX_M_S, A_MAX_M_S2 = 20.0, 10.0


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class LatLon(Strict):
    lat: Lat
    lon: Lon


class WaypointIn(LatLon):
    alt_m: Altitude | None = Field(None, description="above home (m); default: the mission's "
                                                     "altitude_m")


class CircleObstacle(Strict):
    kind: Literal["circle"]
    lat: Lat
    lon: Lon
    radius_m: float = Field(gt=0.0, le=5000.0)

    def to_spec(self) -> ObstacleSpec:
        return ObstacleSpec("circle", self.lat, self.lon, self.radius_m)


class PolygonObstacle(Strict):
    """Planned around as the axis-aligned box around its vertices (conservative)."""

    kind: Literal["polygon"]
    vertices: list[LatLon] = Field(min_length=3, max_length=100)

    def to_spec(self) -> ObstacleSpec:
        return ObstacleSpec("polygon", vertices=tuple((v.lat, v.lon) for v in self.vertices))


class BoxObstacle(Strict):
    """The axis-aligned box (mission frame) around two or more corners."""

    kind: Literal["box"]
    vertices: list[LatLon] = Field(min_length=2, max_length=100)

    def to_spec(self) -> ObstacleSpec:
        return ObstacleSpec("box", vertices=tuple((v.lat, v.lon) for v in self.vertices))


Obstacle = Annotated[CircleObstacle | PolygonObstacle | BoxObstacle, Field(discriminator="kind")]


class LimitsIn(Strict):
    v_max_m_s: float = Field(3.0, gt=0.0, le=V_MAX_M_S)
    a_max_m_s2: float = Field(2.0, gt=0.0, le=A_MAX_M_S2)


class VehiclePlanIn(Strict):
    sysid: int = Field(ge=1, le=254)
    waypoints: list[WaypointIn] = Field(min_length=1, max_length=500)


class SensorIn(Strict):
    """A ground sensor (thesis fig. 1.2) and the range of its radio; not planned around."""

    name: str = Field("", max_length=64)
    lat: Lat
    lon: Lon
    range_m: float = Field(gt=0.0, le=10000.0)


class MissionIn(Strict):
    """A mission: vehicles with GPS waypoints, obstacles, planner, limits, finish action."""

    name: str = Field("mission", min_length=1, max_length=128)
    planner: Planner = "minenergy"  # type: ignore[valid-type]
    limits: LimitsIn = LimitsIn()
    safety_distance_m: float = Field(1.0, ge=0.0, le=100.0,
                                     description="clearance from obstacles and, unless "
                                                 "separation_m is given, between vehicles")
    clearance: Clearance = Field(
        "continuous", description="what safety_distance_m means, for every planner alike: "
        "continuous (the whole trajectory, between samples included, keeps it from every "
        "obstacle surface) or samples (thesis eq. 7.8: every dt_s sample lies outside the "
        "obstacle grown by it, boxes face by face; the motion between samples is free)")
    separation_m: float | None = Field(None, ge=0.0, le=100.0,
                                       description="between vehicles (monitored in flight)")
    altitude_m: Altitude = Field(10.0, description="take-off altitude and default waypoint "
                                                   "altitude, m above home")
    finish: Finish = "rtl"
    setpoint_rate_hz: float | None = Field(
        None, ge=1.0, le=50.0, description="setpoint stream rate; default: the companion's "
                                           "setting (25 Hz, Algorithm 4)")
    allocation: Allocation = Field(
        "per_segment", description="polynomial planners: segment times from each segment's "
        "limits (per_segment), Algorithm 3 stretched to the limits (uniform), Algorithm 3 "
        "exactly as the thesis (thesis), or per_segment slowed to the least energy (energy)")
    corridor_m: float | None = Field(
        None, gt=0.0, le=100.0, description="stay within this distance of the polyline "
        "between consecutive waypoints (m); minenergy default 2, polynomial planners: none")
    waypoint_radius_m: float = Field(1.0, ge=0.0, le=50.0, description="minenergy: pass "
                                     "within this distance of each waypoint (0 = through it)")
    time_budget_s: float | None = Field(None, gt=0.0, le=7200.0,
                                        description="minenergy: the flight's longest duration")
    wind_speed_m_s: float = Field(0.0, ge=0.0, le=20.0, description="operator's wind "
                                  "estimate for the energy planner and estimates")
    wind_from_deg: float = Field(0.0, ge=0.0, le=360.0,
                                 description="where the wind blows from, degrees from north")
    dt_s: float = Field(0.5, ge=0.05, le=2.0, description="OPT*/IRRTOPT* time step; the "
                        "samples of clearance: samples, for every planner")
    auto_estimate: bool = Field(True, description="also estimate the same waypoints flown as "
                                "the autopilot's AUTO (in-process SITL, ~1 s per vehicle and "
                                "minute of flight): the plan's auto_energy_wh/auto_duration_s")
    vehicles: list[VehiclePlanIn] = Field(min_length=1, max_length=20)
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=100)
    sensors: list[SensorIn] = Field(default_factory=list, max_length=200)

    @field_validator("vehicles")
    @classmethod
    def _unique(cls, vs: list[VehiclePlanIn]) -> list[VehiclePlanIn]:
        ids = [v.sysid for v in vs]
        if len(set(ids)) != len(ids):
            raise ValueError("each sysid at most once")
        return vs

    def to_spec(self, default_rate_hz: float = 25.0) -> MissionSpec:
        """The planner's typed mission; fields of the same name are copied as they are."""
        vehicles = tuple(VehicleMissionSpec(v.sysid, tuple(
            WaypointSpec(w.lat, w.lon, w.alt_m if w.alt_m is not None else self.altitude_m)
            for w in v.waypoints)) for v in self.vehicles)
        same = {n: getattr(self, n) for n in spec_option_names()}
        return MissionSpec(**same, v_max_m_s=self.limits.v_max_m_s,
                           a_max_m_s2=self.limits.a_max_m_s2,
                           setpoint_rate_hz=self.setpoint_rate_hz or default_rate_hz,
                           vehicles=vehicles, obstacles=tuple(o.to_spec() for o in self.obstacles))


BUILT = frozenset({"vehicles", "obstacles", "setpoint_rate_hz", "limits", "sensors",
                   "auto_estimate"})  # auto_estimate: an output option, not the planner's


def spec_option_names() -> tuple[str, ...]:
    """MissionIn fields that MissionSpec holds under the same name (planner options)."""
    spec = {f.name for f in fields(MissionSpec)}
    return tuple(n for n in MissionIn.model_fields if n in spec and n not in BUILT)


# -- outputs ------------------------------------------------------------------------------------
class PathPoint(BaseModel):
    t_s: float
    lat: float
    lon: float
    alt_m: float = Field(description="above home, m")
    speed_m_s: float
    power_w: float | None = Field(None, description="estimated electrical power, W")


class PhaseOut(BaseModel):
    phase: str
    energy_wh: float
    duration_s: float


class VehiclePlanOut(BaseModel):
    sysid: int
    duration_s: float
    length_m: float
    energy_wh: float = Field(description="estimated electrical energy of the whole flight, "
                                         "arming to touchdown (digital twin), Wh")
    path_energy_wh: float | None = Field(None, description="the planned trajectory's part, Wh")
    phases: list[PhaseOut] = Field(default_factory=list, description="the parts the autopilot "
                                   "flies: take-off, landing or RTL, on the ground")
    cruise_speed_m_s: float | None = None
    auto_energy_wh: float | None = Field(None, description="the same waypoints flown as the "
                                         "autopilot's AUTO (ArduCopter WPNAV at these limits, "
                                         "take-off, the finish), estimated, Wh")
    auto_duration_s: float | None = Field(None, description="that AUTO flight's duration, "
                                          "arming to disarming (hold: to the last waypoint), s")
    mean_power_w: float
    path: list[PathPoint] = Field(default_factory=list)


class PlanOut(BaseModel):
    planner: str
    status: str
    solve_time_s: float = Field(description="wall time of the planning call, s")
    duration_s: float
    min_separation_m: float | None = Field(description="planned, between vehicles")
    min_clearance_m: float | None = Field(description="planned, from obstacles: the closest "
                                          "approach of the continuous path (m)")
    clearance: Clearance = Field("continuous", description="the semantics the final check "
                                 "applied (the mission's)")
    min_sample_clearance_m: float | None = Field(
        None, description="planned: smallest margin by which an obstacle could be grown as "
        "eq. 7.8 grows it with every dt_s sample still outside (m)")
    vehicles: list[VehiclePlanOut]
