"""Companion settings (pydantic-settings): CLI options override ECOSWARM_COMPANION_* variables.

Times are vehicle seconds (see companion.clock); ``speedup`` > 1 only against a SITL that runs
faster than real time, with the same value the SITL was given.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_STATE_DIR = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local/state")) / \
    "ecoswarm" / "companion"


class CompanionSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ECOSWARM_COMPANION_", frozen=True)

    autopilots: list[str] = Field(default_factory=lambda: ["tcp:127.0.0.1:5760"],
                                  description="autopilot URIs (tcp:, udp:, udpin:, serial:)")
    gcs: list[str] = Field(default_factory=list,
                           description="GCS URIs, e.g. udp:127.0.0.1:14550 (QGC, MAVProxy)")
    api_host: str = "127.0.0.1"
    api_port: int = Field(8100, ge=0, le=65535)
    state_dir: Path | None = DEFAULT_STATE_DIR
    # HTTP API bearer token: this, else the first line of api_token_file, else
    # <state_dir>/api_token (created 0600 on first start; see companion/api/auth.py)
    api_token: str = Field("", repr=False)
    api_token_file: Path | None = None
    speedup: float = Field(1.0, gt=0, le=100, description="SITL speed-up (vehicle/wall time)")
    setpoint_rate_hz: float = Field(25.0, ge=1, le=50,
                                    description="default stream rate (Algorithm 4: 25 Hz)")
    position_rate_hz: float = Field(25.0, ge=1, le=50, description="LOCAL_POSITION_NED rate")
    gcs_loss_action: Literal["rtl", "continue"] = "rtl"
    gcs_timeout_s: float = Field(5.0, gt=0, description="GCS heartbeat silence = link lost")
    link_timeout_s: float = Field(3.0, gt=0, description="autopilot heartbeat silence = lost")
    replan_deviation_m: float = Field(1.5, gt=0)
    replan_after_s: float = Field(1.0, ge=0, description="a deviation beyond "
                                  "replan_deviation_m must last this long (vehicle s)")
    max_replans: int = Field(5, ge=0)
    min_battery_pct: float = Field(30.0, ge=0, le=100)
    takeoff_timeout_s: float = Field(40.0, gt=0)
    signing_keys: Path | None = Field(None, description="MAVLink 2 key store shared with GCS "
                                      "and SITL (sysid<N>.key; `ecoswarm keys`); None: off")
