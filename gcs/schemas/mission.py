"""Mission, plan-preview and execution schemas.

The mission itself (``MissionIn`` and its parts, ``PlanOut``) is the companion's contract,
``companion.mission.schema``, re-exported here under the names the GCS's OpenAPI has always
used: what the GCS stores, previews and forwards is exactly what the companion plans. The GCS
adds its stored-mission and execution views.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from pydantic import BaseModel, field_validator

from companion.mission.schema import (
    BoxObstacle,
    CircleObstacle,
    Lat,
    LatLon,
    LimitsIn,
    Lon,
    MissionIn,
    Obstacle,
    PathPoint,
    PlanOut,
    PolygonObstacle,
    SensorIn,
    Strict,
    VehiclePlanIn,
    VehiclePlanOut,
    WaypointIn,
)

__all__ = ["BoxObstacle", "CircleObstacle", "ExecuteIn", "ExecutionOut", "Lat", "LatLon",
           "LimitsIn", "Lon", "MissionIn", "MissionOut", "Obstacle", "PathPoint", "PlanOut",
           "PolygonObstacle", "SensorIn", "VehiclePlanIn", "VehiclePlanOut", "WaypointIn"]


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


class ExecuteIn(Strict):
    via: Literal["auto", "companion", "mavlink"] = "auto"


class ExecutionOut(BaseModel):
    mission_id: int
    state: str
    via: str
    vehicles: list[dict]
    message: str = ""
