"""Mission, plan-preview and execution schemas (the companion's mission body, plus sensors).

Coordinates are WGS-84 degrees; ``alt_m`` is metres above the take-off point (ArduPilot's
GLOBAL_RELATIVE_ALT frame). NaN and infinities are refused everywhere.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from companion.planning.scenario import PLANNERS

Lat = Annotated[float, Field(ge=-90.0, le=90.0, description="latitude, degrees")]
Lon = Annotated[float, Field(ge=-180.0, le=180.0, description="longitude, degrees")]
Planner = Literal[PLANNERS]  # type: ignore[valid-type]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class WaypointIn(Strict):
    lat: Lat
    lon: Lon
    alt_m: float = Field(ge=0.5, le=10000.0, description="m above take-off (see fence)")


class LatLon(Strict):
    lat: Lat
    lon: Lon


class LimitsIn(Strict):
    v_max_m_s: float = Field(3.0, gt=0.0, le=30.0)
    a_max_m_s2: float = Field(2.0, gt=0.0, le=20.0)


class VehiclePlanIn(Strict):
    sysid: int = Field(ge=1, le=255)
    waypoints: list[WaypointIn] = Field(min_length=1, max_length=500)


class CircleObstacle(Strict):
    kind: Literal["circle"]
    lat: Lat
    lon: Lon
    radius_m: float = Field(gt=0.0, le=5000.0)


class PolygonObstacle(Strict):
    kind: Literal["polygon"]
    vertices: list[LatLon] = Field(min_length=3, max_length=100)


Obstacle = Annotated[CircleObstacle | PolygonObstacle, Field(discriminator="kind")]


class SensorIn(Strict):
    """A ground sensor (thesis fig. 1.2) and the range of its radio."""

    name: str = Field("", max_length=64)
    lat: Lat
    lon: Lon
    range_m: float = Field(gt=0.0, le=10000.0)


class MissionIn(Strict):
    name: str = Field("mission", min_length=1, max_length=128)
    planner: Planner = "minsnap"
    limits: LimitsIn = LimitsIn()
    safety_distance_m: float = Field(1.0, ge=0.0, le=100.0)
    altitude_m: float = Field(10.0, ge=0.5, le=10000.0, description="take-off altitude, m")
    finish: Literal["hold", "land", "rtl"] = "rtl"
    setpoint_rate_hz: float = Field(10.0, gt=0.0, le=100.0)
    vehicles: list[VehiclePlanIn] = Field(min_length=1, max_length=20)
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=100)
    sensors: list[SensorIn] = Field(default_factory=list, max_length=200)


class MissionOut(BaseModel):
    id: int
    name: str
    state: str
    created_by: str
    created_at: datetime
    updated_at: datetime
    body: MissionIn

    @field_validator("created_at", "updated_at")
    @classmethod
    def _utc(cls, t: datetime) -> datetime:
        """SQLite drops the zone of the (UTC) times it stores; RFC 3339 and browsers need it."""
        return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


class PathPoint(BaseModel):
    t_s: float
    lat: float
    lon: float
    alt_m: float
    speed_m_s: float


class VehiclePlanOut(BaseModel):
    sysid: int
    duration_s: float
    length_m: float
    energy_wh: float
    mean_power_w: float
    path: list[PathPoint]


class PlanOut(BaseModel):
    planner: str
    status: str
    solve_time_s: float
    vehicles: list[VehiclePlanOut]


class ExecuteIn(Strict):
    via: Literal["auto", "companion", "mavlink"] = "auto"


class ExecutionOut(BaseModel):
    mission_id: int
    state: str
    via: str
    vehicles: list[dict]
    message: str = ""
