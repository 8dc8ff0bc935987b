"""Execution of a stored mission: start, pause, resume, abort, return-home, progress."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Path
from fastapi.concurrency import run_in_threadpool

from gcs.api.deps import ExecutorDep, GcsIdDep, OperatorUser, SessionsDep, ViewerUser
from gcs.api.routes.missions import MissionId, get_row
from gcs.audit import record
from gcs.core.errors import GcsError
from gcs.db.models import AuditEntry
from gcs.db.ownership import claim_mission, release_mission
from gcs.schemas.mission import ExecuteIn, ExecutionOut, MissionIn

router = APIRouter(prefix="/missions", tags=["execution"])


def _load(sessions, mission_id: int) -> dict:  # noqa: ANN001
    with sessions() as s:
        row = get_row(s, mission_id)
        return MissionIn.model_validate(row.body).model_dump(mode="json")


def _set_state(sessions, mission_id: int, state: str, username: str, action: str,  # noqa: ANN001
               detail: dict | None = None, message: str = "") -> None:
    """The mission's new state and its audit entry, in one transaction."""
    with sessions() as s:
        row = get_row(s, mission_id)
        row.state = state
        s.add(AuditEntry(username=username, action=action, target=f"mission {mission_id}",
                         detail=detail or {}, message=message[:2000]))
        s.commit()


def _out(run, message: str = "") -> ExecutionOut:  # noqa: ANN001
    return ExecutionOut(mission_id=run.mission_id, state=run.state, via=run.via,
                        vehicles=[{"sysid": s, "items": run.counts.get(s)} for s in run.sysids],
                        message=message)


@router.post("/{mission_id}/start", response_model=ExecutionOut)
async def start(mission_id: MissionId, user: OperatorUser, ex: ExecutorDep,
                sessions: SessionsDep, me: GcsIdDep,
                body: Annotated[ExecuteIn | None, Body()] = None) -> ExecutionOut:
    via = (body or ExecuteIn()).via
    mission = await run_in_threadpool(_load, sessions, mission_id)
    previous = None
    try:
        # taken in the database first: another GCS on a shared database cannot start it too
        previous = await run_in_threadpool(claim_mission, sessions, mission_id, me)
        run = await ex.start(mission_id, mission, via)
    except GcsError as exc:
        if previous is not None:
            await run_in_threadpool(release_mission, sessions, mission_id, me, previous)
        await run_in_threadpool(record, sessions, user.username, "mission.start",
                                f"mission {mission_id}", {"via": via}, exc.cause, exc.message)
        raise
    await run_in_threadpool(_set_state, sessions, mission_id, run.state, user.username,
                            "mission.start", {"via": run.via})
    return _out(run)


@router.post("/{mission_id}/{action}", response_model=ExecutionOut)
async def act(mission_id: MissionId,
              action: Annotated[Literal["pause", "resume", "abort", "return-home"], Path()],
              user: OperatorUser, ex: ExecutorDep, sessions: SessionsDep) -> ExecutionOut:
    await run_in_threadpool(_load, sessions, mission_id)  # 404 when unknown
    try:
        run = await ex.act(mission_id, action)
    except GcsError as exc:
        await run_in_threadpool(record, sessions, user.username, f"mission.{action}",
                                f"mission {mission_id}", {}, exc.cause, exc.message)
        raise
    await run_in_threadpool(_set_state, sessions, mission_id, run.state, user.username,
                            f"mission.{action}")
    return _out(run)


@router.get("/{mission_id}/progress")
async def progress(mission_id: MissionId, _: ViewerUser, ex: ExecutorDep,
                   sessions: SessionsDep) -> dict:
    before = ex.runs[mission_id].state if mission_id in ex.runs else None
    out = await ex.progress(mission_id)
    if before is not None and out["state"] != before:
        # a change seen (companion or vehicles): audited as the GCS's own observation
        await run_in_threadpool(_set_state, sessions, mission_id, out["state"], "gcs",
                                "mission.state", {"from": before, "to": out["state"]},
                                out.get("message") or "")
    return out
