"""Vehicle telemetry and command schemas."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from companion.farm_schema import SensorOut
from gcs.schemas.mission import Lat, Lon

FLIGHT_MODES = ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "GUIDED", "AUTO", "RTL", "LAND",
                "BRAKE")


class VehicleOut(BaseModel):
    sysid: int
    link: str
    connected: bool
    last_seen_s: float | None
    mode: str
    armed: bool
    system_status: str
    lat: float | None
    lon: float | None
    alt_amsl_m: float | None
    relative_alt_m: float | None
    heading_deg: float | None
    ground_speed_m_s: float | None
    climb_m_s: float | None
    battery_v: float | None
    battery_a: float | None
    battery_pct: float | None
    energy_used_wh: float
    power_w: float | None
    gps_fix: int
    gps_satellites: int | None
    mission_seq: int | None
    mission_count: int | None
    landed_state: int | None
    time_boot_ms: int | None = None  # vehicle clock of the last position (simulated in SITL)
    home: dict | None
    messages: list[str]
    alert_id: int = 0
    alert: str | None = None
    # MAVLink signing: {"enabled": bool, "fingerprint": "1a2b3c4d" | None,
    #                   "rejected": {"unsigned": n, "bad_signature": n, "replay": n}}
    signing: dict | None = None
    sensors: list[SensorOut] = []  # farm collection reports (NAMED_VALUE_FLOAT SD_/SC_/SV_i)


class _Cmd(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ArmIn(_Cmd):
    kind: Literal["arm"]
    force: bool = False


class DisarmIn(_Cmd):
    kind: Literal["disarm"]
    force: bool = False


class TakeoffIn(_Cmd):
    kind: Literal["takeoff"]
    alt_m: float = Field(10.0, ge=0.5, le=10000.0)


class ModeIn(_Cmd):
    kind: Literal["mode"]
    mode: Literal[FLIGHT_MODES]  # type: ignore[valid-type]


class RtlIn(_Cmd):
    kind: Literal["rtl"]


class LandIn(_Cmd):
    kind: Literal["land"]


class GotoIn(_Cmd):
    kind: Literal["goto"]
    lat: Lat
    lon: Lon
    alt_m: float = Field(ge=0.5, le=10000.0)


CommandIn = ArmIn | DisarmIn | TakeoffIn | ModeIn | RtlIn | LandIn | GotoIn


class CommandOut(BaseModel):
    sysid: int
    kind: str
    result: str
    message: str = ""
