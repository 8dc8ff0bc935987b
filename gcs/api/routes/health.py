"""Health and the public page configuration."""

from __future__ import annotations

from datetime import datetime

from fastapi import APIRouter, Request
from pydantic import BaseModel

from gcs.api.deps import HubDep, SettingsDep

router = APIRouter(tags=["health"])


class LinkOut(BaseModel):
    uri: str
    up: bool
    error: str | None


class TlsOut(BaseModel):
    """The served certificate, for a client to compare with what it pinned (gcs/tls.py)."""

    fingerprint_sha256: str  # of the DER certificate, "AB:CD:…"
    self_signed: bool
    not_after_utc: datetime


class HealthOut(BaseModel):
    status: str
    vehicles: int
    links: list[LinkOut]
    tls: TlsOut | None  # None: plain HTTP


class PageConfigOut(BaseModel):
    tile_url: str
    tile_attribution: str
    fence_ceiling_m: float
    fence_radius_m: float
    companion: bool


@router.get("/health", response_model=HealthOut)
async def health(hub: HubDep, request: Request) -> HealthOut:
    links = [LinkOut(uri=k.uri, up=k.writable or k.connected.is_set(), error=k.error)
             for k in hub.links]
    tls = request.app.state.tls
    return HealthOut(status="ok", vehicles=len(hub.vehicles), links=links,
                     tls=tls and TlsOut(fingerprint_sha256=tls.fingerprint_sha256,
                                        self_signed=tls.self_signed,
                                        not_after_utc=tls.not_after_utc))


@router.get("/config", response_model=PageConfigOut)
async def page_config(settings: SettingsDep) -> PageConfigOut:
    return PageConfigOut(tile_url=settings.tile_url, tile_attribution=settings.tile_attribution,
                         fence_ceiling_m=settings.fence_ceiling_m,
                         fence_radius_m=settings.fence_radius_m,
                         companion=bool(settings.companion_url))
