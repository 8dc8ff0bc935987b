"""HTTP input and output schemas (pydantic), separate on purpose; units in the field names.

Altitudes ``alt_m`` are above each vehicle's home (take-off point). NaN and infinities are
refused everywhere (422 naming the field), as are coordinates out of range.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from companion.planner import (
    PLANNERS,
    MissionSpec,
    ObstacleSpec,
    VehicleMissionSpec,
    WaypointSpec,
)

Planner = Literal[PLANNERS]  # type: ignore[valid-type]
STRICT = ConfigDict(allow_inf_nan=False, extra="forbid")


class LatLonIn(BaseModel):
    model_config = STRICT
    lat: float = Field(ge=-90, le=90, description="latitude, degrees WGS-84")
    lon: float = Field(ge=-180, le=180, description="longitude, degrees WGS-84")


class WaypointIn(LatLonIn):
    alt_m: float | None = Field(None, ge=0.5, le=120,
                                description="above home (m); default: the mission's altitude_m")


class ObstacleIn(BaseModel):
    model_config = STRICT
    kind: Literal["circle", "polygon", "box"]
    lat: float | None = Field(None, ge=-90, le=90)
    lon: float | None = Field(None, ge=-180, le=180)
    radius_m: float | None = Field(None, gt=0, le=10_000)
    vertices: list[LatLonIn] = Field(default_factory=list)

    @model_validator(mode="after")
    def _shape(self) -> ObstacleIn:
        if self.kind == "circle":
            if self.lat is None or self.lon is None or self.radius_m is None:
                raise ValueError("a circle needs lat, lon and radius_m")
        elif len(self.vertices) < (3 if self.kind == "polygon" else 2):
            raise ValueError(f"a {self.kind} needs at least "
                             f"{3 if self.kind == 'polygon' else 2} vertices")
        return self

    def to_spec(self) -> ObstacleSpec:
        if self.kind == "circle":
            return ObstacleSpec("circle", float(self.lat), float(self.lon),  # type: ignore
                                float(self.radius_m))  # type: ignore[arg-type]
        return ObstacleSpec(self.kind, vertices=tuple((v.lat, v.lon) for v in self.vertices))


class LimitsIn(BaseModel):
    model_config = STRICT
    v_max_m_s: float = Field(gt=0, le=20)
    a_max_m_s2: float = Field(gt=0, le=10)


class VehicleIn(BaseModel):
    model_config = STRICT
    sysid: int = Field(ge=1, le=254)
    waypoints: list[WaypointIn] = Field(min_length=1)


class MissionIn(BaseModel):
    """A mission: vehicles with GPS waypoints, obstacles, planner, limits, finish action."""

    model_config = STRICT
    name: str = Field("mission", max_length=100)
    planner: Planner = "minsnap"  # type: ignore[valid-type]
    limits: LimitsIn
    safety_distance_m: float = Field(1.0, ge=0, le=100,
                                     description="clearance from obstacles and, unless "
                                                 "separation_m is given, between vehicles")
    separation_m: float | None = Field(None, ge=0, le=100)
    altitude_m: float = Field(3.0, ge=0.5, le=120, description="take-off/flight altitude")
    finish: Literal["hold", "land", "rtl"] = "hold"
    setpoint_rate_hz: float | None = Field(
        None, ge=1, le=50, description="setpoint stream rate; default: the companion's "
                                       "setting (25 Hz, Algorithm 4)")
    allocation: Literal["uniform", "per_segment"] = "per_segment"
    dt_s: float = Field(0.5, ge=0.05, le=2.0, description="OPT*/IRRTOPT* time step")
    vehicles: list[VehicleIn] = Field(min_length=1)
    obstacles: list[ObstacleIn] = Field(default_factory=list)

    @model_validator(mode="after")
    def _unique(self) -> MissionIn:
        ids = [v.sysid for v in self.vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError("vehicles: each sysid at most once")
        return self

    def to_spec(self, default_rate_hz: float = 25.0) -> MissionSpec:
        vehicles = tuple(VehicleMissionSpec(v.sysid, tuple(
            WaypointSpec(w.lat, w.lon, w.alt_m if w.alt_m is not None else self.altitude_m)
            for w in v.waypoints)) for v in self.vehicles)
        return MissionSpec(self.name, self.planner, self.limits.v_max_m_s,
                           self.limits.a_max_m_s2, self.safety_distance_m, self.altitude_m,
                           self.finish, self.setpoint_rate_hz or default_rate_hz, vehicles,
                           tuple(o.to_spec() for o in self.obstacles), self.separation_m,
                           self.allocation, self.dt_s)


# -- outputs -------------------------------------------------------------------------------------
class PathPointOut(BaseModel):
    t_s: float
    lat: float
    lon: float
    alt_m: float
    speed_m_s: float


class VehiclePlanOut(BaseModel):
    sysid: int
    duration_s: float
    length_m: float
    energy_wh: float = Field(description="estimated electrical energy (digital twin), Wh")
    mean_power_w: float
    path: list[PathPointOut] = Field(default_factory=list)


class PlanOut(BaseModel):
    duration_s: float
    min_separation_m: float | None
    min_clearance_m: float | None
    vehicles: list[VehiclePlanOut]


class MissionOut(BaseModel):
    id: str
    name: str
    state: Literal["planned", "flying", "paused", "done", "aborted", "failed"]
    reason: str | None = None
    phase: str | None = None
    progress: float = Field(0.0, ge=0, le=1)
    tracking_rms_m: float | None = None
    tracking_max_m: float | None = None
    tracking_rms_unstalled_m: float | None = Field(
        None, description="RMS without samples within 1 s of a streamer stall (diagnostic)")
    streamer_stalls: int = Field(0, description="ticks the streamer woke > 2 periods late")
    min_separation_m: float | None = None
    min_clearance_m: float | None = None
    replans: int = 0
    previous_state: str | None = None
    vehicles: list[VehiclePlanOut]
    measured: dict = Field(default_factory=dict,
                           description="per sysid: energy_wh (BATTERY_STATUS), "
                                       "energy_integrated_wh (∫V·I), duration_s, tracking")
    events: list[str] = Field(default_factory=list)
    created_at: float
    updated_at: float


class VehicleLinkOut(BaseModel):
    sysid: int | None
    link: str
    connected: bool


class HealthOut(BaseModel):
    status: Literal["ok"]
    vehicles: list[VehicleLinkOut]
    gcs_link: Literal["none", "waiting", "connected", "lost"]
    gcs_loss_action: Literal["rtl", "continue"]
    speedup: float
    # per keyed sysid: {"fingerprint": "1a2b3c4d", "rejected": {"unsigned": 0, ...}}
    signing: dict[str, dict] = {}


class VehicleOut(BaseModel):
    sysid: int | None
    link: str
    connected: bool
    mode: str | None
    armed: bool
    landed: bool | None
    lat: float | None
    lon: float | None
    alt_rel_m: float | None
    alt_amsl_m: float | None
    heading_deg: float | None
    ned_m: list[float] | None
    velocity_ned_m_s: list[float] | None
    battery_v: float | None
    battery_a: float | None
    battery_pct: int | None
    energy_wh: float | None
    gps_fix: int | None
    last_text: str | None
