"""Import of QGC .plan and QGC WPL 110 .waypoints files (as JSON-wrapped text).

``POST /files/parse`` returns what a file holds (waypoints, obstacles, warnings) without
saving, so the page can merge a geofence-only file into the mission being edited;
``POST /missions/import`` creates a mission from a file, all or nothing.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from gcs.api.deps import OperatorUser, SessionDep, SettingsDep, ViewerUser
from gcs.api.routes.missions import to_out
from gcs.core.errors import InvalidField
from gcs.db.models import AuditEntry, Mission
from gcs.missions.imported import mission_from_file
from gcs.missions.plan_file import parse_plan
from gcs.missions.validate import check_mission
from gcs.missions.waypoints_file import parse_waypoints
from gcs.schemas.mission import MissionOut

router = APIRouter(tags=["files"])


class FileIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    filename: str = Field("", max_length=256)
    format: Literal["plan", "waypoints"] | None = None  # default: from the filename/content
    content: str = Field(max_length=4_000_000)
    drop_unsupported: bool = False  # leave out items that cannot be flown (listed in warnings)
    sysid: int = Field(1, ge=1, le=254)
    name: str | None = Field(None, min_length=1, max_length=128)


class ParsedOut(BaseModel):
    format: str
    waypoints: list[dict]
    obstacles: list[dict]
    altitude_m: float | None
    speed_m_s: float | None = None
    finish: str
    home: list[float] | None
    warnings: list[str]


def _parse(f: FileIn) -> tuple[str, dict]:
    fmt = f.format
    if fmt is None:
        if f.filename.lower().endswith(".plan") or f.content.lstrip().startswith("{"):
            fmt = "plan"
        else:
            fmt = "waypoints"
    parsed = parse_plan(f.content, f.drop_unsupported) if fmt == "plan" else \
        parse_waypoints(f.content, f.drop_unsupported)
    return fmt, parsed


@router.post("/files/parse", response_model=ParsedOut)
def parse_file(f: FileIn, _: ViewerUser) -> ParsedOut:
    fmt, p = _parse(f)
    return ParsedOut(format=fmt, waypoints=p["waypoints"], obstacles=p["obstacles"],
                     altitude_m=p["altitude_m"], speed_m_s=p["speed_m_s"],
                     finish=p["finish"],
                     home=list(p["home"]) if p["home"] else None, warnings=p["warnings"])


@router.post("/missions/import", response_model=MissionOut, status_code=201)
def import_mission(f: FileIn, user: OperatorUser, session: SessionDep,
                   settings: SettingsDep) -> MissionOut:
    _, p = _parse(f)
    if not p["waypoints"]:
        raise InvalidField("the file has no waypoint to fly (only a fence or rally points?)",
                           field="content")
    stem = (f.filename.rsplit(".", 1)[0] if f.filename else "imported")[:128] or "m"
    body = mission_from_file(p, f.name or p["options"].get("name") or stem, f.sysid)
    check_mission(body, settings)
    row = Mission(name=body.name, body=body.model_dump(mode="json"), created_by=user.username)
    session.add(row)
    session.flush()
    session.add(AuditEntry(username=user.username, action="mission.import",
                           target=f"mission {row.id}",
                           detail={"filename": f.filename, "warnings": p["warnings"]}))
    session.commit()
    return to_out(row)
