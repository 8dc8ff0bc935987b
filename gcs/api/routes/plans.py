"""Plan preview: companion.planning in process (in a worker thread), nothing stored."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Query

from gcs.api.deps import HubDep, SettingsDep, ViewerUser
from gcs.core.errors import PlanFailed
from gcs.missions.validate import check_mission
from gcs.planning import preview
from gcs.schemas.mission import MissionIn, PlanOut

router = APIRouter(tags=["plans"])
PREVIEW_TIMEOUT_S = 30.0


@router.post("/plans", response_model=PlanOut)
async def plan_preview(body: MissionIn, _: ViewerUser, hub: HubDep, settings: SettingsDep,
                       from_vehicle: Annotated[bool, Query(
                           description="start at each vehicle's current position")] = True,
                       ) -> dict:
    check_mission(body, settings)
    starts = {}
    if from_vehicle:
        for v in body.vehicles:
            st = hub.vehicles.get(v.sysid)
            if st is not None and st.lat is not None and st.connected():
                starts[v.sysid] = (st.lat, st.lon)
    try:
        return await asyncio.wait_for(
            asyncio.to_thread(preview, body.model_dump(mode="json"), starts), PREVIEW_TIMEOUT_S)
    except TimeoutError:
        raise PlanFailed(f"planning took longer than {PREVIEW_TIMEOUT_S:g} s",
                         field="planner") from None
