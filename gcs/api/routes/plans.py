"""Plan preview: the companion's planning entry in process (in a worker thread), nothing
stored; the figures are those the companion reports for the same mission."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Query

from gcs.api.deps import HubDep, SettingsDep, ViewerUser
from gcs.core.errors import PlanFailed
from gcs.missions.validate import check_mission
from gcs.planning import Fix, preview
from gcs.schemas.mission import MissionIn, PlanOut
from gcs.telemetry.hub import TelemetryHub

router = APIRouter(tags=["plans"])
PREVIEW_TIMEOUT_S = 30.0
IN_AIR = (2, 3, 4)  # MAV_LANDED_STATE in air, taking off, landing


def vehicle_fixes(hub: TelemetryHub, body: MissionIn) -> dict[int, Fix]:
    """Where each connected vehicle of the mission is now (the plan starts there)."""
    out = {}
    for v in body.vehicles:
        st = hub.vehicles.get(v.sysid)
        if st is not None and st.lat is not None and st.lon is not None and st.connected():
            out[v.sysid] = Fix(st.lat, st.lon, st.relative_alt_m,
                               st.armed and st.landed_state in IN_AIR)
    return out


@router.post("/plans", response_model=PlanOut)
async def plan_preview(body: MissionIn, _: ViewerUser, hub: HubDep, settings: SettingsDep,
                       from_vehicle: Annotated[bool, Query(
                           description="start at each vehicle's current position")] = True,
                       ) -> PlanOut:
    check_mission(body, settings)
    fixes = vehicle_fixes(hub, body) if from_vehicle else {}
    try:
        return await asyncio.wait_for(asyncio.to_thread(preview, body, fixes),
                                      PREVIEW_TIMEOUT_S)
    except TimeoutError:
        raise PlanFailed(f"planning took longer than {PREVIEW_TIMEOUT_S:g} s",
                         field="planner") from None
