"""The farm's collection progress: every sensor's collected and remaining volume, by vehicle.

Folded from the vehicles' NAMED_VALUE_FLOAT reports (``SD_i``, ``SC_i``, ``SV_i``; see
docs/sitl.md "Farm"); each vehicle's own view is in its snapshot's ``sensors``.
"""

from __future__ import annotations

from fastapi import APIRouter

from companion.farm_schema import FarmProgressOut
from ecoswarm_common.sensor_report import farm_progress
from gcs.api.deps import HubDep, ViewerUser

router = APIRouter(prefix="/farm", tags=["farm"])


@router.get("/progress", response_model=FarmProgressOut)
async def progress(_: ViewerUser, hub: HubDep) -> dict:
    return farm_progress({s: v.sensors for s, v in hub.vehicles.items()})
