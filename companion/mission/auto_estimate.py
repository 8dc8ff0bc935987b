"""The same mission flown as the autopilot's AUTO: the comparison beside a planned energy.

An operator who does not use the companion would upload the waypoints to ArduCopter and fly
AUTO (AC_WPNav S-curves at WPNAV_SPEED/WPNAV_ACCEL, corners cut within WPNAV_RADIUS). This
flies exactly that mission in the in-process SITL (``firmware_sitl.vehicle.Vehicle``, ideal
sensors, stepped in lockstep: no sockets, no wall clock, no telemetry) and reads the battery:

- home at the vehicle's start (its first waypoint, or where it is when the plan starts from a
  fix), on the ground there;
- items as a GCS uploads them: home (seq 0), NAV_TAKEOFF to the first waypoint's altitude,
  NAV_WAYPOINT for every waypoint, then NAV_LAND at the last waypoint (finish "land"),
  NAV_RETURN_TO_LAUNCH ("rtl") or nothing ("hold");
- WPNAV_SPEED = the mission's v_max, WPNAV_ACCEL = its a_max (each clamped to the parameter's
  range), everything else ArduCopter 4.5's defaults (WP_STOP 0); the operator's wind as
  SIM_WIND_SPD/SIM_WIND_DIR (steady, no turbulence); the fence widened to hold the mission
  and the battery failsafes off (an estimate of the mission, not of what the pack allows);
- GUIDED, arm, AUTO; flown until disarmed after touchdown (land, rtl) or until the mission is
  complete at the last waypoint (hold), within a simulated-time cap.

The SITL is stepped at 8 ms (``AutoVehicle``), twice its 4 ms loop: on squares at 5-20 m/s,
with and without wind, that changes the flight's energy by < 0.05 % and halves the cost
(about 1 s of CPU per minute of flight on this machine's shared cores, ~2 s at 4 ms).

Energy and duration run from arming to disarming (land, rtl: the touchdown and DISARM_DELAY
on the ground included, as in the planned figure's "touchdown and disarm" phase) or to the
last waypoint (hold). Simulated seconds; Wh. ``auto_estimate`` never raises: a refusal or a
timeout is logged and gives None.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from companion.geo import MissionFrame
from companion.planner import MissionSpec, mission_frame
from firmware_sitl.mission import NAV_LAND, NAV_RTL, NAV_TAKEOFF, NAV_WAYPOINT
from firmware_sitl.types import FlightMode, GeoPoint, MissionItem, StatusText
from firmware_sitl.vehicle import DEFAULT_HOME, Vehicle, VehicleConfig

log = logging.getLogger(__name__)

FRAME_GLOBAL, FRAME_RELATIVE, FRAME_MISSION = 0, 3, 2
CHECK_EVERY = 5  # steps between end checks: 40 ms simulated
GPS_WAIT_S = 10.0  # simulated time allowed for the first 3-D fix and home
FENCE_MARGIN_M = 50.0  # beyond the farthest waypoint / highest climb (RTL climbs too)
CAP_FACTOR, CAP_EXTRA_S = 3.0, 120.0  # simulated-time cap around the flight's rough length


class AutoVehicle(Vehicle):
    """The SITL vehicle at an 8 ms step: every part of it takes its step from ``STEP_S``."""

    STEP_S = 0.008


class AutoEstimateError(RuntimeError):
    """The SITL refused the mission, or did not finish it within the cap; says why."""


@dataclass(frozen=True, slots=True)
class AutoEstimate:
    """One vehicle's AUTO flight of the mission (simulated)."""

    sysid: int
    energy_wh: float  # battery, arming to disarming (land/rtl) or to the last waypoint (hold)
    duration_s: float  # simulated, over the same span
    finish: str
    wall_time_s: float  # what the estimate cost


@dataclass(frozen=True, slots=True)
class AutoMission:
    """What a GCS would upload and set for one vehicle: home, items, parameters."""

    home: GeoPoint
    items: tuple[MissionItem, ...]
    params: Mapping[str, float]
    cap_s: float  # simulated-time cap


def _clamp(v: Vehicle, name: str, value: float) -> float:
    spec = v.params.spec(name)
    return min(max(float(value), spec.minimum), spec.maximum)


