"""Vehicles: latest telemetry and commands (arm, disarm, take-off, mode, RTL, land, go-to)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path
from fastapi.concurrency import run_in_threadpool

from gcs.api.deps import CommanderDep, HubDep, OperatorUser, SessionsDep, SettingsDep, ViewerUser
from gcs.audit import record
from gcs.core.errors import GcsError, InvalidField, NotFound
from gcs.schemas.vehicle import CommandIn, CommandOut, VehicleOut

router = APIRouter(prefix="/vehicles", tags=["vehicles"])
SysId = Annotated[int, Path(ge=1, le=255)]


@router.get("", response_model=list[VehicleOut])
async def list_vehicles(_: ViewerUser, hub: HubDep) -> list[dict]:
    return [hub.vehicles[s].snapshot() for s in sorted(hub.vehicles)]


@router.get("/{sysid}", response_model=VehicleOut)
async def get_vehicle(sysid: SysId, _: ViewerUser, hub: HubDep) -> dict:
    if sysid not in hub.vehicles:
        raise NotFound(f"no vehicle with sysid {sysid} has been heard", field="sysid")
    return hub.vehicles[sysid].snapshot()


@router.post("/{sysid}/commands", response_model=CommandOut)
async def command(sysid: SysId, body: Annotated[CommandIn, Body(discriminator="kind")],
                  user: OperatorUser, cmd: CommanderDep, settings: SettingsDep,
                  sessions: SessionsDep) -> CommandOut:
    alt = getattr(body, "alt_m", None)
    detail = body.model_dump()
    try:
        if alt is not None and alt > settings.fence_ceiling_m:
            raise InvalidField(f"alt_m {alt:g} m is above the fence ceiling "
                               f"{settings.fence_ceiling_m:g} m", field="alt_m")
        match body.kind:
            case "arm" | "disarm":
                result = await cmd.arm(sysid, body.kind == "arm", body.force)  # type: ignore[union-attr]
            case "takeoff":
                result = await cmd.takeoff(sysid, body.alt_m)  # type: ignore[union-attr]
            case "mode":
                result = await cmd.set_mode(sysid, body.mode)  # type: ignore[union-attr]
            case "rtl":
                result = await cmd.set_mode(sysid, "RTL")
            case "land":
                result = await cmd.set_mode(sysid, "LAND")
            case _:
                result = await cmd.goto(sysid, body.lat, body.lon, body.alt_m)  # type: ignore[union-attr]
    except GcsError as exc:
        await run_in_threadpool(record, sessions, user.username, f"command.{body.kind}",
                                f"vehicle {sysid}", detail, exc.cause, exc.message)
        raise
    await run_in_threadpool(record, sessions, user.username, f"command.{body.kind}",
                            f"vehicle {sysid}", detail, "ok", result)
    return CommandOut(sysid=sysid, kind=body.kind, result=result)
