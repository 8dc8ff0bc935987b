"""Plan preview in process: the companion's own planning entry (``companion.mission.plan``),
so the preview *is* the plan the companion flies — same GPS → mission-frame adapter, same
dimension (2-D level for OPT*/IRRTOPT*, 3-D for the polynomial planners), same horizon retry,
same separation and clearance margins, same reported figures.

Starts are the vehicles' GPS fixes from telemetry: one on the ground starts at its first
waypoint's altitude, one in the air where it is (the companion's rule).
"""

from __future__ import annotations

from collections.abc import Mapping

from companion.geo import GeoError
from companion.mission.plan import Fix
from companion.mission.plan import preview as plan_preview
from companion.planning.errors import PlanningError
from gcs.core.errors import PlanFailed
from gcs.schemas.mission import MissionIn, PlanOut

__all__ = ["Fix", "preview"]


def preview(body: MissionIn, fixes: Mapping[int, Fix] | None = None) -> PlanOut:
    """Blocking (run it in a worker thread): plan ``body``; a refusal is a ``PlanFailed``."""
    try:
        return plan_preview(body, fixes)
    except PlanningError as exc:
        raise PlanFailed(exc.message, field=exc.field) from None
    except GeoError as exc:
        raise PlanFailed(str(exc), field=exc.field) from None
