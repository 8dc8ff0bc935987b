"""Types shared by the mission executor and its parts."""

from __future__ import annotations

from dataclasses import dataclass

from companion.planner import ObstacleSpec


class MissionFailure(RuntimeError):
    """Ends a mission as ``failed``; the message is the reason shown to the operator."""


@dataclass(frozen=True)
class ExecutorSettings:
    gcs_loss_action: str = "rtl"  # "rtl" | "continue"
    replan_deviation_m: float = 1.5
    replan_after_s: float = 1.0  # ... for this long (vehicle time) before a replan
    max_replans: int = 5
    takeoff_timeout_s: float = 40.0
    min_battery_pct: float = 30.0
    settle_s: float = 1.0  # after the trajectory's end, before the finish action
    start_tolerance_m: float = 1.0  # farther than this from the planned start: replan
    landing_timeout_s: float = 300.0  # LAND/RTL to touchdown and disarm, companion clock s


@dataclass(frozen=True)
class Command:
    kind: str  # pause | resume | abort | return_home | obstacle | assignment
    obstacle: ObstacleSpec | None = None
    sensors: tuple[int, ...] = ()  # assignment: a member's new sensors (farm indices)


class _Ended(MissionFailure):
    """The operator ended the mission before tracking; the record says how."""
