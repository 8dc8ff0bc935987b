"""Failsafes, ArduCopter conventions, each governed by parameters and explained when it fires.

- GCS heartbeat lost FS_GCS_TIMEOUT s (only once a GCS was seen): RTL; disarm if landed.
- GUIDED setpoint stream stale GUID_TIMEOUT s: LOITER (position targets do not go stale).
- Battery low (resting voltage < BATT_LOW_VOLT or remaining < BATT_LOW_MAH): BATT_FS_LOW_ACT;
  critical (BATT_CRT_VOLT / BATT_CRT_MAH): BATT_FS_CRT_ACT. Latched: they do not clear.
- Geofence: above FENCE_ALT_MAX, beyond FENCE_RADIUS from home, inside an exclusion zone or
  outside an inclusion zone: FENCE_ACTION. Clears once back inside.
``check`` is a pure function of the inputs and the latch state; the vehicle applies the action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from firmware_sitl.params import ParameterStore
from firmware_sitl.types import FlightMode


@dataclass(frozen=True, slots=True)
class FailsafeInputs:
    time_s: float
    armed: bool
    landed: bool
    mode: FlightMode
    last_gcs_heartbeat_s: float | None
    last_guided_stream_s: float | None
    resting_voltage_v: float
    consumed_mah: float
    capacity_mah: float
    altitude_above_home_m: float
    distance_from_home_m: float
    inside_exclusion: bool
    outside_inclusion: bool


@dataclass(frozen=True, slots=True)
class FailsafeLatch:
    gcs_lost: bool = False
    battery_low: bool = False
    battery_critical: bool = False
    fence_breached: bool = False


@dataclass(frozen=True, slots=True)
class FailsafeAction:
    """What to do: a mode change and/or disarm, with the reason for the operator."""

    reason: str
    mode: FlightMode | None = None
    disarm: bool = False


@dataclass(frozen=True, slots=True)
class FailsafeResult:
    latch: FailsafeLatch
    actions: tuple[FailsafeAction, ...] = field(default=())
    notices: tuple[str, ...] = field(default=())


_ACTION_MODES = {1: FlightMode.LAND, 2: FlightMode.RTL}
_FENCE_MODES = {1: FlightMode.RTL, 2: FlightMode.LAND}


def _escalate(mode: FlightMode, current: FlightMode) -> bool:
    """Whether switching to ``mode`` is a change (never RTL -> RTL, never LAND -> RTL)."""
    if current == FlightMode.LAND:
        return False
    return mode != current


def check(x: FailsafeInputs, latch: FailsafeLatch, p: ParameterStore) -> FailsafeResult:
    actions: list[FailsafeAction] = []
    notices: list[str] = []
    new = latch
    # GCS heartbeat
    if p["FS_GCS_ENABLE"] and x.last_gcs_heartbeat_s is not None:
        silent = x.time_s - x.last_gcs_heartbeat_s
        lost = silent > p["FS_GCS_TIMEOUT"]
        if lost and not latch.gcs_lost:
            new = replace(new, gcs_lost=True)
            if x.armed and x.landed:
                actions.append(FailsafeAction(
                    f"Failsafe: GCS heartbeat lost for {silent:.1f} s while landed: disarming",
                    disarm=True))
            elif x.armed and _escalate(FlightMode.RTL, x.mode):
                actions.append(FailsafeAction(
                    f"Failsafe: GCS heartbeat lost for {silent:.1f} s: RTL", FlightMode.RTL))
        elif not lost and latch.gcs_lost:
            new = replace(new, gcs_lost=False)
            notices.append("GCS heartbeat regained")
    # GUIDED stream staleness
    if (x.armed and not x.landed and x.mode == FlightMode.GUIDED
            and x.last_guided_stream_s is not None
            and x.time_s - x.last_guided_stream_s > p["GUID_TIMEOUT"]):
        actions.append(FailsafeAction(
            f"Failsafe: GUIDED setpoints stale for {x.time_s - x.last_guided_stream_s:.1f} s "
            f"(GUID_TIMEOUT {p['GUID_TIMEOUT']:g} s): LOITER", FlightMode.LOITER))
    # battery
    remaining = x.capacity_mah - x.consumed_mah
    crit_v, low_v = p["BATT_CRT_VOLT"], p["BATT_LOW_VOLT"]
    crit_mah, low_mah = p["BATT_CRT_MAH"], p["BATT_LOW_MAH"]
    critical = (crit_v > 0 and x.resting_voltage_v < crit_v) or (
        crit_mah > 0 and remaining < crit_mah)
    low = (low_v > 0 and x.resting_voltage_v < low_v) or (low_mah > 0 and remaining < low_mah)
    for is_on, latched, name, act in (
        (critical, latch.battery_critical, "critical", p["BATT_FS_CRT_ACT"]),
        (low, latch.battery_low, "low", p["BATT_FS_LOW_ACT"]),
    ):
        if is_on and not latched:
            new = replace(new, **{f"battery_{name}": True})
            if name == "critical":
                new = replace(new, battery_low=True)
            why = (f"Failsafe: battery {name}: {x.resting_voltage_v:.2f} V resting, "
                   f"{max(remaining, 0):.0f} mAh left")
            mode = _ACTION_MODES.get(int(act))
            if x.armed and not x.landed and mode is not None and _escalate(mode, x.mode):
                actions.append(FailsafeAction(f"{why}: {mode.name}", mode))
            else:
                notices.append(why)
            break  # critical implies low: one action
    # geofence
    if p["FENCE_ENABLE"]:
        why = None
        if x.altitude_above_home_m > p["FENCE_ALT_MAX"]:
            why = f"altitude {x.altitude_above_home_m:.1f} m above ceiling " \
                  f"{p['FENCE_ALT_MAX']:g} m"
        elif x.distance_from_home_m > p["FENCE_RADIUS"]:
            why = f"{x.distance_from_home_m:.0f} m from home, beyond radius " \
                  f"{p['FENCE_RADIUS']:g} m"
        elif x.inside_exclusion:
            why = "inside an exclusion zone"
        elif x.outside_inclusion:
            why = "outside the inclusion fence"
        if why and not latch.fence_breached and x.armed and not x.landed:
            new = replace(new, fence_breached=True)
            mode = _FENCE_MODES.get(int(p["FENCE_ACTION"]))
            if mode is not None and _escalate(mode, x.mode):
                actions.append(FailsafeAction(f"Fence breach: {why}: {mode.name}", mode))
            else:
                notices.append(f"Fence breach: {why}")
        elif not why and latch.fence_breached:
            new = replace(new, fence_breached=False)
            notices.append("Fence breach cleared")
    return FailsafeResult(new, tuple(actions), tuple(notices))


def horizontal_distance_m(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])
