"""A parsed mission file (``parse_plan`` / ``parse_waypoints``) as the shared ``MissionIn``:
the same model, bounds and defaults as a mission typed in, so export → import is lossless."""

from __future__ import annotations

from pydantic import ValidationError

from companion.mission.schema import V_MAX_M_S
from gcs.core.errors import InvalidField
from gcs.schemas.mission import MissionIn


def mission_from_file(parsed: dict, name: str, sysid: int) -> MissionIn:
    """Items win over the options block (a user may have edited the items in QGC); a speed
    above the schema's bound is flown at the bound, with a warning in ``parsed``."""
    raw = {**parsed.get("options", {}), "name": name,
           "vehicles": [{"sysid": sysid, "waypoints": parsed["waypoints"]}],
           "obstacles": parsed["obstacles"], "finish": parsed["finish"]}
    if parsed["altitude_m"] is not None:
        raw["altitude_m"] = parsed["altitude_m"]
    speed = parsed.get("speed_m_s")
    if speed is not None:
        if speed > V_MAX_M_S:
            parsed["warnings"].append(f"speed {speed:g} m/s above the {V_MAX_M_S:g} m/s limit: "
                                      f"{V_MAX_M_S:g} m/s")
            speed = V_MAX_M_S
        limits = raw.get("limits")
        raw["limits"] = {**(limits if isinstance(limits, dict) else {}), "v_max_m_s": speed}
    try:
        return MissionIn.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(x) for x in err["loc"])
        raise InvalidField(f"{field}: {err['msg']}", field=field) from None
