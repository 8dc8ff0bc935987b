"""GET /api/v1/health (public) and the vehicles' latest telemetry (token)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from companion.api.auth import TokenRequired
from companion.api.deps import ServiceDep
from companion.api.schemas import BatteryOut, HealthOut, VehicleOut
from companion.mission.collect import battery_wh

router = APIRouter(prefix="/api/v1", tags=["health", "vehicles"])


@router.get("/health", response_model=HealthOut)
async def health(service: ServiceDep) -> HealthOut:
    return HealthOut(
        status="ok",
        vehicles=[{"sysid": ap.sysid, "link": ap.link_name, "connected": ap.connected}
                  for ap in service.autopilots],  # type: ignore[misc]
        gcs_link=service.gcs_state(),  # type: ignore[arg-type]
        gcs_loss_action=service.settings.gcs_loss_action, speedup=service.settings.speedup,
        signing=service.router.gate.view())


@router.get("/vehicles", response_model=list[VehicleOut], dependencies=[TokenRequired])
async def vehicles(service: ServiceDep) -> list[dict]:
    return [ap.summary() for ap in service.autopilots]


@router.get("/vehicles/{sysid}", response_model=VehicleOut, dependencies=[TokenRequired])
async def vehicle(sysid: int, service: ServiceDep) -> dict:
    ap = service.autopilot(sysid)
    if ap is None:
        raise HTTPException(404, f"no vehicle with sysid {sysid}")
    return ap.summary()


@router.get("/vehicles/{sysid}/battery", response_model=BatteryOut,
            dependencies=[TokenRequired])
def battery(sysid: int, service: ServiceDep) -> BatteryOut:
    """Its pack as a collect mission counts it (blocking: reads BATT_CAPACITY)."""
    ap = service.autopilot(sysid)
    if ap is None:
        raise HTTPException(404, f"no vehicle with sysid {sysid}")
    mah = ap.read_param("BATT_CAPACITY") if ap.connected else None
    return BatteryOut(sysid=sysid, capacity_mah=mah, battery_wh=battery_wh(mah))
