"""HTTP schemas of the companion API (pydantic); units in the field names.

The mission contract (``MissionIn``, obstacles, ``PlanOut``) is ``companion.mission.schema``,
shared with the GCS; this module adds the companion's own outputs (mission record, health,
vehicles). NaN and infinities are refused everywhere (422 naming the field).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from companion.farm_schema import SensorOut
from companion.mission.schema import (
    BoxObstacle,
    CircleObstacle,
    LatLon,
    LimitsIn,
    MissionIn,
    Obstacle,
    PathPoint,
    PlanOut,
    PolygonObstacle,
    VehiclePlanIn,
    VehiclePlanOut,
    WaypointIn,
)

ObstacleIn = Obstacle  # an obstacle added in flight: the mission's obstacle union
__all__ = ["BoxObstacle", "CircleObstacle", "LatLon", "LimitsIn", "MissionIn", "Obstacle",
           "ObstacleIn", "PathPoint", "PlanOut", "PolygonObstacle", "VehiclePlanIn",
           "VehiclePlanOut", "WaypointIn"]


class AssignmentIn(BaseModel):
    """A running collect mission's new assignment (one companion per vehicle: the GCS's
    handoff): the sensors (farm indices) this vehicle now collects, in the GCS's order."""

    model_config = {"extra": "forbid"}
    sensors: list[int] = Field(max_length=200)


class FarmShareIn(BaseModel):
    """The farm's progress as the GCS folds every member's reports: kB each sensor still
    holds, by farm index (``GET /farm/progress``'s remaining_kb)."""

    model_config = {"extra": "forbid", "allow_inf_nan": False}
    remaining_kb: dict[int, float] = Field(max_length=200)


class BatteryOut(BaseModel):
    sysid: int
    capacity_mah: float | None = Field(description="its BATT_CAPACITY (None: not read)")
    battery_wh: float = Field(description="× its airframe's cells × 3.7 V (collect missions)")


# -- outputs -------------------------------------------------------------------------------------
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
    sensors: list[SensorOut] = []  # farm collection reports (docs/sitl.md "Farm")
