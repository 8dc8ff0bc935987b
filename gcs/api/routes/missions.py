"""Missions: create, list, read, edit, delete; export as .plan, .waypoints, KML."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Response
from sqlalchemy import select

from gcs.api.deps import HubDep, OperatorUser, SessionDep, SettingsDep, ViewerUser
from gcs.core.errors import InvalidField, NotFound, PlanFailed
from gcs.db.models import AuditEntry, Mission
from gcs.missions.kml import export_kml
from gcs.missions.plan_file import export_plan
from gcs.missions.validate import check_mission
from gcs.missions.waypoints_file import export_waypoints
from gcs.planning import preview
from gcs.schemas.mission import MissionIn, MissionOut

router = APIRouter(prefix="/missions", tags=["missions"])
MissionId = Annotated[int, Path(ge=1, le=2**31 - 1)]


def to_out(m: Mission) -> MissionOut:
    return MissionOut(id=m.id, name=m.name, state=m.state, created_by=m.created_by,
                      created_at=m.created_at, updated_at=m.updated_at,
                      body=MissionIn.model_validate(m.body))


def get_row(session, mission_id: int) -> Mission:  # noqa: ANN001
    row = session.get(Mission, mission_id)
    if row is None:
        raise NotFound(f"no mission {mission_id}", field="id")
    return row


@router.get("", response_model=list[MissionOut])
def list_missions(_: ViewerUser, session: SessionDep) -> list[MissionOut]:
    return [to_out(m) for m in session.scalars(select(Mission).order_by(Mission.id.desc()))]


@router.post("", response_model=MissionOut, status_code=201)
def create_mission(body: MissionIn, user: OperatorUser, session: SessionDep,
                   settings: SettingsDep) -> MissionOut:
    check_mission(body, settings)
    row = Mission(name=body.name, body=body.model_dump(mode="json"), created_by=user.username)
    session.add(row)
    session.flush()
    session.add(AuditEntry(username=user.username, action="mission.create",
                           target=f"mission {row.id}", detail={"name": body.name}))
    session.commit()
    return to_out(row)


@router.get("/{mission_id}", response_model=MissionOut)
def get_mission(mission_id: MissionId, _: ViewerUser, session: SessionDep) -> MissionOut:
    return to_out(get_row(session, mission_id))


@router.put("/{mission_id}", response_model=MissionOut)
def update_mission(mission_id: MissionId, body: MissionIn, user: OperatorUser,
                   session: SessionDep, settings: SettingsDep) -> MissionOut:
    check_mission(body, settings)
    row = get_row(session, mission_id)
    row.name, row.body = body.name, body.model_dump(mode="json")
    row.updated_at = datetime.now(UTC)
    session.add(AuditEntry(username=user.username, action="mission.update",
                           target=f"mission {row.id}", detail={"name": body.name}))
    session.commit()
    return to_out(row)


@router.delete("/{mission_id}", status_code=204)
def delete_mission(mission_id: MissionId, user: OperatorUser, session: SessionDep) -> None:
    row = get_row(session, mission_id)
    session.delete(row)
    session.add(AuditEntry(username=user.username, action="mission.delete",
                           target=f"mission {mission_id}", detail={"name": row.name}))
    session.commit()


@router.get("/{mission_id}/export", response_class=Response,
            responses={200: {"content": {"application/json": {}, "text/plain": {},
                                         "application/vnd.google-earth.kml+xml": {}}}})
def export_mission(mission_id: MissionId, _: ViewerUser, session: SessionDep, hub: HubDep,
                   format: Annotated[Literal["plan", "waypoints", "kml"], Query()] = "plan",
                   sysid: Annotated[int | None, Query(ge=1, le=254)] = None,
                   with_path: Annotated[bool, Query(description="KML: add the planned path "
                                                    "(runs the planner)")] = False,
                   ) -> Response:
    row = get_row(session, mission_id)
    body = MissionIn.model_validate(row.body).model_dump(mode="json")
    sid = sysid or body["vehicles"][0]["sysid"]
    st = hub.vehicles.get(sid)
    first = next((v for v in body["vehicles"] if v["sysid"] == sid), body["vehicles"][0])
    if not first["waypoints"]:  # a collect mission: the companion plans its route
        raise InvalidField(f"vehicle {sid} has no waypoints to export (a collect mission's "
                           "route is planned by the companion)", field="vehicles")
    w0 = first["waypoints"][0]
    home = ((st.home["lat"], st.home["lon"], st.home["alt_amsl_m"]) if st and st.home
            else (w0["lat"], w0["lon"], 0.0))
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in row.name)[:64] or "mission"
    if format == "plan":
        text, media, ext = export_plan(body, sid, home), "application/json", "plan"
    elif format == "waypoints":
        text, media, ext = export_waypoints(body, sid, home), "text/plain", "waypoints"
    else:
        paths, note = None, ""
        if with_path:  # a sync route runs in the thread pool: planning here blocks no loop
            try:
                plan = preview(MissionIn.model_validate(body))
                paths = {v.sysid: [p.model_dump() for p in v.path] for v in plan.vehicles}
            except PlanFailed as exc:  # the route and obstacles are still worth exporting
                note = f"no planned path: {exc.message}"
        text, media = export_kml(body, paths, note), "application/vnd.google-earth.kml+xml"
        ext = "kml"
    return Response(text, media_type=media,
                    headers={"Content-Disposition": f'attachment; filename="{safe}.{ext}"'})
