"""The farm's collection progress: every sensor's collected and remaining volume, by vehicle.

Folded from the vehicles' NAMED_VALUE_FLOAT reports (``SD_i``, ``SC_i``, ``SV_i``; see
docs/sitl.md "Farm"); each vehicle's own view is in its snapshot's ``sensors``. With one
companion per vehicle each sensor also says whose share it is now (``assigned_sysid``,
gcs.members: it changes at a handoff).
"""

from __future__ import annotations

from fastapi import APIRouter

from companion.farm_schema import FarmProgressOut
from ecoswarm_common.sensor_report import farm_progress
from gcs.api.deps import ExecutorDep, HubDep, ViewerUser

router = APIRouter(prefix="/farm", tags=["farm"])


@router.get("/progress", response_model=FarmProgressOut)
async def progress(_: ViewerUser, hub: HubDep, ex: ExecutorDep) -> dict:
    out = farm_progress({s: v.sensors for s, v in hub.vehicles.items()})
    shares = ex.member_shares()
    for row in out["sensors"]:
        row["assigned_sysid"] = shares.get(row["index"])
    return out
