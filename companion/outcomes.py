"""How a mission ends: link faults, a vehicle taken over, the finish, the measured figures.

Functions of what they need (the mission's autopilots, its log, its clock), called by
``companion.executor.MissionRun``; nothing here reaches into the run itself.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from companion.autopilot import Autopilot, AutopilotError
from companion.clock import Clock, Periodic
from companion.geo import VehicleFrame
from companion.mission_store import MissionLog
from companion.mission_types import ExecutorSettings
from companion.monitor import VehicleMonitor
from companion.planner import MissionPlan


def safe_mode(aps: Mapping[int, Autopilot], mode: str, mission: MissionLog,
              only_connected: bool = True, skip: int | None = None) -> None:
    """Command ``mode`` to every (connected) vehicle but ``skip``; a refusal is an event."""
    for sysid, ap in aps.items():
        if sysid == skip or (only_connected and not ap.connected):
            continue
        try:
            ap.set_mode(mode)
        except AutopilotError as exc:
            mission.update(event=f"sysid {sysid}: {mode} failed: {exc}")


def link_lost_reason(aps: Mapping[int, Autopilot], sysid: int, mission: MissionLog) -> str:
    """The others LOITER; the lost one's GUIDED timeout puts it in LOITER by itself."""
    others = [s for s, ap in aps.items() if s != sysid and ap.connected]
    safe_mode(aps, "LOITER", mission, skip=sysid)
    return (f"autopilot link to sysid {sysid} lost: its setpoint stream stopped (the "
            "vehicle's GUIDED timeout puts it in LOITER)"
            + (f"; sysid {others} commanded to LOITER" if others else ""))


def left_guided_reason(aps: Mapping[int, Autopilot], sysid: int, mission: MissionLog) -> str:
    """Someone else (a pilot, the GCS, a failsafe) took the vehicle: do not fight it."""
    ap = aps[sysid]
    said = ap.recent_text(5.0)
    safe_mode(aps, "LOITER", mission, skip=sysid)
    return (f"sysid {sysid} left GUIDED for {ap.mode}"
            + (f" (vehicle said: {said!r})" if said else "")
            + "; streaming stopped" + ("; the others in LOITER" if len(aps) > 1 else ""))


@dataclass
class EnergyMeter:
    """Battery energy per vehicle (Wh) from arming, or from when the companion took a flying
    vehicle over, to the end; ``path_end`` marks the trajectory's end."""

    start: dict[int, tuple[float | None, float, float]] = field(default_factory=dict)
    path_end: dict[int, float | None] = field(default_factory=dict)

    def arm(self, sysid: int, ap: Autopilot, clock: Clock) -> None:
        self.start[sysid] = (ap.energy_wh, ap.energy_integrated_wh,
                             ap.vehicle_time_s() or clock.now_s())

    def trajectory_done(self, aps: Mapping[int, Autopilot]) -> None:
        self.path_end = {s: ap.energy_wh for s, ap in aps.items()}

    def figures(self, aps: Mapping[int, Autopilot], monitors: Mapping[int, VehicleMonitor],
                clock: Clock, loop: Periodic | None) -> dict:
        """Energy, duration (vehicle time) and tracking per vehicle, the stream's lateness."""
        measured: dict[str, dict] = {}
        for s, ap in aps.items():
            vt = ap.vehicle_time_s() or clock.now_s()
            e0, i0, t0 = self.start.get(s, (None, 0.0, vt))
            e1, e_path = ap.energy_wh, self.path_end.get(s)
            mon = monitors[s]
            measured[str(s)] = {
                "energy_wh": (e1 - e0) if e0 is not None and e1 is not None else None,
                "energy_path_wh": (e_path - e0) if e0 is not None and e_path is not None
                else None,
                "energy_integrated_wh": ap.energy_integrated_wh - i0,
                "duration_s": vt - t0,
                "tracking_rms_m": mon.stats.rms_m, "tracking_max_m": mon.stats.max_m or None,
                "tracking_rms_unstalled_m": mon.unstalled.rms_m,
                "streamer_stalls": mon.stalls, "samples": mon.stats.count}
        if loop is not None and loop.late_s:
            late = np.array(loop.late_s) * 1e3
            measured["stream"] = {
                "rate_hz": 1.0 / loop.period_s, "ticks": len(late), "skipped": loop.skipped,
                "late_p50_ms": float(np.percentile(late, 50)),
                "late_p99_ms": float(np.percentile(late, 99)),
                "note": "wake-up lateness of the setpoint loop, vehicle-time ms"}
        return measured


@dataclass(frozen=True)
class FinishContext:
    """What the finish needs of a flight that has reached the end of its trajectory."""

    finish: str  # land | rtl | hold (MissionSpec.finish)
    plan: MissionPlan
    aps: Mapping[int, Autopilot]
    frames: Mapping[int, VehicleFrame]
    yaw_ned: Mapping[int, float]
    clock: Clock
    cfg: ExecutorSettings
    mission: MissionLog
    measure: Callable[[], None]  # record the measured figures now


def finish(ctx: FinishContext) -> None:
    """The finish action, then (land, RTL) wait until every vehicle is on the ground and
    disarmed: a mission is done when it has landed, and its measured energy covers the
    whole flight, arming to touchdown."""
    mission, aps = ctx.mission, ctx.aps
    mission.update(phase="finishing", progress=1.0)
    if ctx.finish == "hold":
        for s, ap in aps.items():
            end = ctx.plan.vehicle(s).reference.sample(ctx.plan.duration_s + 1)
            ap.hold_position(int(ctx.clock.now_s() * 1000),
                             ctx.frames[s].to_ned(end.position_m), ctx.yaw_ned[s])
        ctx.measure()
        mission.update(event="done: hold", state="done", phase=None)
        return
    # minenergy flies the way home itself and ends low over the landing point: LAND there
    mode = ctx.plan.info.get("finish_action") or ("LAND" if ctx.finish == "land" else "RTL")
    safe_mode(aps, mode, mission)
    mission.update(event=f"finish: {mode}, waiting for touchdown",
                   phase="landing" if mode == "LAND" else "returning")
    deadline = ctx.clock.now_s() + ctx.cfg.landing_timeout_s
    while True:
        flying = [s for s, ap in aps.items() if ap.armed or ap.landed is not True]
        if not flying:
            break
        lost = [s for s in flying if not aps[s].connected]
        if lost or ctx.clock.now_s() > deadline:
            ctx.measure()
            reason = (f"{mode}: autopilot link to sysid {lost} lost before touchdown" if lost
                      else f"{mode}: sysid {flying} not landed and disarmed "
                      f"{ctx.cfg.landing_timeout_s:.0f} s after the trajectory's end")
            mission.update(event=reason, state="failed", reason=reason, phase=None)
            return
        ctx.clock.sleep(0.2)
    ctx.measure()
    mission.update(event=f"done: {ctx.finish}, landed and disarmed", state="done", phase=None)
