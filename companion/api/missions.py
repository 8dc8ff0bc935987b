"""Plans (preview only) and missions (create + plan, then start, pause, … in flight)."""

from __future__ import annotations

import time

from fastapi import APIRouter, HTTPException, status

from companion.api.deps import ServiceDep
from companion.api.schemas import (
    AssignmentIn,
    FarmShareIn,
    MissionIn,
    MissionOut,
    ObstacleIn,
    PlanOut,
)
from companion.mission.plan import TimedPlan, plan_out, vehicle_figures
from companion.mission_store import MissionNotFound, MissionRecord
from companion.planner import MissionPlan, MissionSpec
from companion.service import CompanionService

plans = APIRouter(prefix="/api/v1/plans", tags=["plans"])
missions = APIRouter(prefix="/api/v1/missions", tags=["missions"])


def figures(plan: MissionPlan, with_path: bool = True, spec: MissionSpec | None = None,
            auto: bool = True) -> tuple[dict, ...]:
    return tuple(v.model_dump() for v in vehicle_figures(plan, with_path, spec, auto))


def _out(rec: MissionRecord) -> MissionOut:
    return MissionOut(**{**rec.to_json(), "vehicles": list(rec.vehicles)})


def _get(service: CompanionService, mission_id: str) -> MissionRecord:
    try:
        return service.store.get(mission_id)
    except MissionNotFound:
        raise HTTPException(404, f"no mission {mission_id!r}") from None


@plans.post("", response_model=PlanOut)
def preview(body: MissionIn, service: ServiceDep) -> PlanOut:
    """Plan without flying: durations, lengths, estimated energy, separation, clearance and
    the GPS path (the GCS preview gives the same plan: companion.mission.plan)."""
    spec = body.to_spec(service.settings.setpoint_rate_hz)
    t0 = time.perf_counter()
    plan = service.plan(spec)
    return plan_out(spec, TimedPlan(plan, time.perf_counter() - t0), body.auto_estimate)


@missions.post("", response_model=MissionOut, status_code=status.HTTP_201_CREATED)
def create(body: MissionIn, service: ServiceDep) -> MissionOut:
    """Create and plan a mission (state ``planned``); nothing flies until ``/start``."""
    spec = body.to_spec(service.settings.setpoint_rate_hz)
    rec = service.create_mission(body.model_dump(), spec, lambda plan: figures(
        plan, spec=spec, auto=body.auto_estimate))
    return _out(rec)


@missions.get("", response_model=list[MissionOut])
async def list_missions(service: ServiceDep) -> list[MissionOut]:
    return [_out(r) for r in service.store.all()]


@missions.get("/{mission_id}", response_model=MissionOut)
async def get_mission(mission_id: str, service: ServiceDep) -> MissionOut:
    return _out(_get(service, mission_id))


def _wait_change(service: CompanionService, mission_id: str, before: MissionRecord,
                 wall_s: float = 0.5) -> MissionRecord:
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline:
        rec = service.store.get(mission_id)
        if rec.state != before.state or rec.replans != before.replans:
            return rec
        time.sleep(0.01)
    return service.store.get(mission_id)


def _command(service: CompanionService, mission_id: str, kind: str,
             obstacle: ObstacleIn | None = None) -> MissionOut:
    before = _get(service, mission_id)
    service.command(mission_id, kind, obstacle.to_spec() if obstacle else None)
    return _out(_wait_change(service, mission_id, before))


@missions.post("/{mission_id}/start", response_model=MissionOut)
def start(mission_id: str, service: ServiceDep) -> MissionOut:
    """Pre-flight checks, arm, take off, GUIDED, then stream the trajectory."""
    _get(service, mission_id)
    service.start_mission(mission_id, lambda d: MissionIn.model_validate(d).to_spec(
        service.settings.setpoint_rate_hz))
    return _out(service.store.get(mission_id))


@missions.post("/{mission_id}/pause", response_model=MissionOut)
def pause(mission_id: str, service: ServiceDep) -> MissionOut:
    """Slow down along the paths to a stop and hold (the stream continues)."""
    return _command(service, mission_id, "pause")


@missions.post("/{mission_id}/resume", response_model=MissionOut)
def resume(mission_id: str, service: ServiceDep) -> MissionOut:
    return _command(service, mission_id, "resume")


@missions.post("/{mission_id}/abort", response_model=MissionOut)
def abort(mission_id: str, service: ServiceDep) -> MissionOut:
    """Stop streaming and put every vehicle in LOITER."""
    return _command(service, mission_id, "abort")


@missions.post("/{mission_id}/return-home", response_model=MissionOut)
def return_home(mission_id: str, service: ServiceDep) -> MissionOut:
    """Stop streaming and put every vehicle in RTL."""
    return _command(service, mission_id, "return_home")


@missions.post("/{mission_id}/obstacles", response_model=MissionOut)
def add_obstacle(mission_id: str, body: ObstacleIn, service: ServiceDep) -> MissionOut:
    """Add an obstacle in flight: the formation stops smoothly, replans and continues."""
    return _command(service, mission_id, "obstacle", body)


@missions.post("/{mission_id}/assignment", response_model=MissionOut)
def assignment(mission_id: str, body: AssignmentIn, service: ServiceDep) -> MissionOut:
    """A collect mission flown by one companion per vehicle: replace its sensors (the GCS's
    handoff); the vehicle stops smoothly and replans on board from where it is."""
    rec = _get(service, mission_id)
    n = len(rec.request.get("sensors") or ())
    bad = [i for i in body.sensors if not 0 <= i < n]
    if bad or rec.request.get("kind") != "collect":
        raise HTTPException(422, f"sensor index {bad[0]} is not in the mission's {n} sensors"
                            if bad else f"mission {mission_id} is not a collect mission")
    before = rec
    service.command(mission_id, "assignment", sensors=tuple(body.sensors))
    return _out(_wait_change(service, mission_id, before))


@missions.post("/{mission_id}/farm", status_code=status.HTTP_204_NO_CONTENT)
def share(mission_id: str, body: FarmShareIn, service: ServiceDep) -> None:
    """The farm's progress from the GCS (every member's reports): a sensor another member
    completed is skipped by this one's replans."""
    _get(service, mission_id)
    service.share_progress(mission_id, body.remaining_kb)
