"""GET /api/v1/farm/progress (token): the farm's collection over this companion's vehicles."""

from __future__ import annotations

from fastapi import APIRouter

from companion.api.auth import TokenRequired
from companion.api.deps import ServiceDep
from companion.farm_schema import FarmProgressOut
from ecoswarm_common.sensor_report import farm_progress

router = APIRouter(prefix="/api/v1", tags=["farm"], dependencies=[TokenRequired])


@router.get("/farm/progress", response_model=FarmProgressOut)
async def progress(service: ServiceDep) -> dict:
    return farm_progress({ap.sysid: ap.sensors for ap in service.autopilots
                          if ap.sysid is not None})
