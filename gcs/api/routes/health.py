"""Health and the public page configuration."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from gcs.api.deps import HubDep, SettingsDep

router = APIRouter(tags=["health"])


class LinkOut(BaseModel):
    uri: str
    up: bool
    error: str | None


class HealthOut(BaseModel):
    status: str
    vehicles: int
    links: list[LinkOut]


class PageConfigOut(BaseModel):
    tile_url: str
    tile_attribution: str
    fence_ceiling_m: float
    fence_radius_m: float
    companion: bool


@router.get("/health", response_model=HealthOut)
async def health(hub: HubDep) -> HealthOut:
    links = [LinkOut(uri=k.uri, up=k.writable or k.connected.is_set(), error=k.error)
             for k in hub.links]
    return HealthOut(status="ok", vehicles=len(hub.vehicles), links=links)


@router.get("/config", response_model=PageConfigOut)
async def page_config(settings: SettingsDep) -> PageConfigOut:
    return PageConfigOut(tile_url=settings.tile_url, tile_attribution=settings.tile_attribution,
                         fence_ceiling_m=settings.fence_ceiling_m,
                         fence_radius_m=settings.fence_radius_m,
                         companion=bool(settings.companion_url))
