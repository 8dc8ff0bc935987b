"""Before a mission flies: pre-flight checks, altitude reached, each vehicle's frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

from companion.autopilot import Autopilot
from companion.geo import VehicleFrame

if TYPE_CHECKING:
    from companion.mission_types import ExecutorSettings
    from companion.planner import MissionPlan


class PreflightError(RuntimeError):
    """A vehicle that may not fly this mission now; the message says why."""


def preflight_problem(ap: Autopilot, cfg: ExecutorSettings) -> str | None:
    """Why this vehicle may not start a mission, or None."""
    from pymavlink.dialects.v20 import ardupilotmega as m

    if not ap.connected:
        return "autopilot not connected"
    gps = ap.latest.get("GPS_RAW_INT")
    if gps is None or gps.fix_type < 3:  # type: ignore[attr-defined]
        return "no 3D GPS fix"
    ss = ap.latest.get("SYS_STATUS")
    if ss is None:
        return "no SYS_STATUS yet"
    if ss.battery_remaining >= 0 and ss.battery_remaining < cfg.min_battery_pct:  # type: ignore
        return f"battery {ss.battery_remaining} % < {cfg.min_battery_pct:g} %"  # type: ignore
    flying = ap.armed and ap.landed is False
    if not flying:
        if not ss.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK:  # type: ignore
            return f"pre-arm checks fail: {ap.recent_text(10.0) or 'see autopilot'}"
        if ap.landed is None:
            return "landed state unknown (no EXTENDED_SYS_STATE)"
    if ap.position_ned() is None or ap.frame_pair is None:
        return "no local/global position yet"
    return None


def at_altitude(ap: Autopilot, alt_m: float) -> bool:
    gp = ap.latest.get("GLOBAL_POSITION_INT")
    if gp is None:
        return False
    return abs(gp.relative_alt * 1e-3 - alt_m) < 0.25 and abs(gp.vz) < 20  # type: ignore


def measure_frame(ap: Autopilot, plan: MissionPlan) -> VehicleFrame:
    pair = ap.frame_pair
    if pair is None:
        raise PreflightError(f"sysid {ap.sysid}: no simultaneous global and local position")
    gp, lp = pair
    home_amsl = (gp.alt - gp.relative_alt) * 1e-3  # type: ignore[attr-defined]
    return VehicleFrame.measure(plan.frame, gp.lat * 1e-7, gp.lon * 1e-7,  # type: ignore
                                gp.alt * 1e-3, (lp.x, lp.y, lp.z), home_amsl)  # type: ignore
