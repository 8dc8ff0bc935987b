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

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from companion.planner import (
    MISSION_KINDS,
    PLANNERS,
    MissionSpec,
    ObstacleSpec,
    VehicleMissionSpec,
    WaypointSpec,
)
from companion.planning.scenario import Clearance
from ecoswarm_common.farm import FarmError, Sensor

Planner = Literal[PLANNERS]  # type: ignore[valid-type]  # one tuple names every planner
Finish = Literal["hold", "land", "rtl"]
Kind = Literal[MISSION_KINDS]  # type: ignore[valid-type]  # "waypoints" | "collect"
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
    waypoints: list[WaypointIn] = Field(
        default_factory=list, max_length=500, description="≥ 1 for a waypoint mission; a "
        "collect mission needs none (its start is the vehicle's position; a first waypoint "
        "stands for it when the vehicle's position is not known, e.g. a preview)")
    battery_wh: float | None = Field(None, gt=0.0, le=10_000.0, description="collect: usable "
                                     "battery energy (Wh); default: the vehicle's "
                                     "BATT_CAPACITY × its airframe's nominal voltage")


class SensorIn(Strict):
    """A ground sensor (thesis fig. 1.2) and the range of its radio; not planned around. A
    collect mission also needs its data (kB) and link rate (kB/s): the fields of
    ``ecoswarm_common.farm.Sensor`` (``to_sensor``), in the order of the SITL's farm file (the
    vehicles report each sensor's collected volume by that index)."""

    name: str = Field("", max_length=64)
    lat: Lat
    lon: Lon
    range_m: float = Field(gt=0.0, le=10000.0)
    data_kb: float | None = Field(None, gt=0.0, le=1e7, description="collect: data it holds")
    link_rate_kb_s: float | None = Field(None, gt=0.0, le=1e6,
                                         description="collect: upload rate in range")
    falloff: Literal["none", "linear"] = "none"
    edge_rate_fraction: float = Field(1.0, gt=0.0, le=1.0)

    @model_validator(mode="before")
    @classmethod
    def _range_named(cls, raw: object) -> object:
        """A range ≤ 0 is refused naming the sensor (the field check would name its index)."""
        if isinstance(raw, dict):
            r = raw.get("range_m")
            if isinstance(r, (int, float)) and not isinstance(r, bool) and r <= 0.0:
                raise ValueError(f"sensor {raw.get('name') or '(unnamed)'!r}: range_m {r!r} "
                                 "must be > 0")
        return raw

    def label(self, index: int) -> str:
        """Its name, or ``S<index + 1>`` when unnamed."""
        return self.name or f"S{index + 1}"

    def to_sensor(self, index: int) -> Sensor:
        """The one sensor definition; FarmError names the sensor and the field."""
        if self.data_kb is None or self.link_rate_kb_s is None:
            raise FarmError("a collect mission needs data_kb and link_rate_kb_s",
                            self.label(index), "data_kb" if self.data_kb is None
                            else "link_rate_kb_s")
        return Sensor(self.label(index), self.lat, self.lon, self.range_m, self.data_kb,
                      self.link_rate_kb_s, self.falloff, self.edge_rate_fraction)


class MemberIn(Strict):
    """Collect, one companion per vehicle: this vehicle's share of the formation's mission,
    as the GCS coordinator assigned it (``gcs/members.py``). The mission's one vehicle flies at
    ``altitude_m + layer × separation`` and visits ``sensors`` (indices into ``sensors``)
    in that order; the others' sensors are in the mission too (reports are by farm index)."""

    layer: int = Field(ge=0, le=19, description="its altitude layer in the formation")
    sensors: list[int] = Field(max_length=200, description="its sensors (indices into the "
                               "mission's sensors), in visiting order")


def _field_error(loc: tuple, message: str, value: object) -> ValidationError:
    """A validation error located at ``loc`` (raised from a model validator, whose own errors
    would only name the body): the 422's ``loc`` names the field."""
    return ValidationError.from_exception_data("MissionIn", [InitErrorDetails(
        type=PydanticCustomError("value_error", message), loc=loc, input=value)])