def auto_mission(spec: MissionSpec, sysid: int, frame: MissionFrame | None = None,
                 start_m: np.ndarray | None = None) -> AutoMission:
    """The AUTO mission of vehicle ``sysid``; ``start_m`` (mission frame, x east, y north) is
    where it starts when not at its first waypoint."""
    vm = next((v for v in spec.vehicles if v.sysid == sysid), None)
    if vm is None or not vm.waypoints:
        raise AutoEstimateError(f"vehicle {sysid} has no waypoints in the mission")
    frame = frame or mission_frame(spec)
    first, last = vm.waypoints[0], vm.waypoints[-1]
    if start_m is None:
        lat, lon = first.lat_deg, first.lon_deg
    else:
        lat, lon = frame.to_geo(float(start_m[0]), float(start_m[1]))
    home = GeoPoint(lat, lon, DEFAULT_HOME.altitude_amsl_m)
    items = [MissionItem(0, NAV_WAYPOINT, FRAME_GLOBAL, (0, 0, 0, 0), lat, lon,
                         home.altitude_amsl_m),
             MissionItem(1, NAV_TAKEOFF, FRAME_RELATIVE, (0, 0, 0, 0), 0.0, 0.0, first.alt_m)]
    items += [MissionItem(len(items) + k, NAV_WAYPOINT, FRAME_RELATIVE, (0, 0, 0, 0),
                          w.lat_deg, w.lon_deg, w.alt_m) for k, w in enumerate(vm.waypoints)]
    if spec.finish == "land":
        items.append(MissionItem(len(items), NAV_LAND, FRAME_RELATIVE, (0, 0, 0, 0),
                                 last.lat_deg, last.lon_deg, 0.0))
    elif spec.finish == "rtl":
        items.append(MissionItem(len(items), NAV_RTL, FRAME_MISSION))
    elif spec.finish != "hold":
        raise AutoEstimateError(f"finish {spec.finish!r} is not land, rtl or hold")
    # extent and rough flight time, for the fence and the cap
    here = MissionFrame(lat, lon)
    pts = np.array([(*here.to_local(w.lat_deg, w.lon_deg), w.alt_m) for w in vm.waypoints])
    path = np.vstack([np.array([[0.0, 0.0, 0.0]]), pts])
    if spec.finish == "rtl":
        path = np.vstack([path, np.array([[0.0, 0.0, 0.0]])])
    steps = np.diff(path, axis=0)
    v_max = max(spec.v_max_m_s, 0.5)
    rough_s = (float(np.sum(np.hypot(steps[:, 0], steps[:, 1]))) / v_max
               + float(np.sum(np.abs(steps[:, 2]))) / 0.5 + 40.0)
    radius = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
    params = {"WPNAV_SPEED": spec.v_max_m_s, "WPNAV_ACCEL": spec.a_max_m_s2,
              "SIM_WIND_SPD": spec.wind_speed_m_s, "SIM_WIND_DIR": spec.wind_from_deg % 360.0,
              "SIM_WIND_TURB": 0.0, "WP_STOP": 0, "FS_GCS_ENABLE": 0,
              "BATT_FS_LOW_ACT": 0, "BATT_FS_CRT_ACT": 0,
              "FENCE_RADIUS": radius + FENCE_MARGIN_M,
              "FENCE_ALT_MAX": float(np.max(pts[:, 2])) + 20.0 + FENCE_MARGIN_M}
    return AutoMission(home, tuple(items), params, CAP_FACTOR * rough_s + CAP_EXTRA_S)


def _vehicle(sysid: int, mission: AutoMission) -> Vehicle:
    v = AutoVehicle(VehicleConfig(sysid=sysid, home=mission.home, noise=False))
    for name, value in mission.params.items():
        clamped = _clamp(v, name, value)
        if name.startswith("FENCE_") and clamped < value:  # larger than the fence can be
            v.params.set("FENCE_ENABLE", 0, persist=False)
        v.params.set(name, clamped, persist=False)
    return v


def _refused(what: str, reason: str, v: Vehicle) -> AutoEstimateError:
    return AutoEstimateError(f"{what} refused at t = {v.time_s:.1f} s: {reason}")


def fly_auto(spec: MissionSpec, sysid: int, frame: MissionFrame | None = None,
             start_m: np.ndarray | None = None, deadline: float | None = None) -> AutoEstimate:
    """Fly vehicle ``sysid``'s AUTO mission in the SITL; ``deadline`` (``time.perf_counter``)
    bounds the wall time. Raises AutoEstimateError."""
    t_wall = time.perf_counter()
    if deadline is not None and t_wall >= deadline:
        raise AutoEstimateError("no wall time left in the estimates' budget")
    mission = auto_mission(spec, sysid, frame, start_m)
    v = _vehicle(sysid, mission)
    cmd = v.commands
    result = cmd.set_mission(mission.items)
    if not result.accepted:
        raise _refused("mission", result.reason, v)
    while cmd.prearm_failure() is not None:  # GPS fix and home (~1 s simulated)
        if v.time_s > GPS_WAIT_S:
            raise _refused("arming", cmd.prearm_failure() or "", v)
        v.step(CHECK_EVERY)
    for what, command in (("GUIDED", lambda: cmd.set_mode(FlightMode.GUIDED)),
                          ("arming", cmd.arm), ("AUTO", lambda: cmd.set_mode(FlightMode.AUTO))):
        result = command()
        if not result.accepted:
            raise _refused(what, result.reason, v)
    t0, e0 = v.time_s, v.battery.state.energy_used_wh
    hold = spec.finish == "hold"
    runner = v.modes.mission
    last_text = ""
    while True:
        v.step(CHECK_EVERY)
        for event in v.drain_events():
            if isinstance(event, StatusText):
                last_text = event.text
        if (hold and runner.finished) or not v.armed:
            break
        if v.modes.mode != FlightMode.AUTO:
            raise AutoEstimateError(f"left AUTO for {v.modes.mode.name} at "
                                    f"t = {v.time_s - t0:.1f} s: {last_text}")
        if v.time_s - t0 > mission.cap_s:
            raise AutoEstimateError(f"not finished within {mission.cap_s:.0f} s simulated "
                                    f"(at item {runner.current_seq})")
        if deadline is not None and time.perf_counter() > deadline:
            raise AutoEstimateError(f"out of wall time at {v.time_s - t0:.0f} s simulated "
                                    f"(item {runner.current_seq})")
    energy = v.battery.state.energy_used_wh - e0
    if not math.isfinite(energy):
        raise AutoEstimateError(f"energy {energy!r} is not finite")
    return AutoEstimate(sysid, energy, v.time_s - t0, spec.finish,
                        time.perf_counter() - t_wall)


def auto_estimate(spec: MissionSpec, sysid: int, frame: MissionFrame | None = None,
                  start_m: np.ndarray | None = None,
                  deadline: float | None = None) -> AutoEstimate | None:
    """``fly_auto`` for the preview: None, with the reason logged, when it cannot be had."""
    try:
        return fly_auto(spec, sysid, frame, start_m, deadline)
    except Exception as exc:  # noqa: BLE001 - the preview must never fail on the comparison
        log.warning("AUTO estimate for vehicle %d unavailable: %s", sysid, exc)
        return None
