"""Recorded flights: list, download the .tlog, replay track for the map, storage used."""

from __future__ import annotations

import dataclasses
from pathlib import Path as FsPath
from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel
from sqlalchemy import select

from gcs.api.deps import SessionDep, ViewerUser
from gcs.core.errors import NotFound
from gcs.db.models import Flight
from gcs.tlog import read_track

router = APIRouter(prefix="/flights", tags=["flights"])
FlightId = Annotated[int, Path(ge=1, le=2**31 - 1)]


class FlightOut(BaseModel):
    id: int
    sysid: int
    started_at: str
    ended_at: str | None
    frames: int
    bytes: int
    end_reason: str | None = None  # disarmed, gcs stopped, interrupted: … (gcs.db.recovery)


def _row(session, flight_id: int, request: Request) -> Flight:  # noqa: ANN001
    row = session.get(Flight, flight_id)
    if row is None or not FsPath(row.path).exists():
        raise NotFound(f"no flight {flight_id}", field="id")
    request.app.state.recorder.flush(row.path)  # still recording: make what we have readable
    return row


class StorageOut(BaseModel):
    """The flight logs on disk (gcs.recorder.TlogUsage), bytes as written."""

    bytes: int
    peak_bytes: int  # the largest total since the GCS started
    files: int
    open_files: int
    budget_bytes: int | None  # tlog_max_total_mb; None: no limit
    deleted_files: int  # by retention since the GCS started
    budget_short: int  # retention passes where the open logs alone could exceed the budget
    last_error: str | None = None  # the recorder's last file or database error


@router.get("", response_model=list[FlightOut])
def list_flights(_: ViewerUser, session: SessionDep) -> list[FlightOut]:
    out = []
    for f in session.scalars(select(Flight).order_by(Flight.id.desc())):
        p = FsPath(f.path)
        out.append(FlightOut(id=f.id, sysid=f.sysid, started_at=f.started_at.isoformat(),
                             ended_at=f.ended_at.isoformat() if f.ended_at else None,
                             frames=f.frames, bytes=p.stat().st_size if p.exists() else 0,
                             end_reason=f.end_reason))
    return out


@router.get("/storage", response_model=StorageOut)
def storage(_: ViewerUser, request: Request) -> StorageOut:
    return StorageOut(**dataclasses.asdict(request.app.state.recorder.usage()))


@router.get("/{flight_id}/tlog", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download_tlog(flight_id: FlightId, _: ViewerUser, session: SessionDep,
                  request: Request) -> FileResponse:
    row = _row(session, flight_id, request)
    return FileResponse(row.path, media_type="application/octet-stream",
                        filename=FsPath(row.path).name)


@router.get("/{flight_id}/track")
def replay_track(flight_id: FlightId, _: ViewerUser, session: SessionDep,
                 request: Request) -> dict:
    row = _row(session, flight_id, request)
    return {"id": row.id, "sysid": row.sysid,
            "points": read_track(FsPath(row.path).read_bytes(), row.sysid)}