class MissionIn(Strict):
    """A mission: vehicles with GPS waypoints, obstacles, planner, limits, finish action."""

    name: str = Field("mission", min_length=1, max_length=128)
    kind: Kind = Field("waypoints", description="waypoints: fly each vehicle's waypoints; "  # type: ignore[valid-type]
                       "collect: collect the sensors' data (companion.mission.collect)")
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
    reserve_pct: float = Field(20.0, ge=0.0, lt=100.0, description="collect: battery each "
                               "vehicle must still hold on landing, % of its battery")
    member: MemberIn | None = Field(None, description="collect, one companion per vehicle: "
                                    "the one vehicle's share of the formation's mission")

    @model_validator(mode="after")
    def _kind_needs(self) -> MissionIn:
        if self.kind == "waypoints":
            for i, v in enumerate(self.vehicles):
                if not v.waypoints:
                    raise _field_error(("vehicles", i, "waypoints"), "a waypoint mission needs "
                                       f"≥ 1 waypoint for sysid {v.sysid}", v.waypoints)
            return self
        if not self.sensors:
            raise ValueError("sensors: a collect mission needs ≥ 1 sensor")
        names: set[str] = set()
        for i, s in enumerate(self.sensors):
            try:
                s.to_sensor(i)
            except FarmError as exc:
                raise ValueError(f"sensors[{i}]: {exc}") from None
            if s.label(i) in names:
                raise ValueError(f"sensors[{i}]: sensor {s.label(i)!r}: name used twice")
            names.add(s.label(i))
        if self.member is not None:
            self._member_fits(self.member)
        return self

    def _member_fits(self, m: MemberIn) -> None:
        if len(self.vehicles) != 1:
            raise _field_error(("member",), "a member's share is for a mission of one "
                               f"vehicle, not {len(self.vehicles)}", len(self.vehicles))
        for n, i in enumerate(m.sensors):
            if not 0 <= i < len(self.sensors):
                raise _field_error(("member", "sensors", n), f"sensor index {i} is not in "
                                   f"the mission's {len(self.sensors)} sensors", i)
        if len(set(m.sensors)) != len(m.sensors):
            raise _field_error(("member", "sensors"), "a sensor listed twice", m.sensors)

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
            for w in v.waypoints), v.battery_wh) for v in self.vehicles)
        same = {n: getattr(self, n) for n in spec_option_names()}
        sensors = tuple(s.to_sensor(i) for i, s in enumerate(self.sensors)) \
            if self.kind == "collect" else ()
        return MissionSpec(**same, v_max_m_s=self.limits.v_max_m_s,
                           a_max_m_s2=self.limits.a_max_m_s2,
                           setpoint_rate_hz=self.setpoint_rate_hz or default_rate_hz,
                           vehicles=vehicles, obstacles=tuple(o.to_spec() for o in self.obstacles),
                           sensors=sensors, reserve_fraction=self.reserve_pct / 100.0,
                           member_layer=self.member.layer if self.member else None,
                           member_sensors=tuple(self.member.sensors) if self.member else ())


BUILT = frozenset({"vehicles", "obstacles", "setpoint_rate_hz", "limits", "sensors",
                   "auto_estimate", "reserve_pct", "member"})  # auto_estimate: an output option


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


class VisitOut(BaseModel):
    """Collect: one sensor on a vehicle's route (its assignment), in visiting order."""

    sensor: str
    index: int = Field(description="the sensor's place in the mission's (and farm file's) list")
    lat: float = Field(description="where the vehicle passes, degrees")
    lon: float
    dwell_s: float = Field(description="stop there this long (0: passes without stopping)")
    expected_kb: float
    arrive_s: float = Field(description="on the trajectory's clock (after take-off), s")
    leave_s: float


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
    visits: list[VisitOut] = Field(default_factory=list, description="collect: the sensors "
                                   "this vehicle collects, in visiting order")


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
