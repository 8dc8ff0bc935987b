"""Fly a mission in the in-process SITL, every vehicle stepped in lockstep: no sockets, no clock.

Two ways, each the in-process twin of what the full stack does on loopback:

- ``fly_plan``: a companion plan (``companion.planner.plan_mission``) flown as the companion's
  executor flies it (companion/executor.py, companion/outcomes.py): GUIDED, arm, take off to
  the plan's first point, at altitude (the estimate within 0.25 m, |v_z| < 0.2 m/s) settle
  1 s, stream position + velocity + acceleration setpoints at the mission's
  ``setpoint_rate_hz`` with the yaw held from take-off, 1 s (``settle_s``) at the end, then the
  finish action (LAND, RTL, or hold) until every vehicle has disarmed;
- ``fly_auto_mission``: the same mission as ArduCopter-style AUTO, the mission items and
  parameters of ``companion.mission.auto_estimate.auto_mission`` (what a GCS uploads), less a
  first waypoint at the take-off point, as the energy bench uploads it.

Every vehicle's home is its first waypoint (AUTO's home too), on the ground; its frame in the
mission frame is its EKF origin's (a ``companion.geo.VehicleFrame``, exact, where the companion
measures it from GPS). Sensors are noisy and seeded (``VehicleConfig.seed``), so a flight is
deterministic for its seed. The SITL is stepped at 8 ms (``AutoVehicle``): for these flights
that changes the battery energy by < 0.05 % against its 4 ms loop (docs/campaigns.md, "fly
tasks"), and halves the cost. Energy: the battery's, from arming to disarming (the span of
``auto_estimate`` and of the plan's whole-flight energy); ``touchdown_energy_wh`` is the
energy bench's span (arming to the tick the true ground contact returns for good).

Samples every 5 steps (40 ms simulated; the battery integrates every 5 steps, so each sample's
energy is exact). Positions are true, in the mission frame (x east, y north, z up above home).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from companion.geo import MissionFrame, VehicleFrame, vec_enu_to_ned
from companion.mission.auto_estimate import AutoMission, AutoVehicle, auto_mission
from companion.planner import MissionPlan, MissionSpec, mission_frame
from firmware_sitl.mission import NAV_WAYPOINT
from firmware_sitl.types import FlightMode, GeoPoint, GuidedTarget
from firmware_sitl.vehicle import DEFAULT_HOME, Vehicle, VehicleConfig

CHUNK_STEPS = 5  # steps between samples: the battery's integration period
GPS_WAIT_S = 10.0  # simulated, for the first 3-D fix and home
SETTLE_AFTER_TAKEOFF_S = 1.0  # executor: "let the climb settle"
SETTLE_AT_END_S = 1.0  # ExecutorSettings.settle_s
TAKEOFF_TIMEOUT_S = 40.0  # ExecutorSettings.takeoff_timeout_s
LANDING_MARGIN_S = 120.0  # after the trajectory, for the finish action to disarm
# every flight: its own MAVLink heartbeat-free set-up (no GCS here), the battery failsafes off
# (a campaign measures the mission, not what a pack allows)
BASE_PARAMS = {"FS_GCS_ENABLE": 0, "BATT_FS_LOW_ACT": 0, "BATT_FS_CRT_ACT": 0}


class FlightError(RuntimeError):
    """The SITL refused a command, or the flight did not end within its cap; says where."""


class FlightTimeout(FlightError):
    """The flight did not end within its simulated-time cap."""


@dataclass(frozen=True, slots=True)
class VehicleFlight:
    """One vehicle's flight; arrays at every sample (40 ms simulated)."""

    sysid: int
    energy_wh: float  # battery, arming to disarming (hold: to the end of the trajectory)
    touchdown_energy_wh: float  # battery, arming to touchdown (the energy bench's span)
    duration_s: float  # simulated, arming to disarming
    t_s: np.ndarray  # (N,) simulated s from the start of the flight's simulation
    true_enu_m: np.ndarray  # (N, 3) true position, mission frame
    reference_enu_m: np.ndarray  # (N, 3) the streamed reference (NaN where none)
    airborne: np.ndarray  # (N,) bool: no true ground contact

    @property
    def tracking_error_m(self) -> np.ndarray:
        """True position against the reference while it is streamed (m)."""
        have = ~np.isnan(self.reference_enu_m[:, 0])
        return np.linalg.norm(self.true_enu_m[have] - self.reference_enu_m[have], axis=1)


@dataclass(frozen=True, slots=True)
class FleetFlight:
    vehicles: tuple[VehicleFlight, ...]
    sim_time_s: float  # simulated seconds stepped (per vehicle)


@dataclass
class _Track:
    """A vehicle being flown and its recording."""

    v: Vehicle
    frame: VehicleFrame
    t: list
    true: list
    ref: list
    air: list
    energy: list
    e_arm: float = math.nan
    t_arm: float = math.nan
    e_end: float = math.nan
    t_end: float = math.nan

    def record(self, ref_enu: tuple[float, float, float] | None) -> None:
        v = self.v
        self.t.append(v.time_s)
        self.true.append(self.frame.to_enu(v.true_position_ned_m))
        self.ref.append(ref_enu if ref_enu is not None else (math.nan,) * 3)
        self.air.append(not v.contact)
        self.energy.append(v.battery.state.energy_used_wh)

    def mark_arm(self) -> None:
        self.e_arm, self.t_arm = self.v.battery.state.energy_used_wh, self.v.time_s

    def mark_end(self) -> None:
        if math.isnan(self.e_end):
            self.e_end, self.t_end = self.v.battery.state.energy_used_wh, self.v.time_s

    def result(self) -> VehicleFlight:
        air = np.array(self.air, bool)
        energy = np.array(self.energy)
        t = np.array(self.t)
        flown = np.flatnonzero(air & (t >= self.t_arm))
        touch = energy[min(flown[-1] + 1, len(energy) - 1)] if flown.size else self.e_arm
        return VehicleFlight(self.v.sysid, self.e_end - self.e_arm, touch - self.e_arm,
                             self.t_end - self.t_arm, t, np.array(self.true, float),
                             np.array(self.ref, float), air)


def _frame_of(v: Vehicle, frame: MissionFrame) -> VehicleFrame:
    """The vehicle's EKF origin placed in the mission frame (z = 0 its home ground)."""
    o = v.origin
    east, north = frame.to_local(o.latitude_deg, o.longitude_deg)
    return VehicleFrame(east, north, -v.home_ned()[2])


STEPS = {0.004: Vehicle, 0.008: AutoVehicle}  # step (s) -> the vehicle class stepping at it


def _new_vehicle(sysid: int, home: GeoPoint, seed: int, noise: bool,
                 params: Mapping[str, float], step_s: float) -> Vehicle:
    if step_s not in STEPS:
        raise ValueError(f"step_s must be one of {sorted(STEPS)}, got {step_s!r}")
    v = STEPS[step_s](VehicleConfig(sysid=sysid, home=home, seed=seed, noise=noise))
    for name, value in params.items():
        spec = v.params.spec(name)
        clamped = min(max(float(value), spec.minimum), spec.maximum)
        if name.startswith("FENCE_") and clamped < value:  # beyond what the fence can hold
            v.params.set("FENCE_ENABLE", 0, persist=False)
        v.params.set(name, clamped, persist=False)
    return v


def _wait_ready(vehicles: Sequence[Vehicle]) -> None:
    """Step every vehicle until its pre-arm checks pass (GPS fix, home)."""
    while True:
        waiting = [v for v in vehicles if v.commands.prearm_failure() is not None]
        if not waiting:
            return
        if vehicles[0].time_s > GPS_WAIT_S:
            v = waiting[0]
            raise FlightError(f"sysid {v.sysid}: not ready to arm after {GPS_WAIT_S:.0f} s: "
                              f"{v.commands.prearm_failure()}")
        for v in vehicles:
            v.step(CHUNK_STEPS)


def _command(v: Vehicle, what: str, result) -> None:
    if not result.accepted:
        raise FlightError(f"sysid {v.sysid}: {what} refused at t = {v.time_s:.1f} s: "
                          f"{result.reason}")


def _wind_params(spec: MissionSpec, turbulence_m_s: float) -> dict[str, float]:
    return {"SIM_WIND_SPD": spec.wind_speed_m_s, "SIM_WIND_DIR": spec.wind_from_deg % 360.0,
            "SIM_WIND_TURB": turbulence_m_s}


def _at_altitude(v: Vehicle, alt_m: float) -> bool:
    """The companion's test (preflight.at_altitude) on the estimate."""
    down = v.est.position_ned_m[2] - v.home_ned()[2]
    return abs(-down - alt_m) < 0.25 and abs(v.est.velocity_ned_m_s[2]) < 0.2


def _step_all(tracks: Sequence[_Track], refs: Sequence[tuple | None]) -> None:
    for tr, ref in zip(tracks, refs, strict=True):
        tr.v.step(CHUNK_STEPS)
        tr.record(ref)


def fly_plan(spec: MissionSpec, plan: MissionPlan, seed: int, noise: bool = True,
             turbulence_m_s: float = 0.0, step_s: float = AutoVehicle.STEP_S) -> FleetFlight:
    """Fly every vehicle's planned reference (module docstring). Raises FlightError."""
    params = {**BASE_PARAMS, **_wind_params(spec, turbulence_m_s),
              **_fence(spec, [vp.waypoints_m for vp in plan.vehicles])}
    tracks = []
    for k, vp in enumerate(plan.vehicles):
        lat, lon = plan.frame.to_geo(float(vp.waypoints_m[0, 0]), float(vp.waypoints_m[0, 1]))
        v = _new_vehicle(vp.sysid, GeoPoint(lat, lon, DEFAULT_HOME.altitude_amsl_m),
                         seed + 1000 * k, noise, params, step_s)
        tracks.append(_Track(v, _frame_of(v, plan.frame), [], [], [], [], []))
    vehicles = [tr.v for tr in tracks]
    _wait_ready(vehicles)
    # the executor's take-off
    alts = [float(vp.waypoints_m[0, 2]) for vp in plan.vehicles]
    for tr, alt in zip(tracks, alts, strict=True):
        cmd = tr.v.commands
        _command(tr.v, "GUIDED", cmd.set_mode(FlightMode.GUIDED))
        tr.mark_arm()
        _command(tr.v, "arming", cmd.arm())
        _command(tr.v, "take-off", cmd.takeoff(alt))
    none = [None] * len(tracks)
    t_start = vehicles[0].time_s
    while not all(_at_altitude(tr.v, a) for tr, a in zip(tracks, alts, strict=True)):
        if vehicles[0].time_s - t_start > TAKEOFF_TIMEOUT_S:
            raise FlightTimeout(f"take-off: not at altitude after {TAKEOFF_TIMEOUT_S:.0f} s")
        _check_mode(tracks, FlightMode.GUIDED, "take-off")
        _step_all(tracks, none)
    chunk_s = CHUNK_STEPS * step_s
    for _ in range(round(SETTLE_AFTER_TAKEOFF_S / chunk_s)):
        _step_all(tracks, none)
    yaws = [tr.v.est.yaw_rad for tr in tracks]
    # tracking: the formation's time τ runs with the simulation
    every = max(1, round(1.0 / (spec.setpoint_rate_hz * chunk_s)))
    end_tau = plan.duration_s + SETTLE_AT_END_S
    tau, k = 0.0, 0
    while tau < end_tau:
        if k % every == 0:
            for tr, vp, yaw in zip(tracks, plan.vehicles, yaws, strict=True):
                s = vp.reference.sample(tau)
                _command(tr.v, "setpoint", tr.v.commands.set_guided_target(GuidedTarget(
                    tr.frame.to_ned(s.position_m), vec_enu_to_ned(s.velocity_m_s),
                    vec_enu_to_ned(s.acceleration_m_s2), yaw)))
        _check_mode(tracks, FlightMode.GUIDED, "tracking")
        tau, k = tau + chunk_s, k + 1
        # the reference the vehicle flies towards over this chunk is the one at its end
        _step_all(tracks, [vp.reference.sample(tau).position_m for vp in plan.vehicles])
    # the finish action (companion.outcomes.finish)
    if spec.finish == "hold":
        for tr in tracks:
            tr.mark_end()
        return _result(tracks)
    mode = FlightMode.LAND if (plan.info.get("finish_action") == "LAND"
                               or spec.finish == "land") else FlightMode.RTL
    for tr in tracks:
        _command(tr.v, mode.name, tr.v.commands.set_mode(mode))
    _until_disarmed(tracks, vehicles[0].time_s + LANDING_MARGIN_S + _rtl_s(spec, plan, mode))
    return _result(tracks)


def _rtl_s(spec: MissionSpec, plan: MissionPlan, mode: FlightMode) -> float:
    if mode != FlightMode.RTL:
        return 0.0
    far = max(float(np.max(np.linalg.norm(vp.waypoints_m[:, :2] - vp.waypoints_m[0, :2],
                                          axis=1))) for vp in plan.vehicles)
    return far / max(spec.v_max_m_s, 1.0) * 2.0


def _fence(spec: MissionSpec, points: Sequence[np.ndarray]) -> dict[str, float]:
    """A fence around the mission with room to spare (auto_estimate's margins)."""
    radius = max(float(np.max(np.linalg.norm(p[:, :2] - p[0, :2], axis=1))) for p in points)
    top = max(float(np.max(p[:, 2])) for p in points)
    return {"FENCE_RADIUS": radius + 50.0, "FENCE_ALT_MAX": top + 70.0}


def _check_mode(tracks: Sequence[_Track], mode: FlightMode, phase: str) -> None:
    for tr in tracks:
        if tr.v.modes.mode != mode:
            raise FlightError(f"{phase}: sysid {tr.v.sysid} left {mode.name} for "
                              f"{tr.v.modes.mode.name} at t = {tr.v.time_s:.1f} s")


def _until_disarmed(tracks: Sequence[_Track], cap_time_s: float) -> None:
    none = [None] * len(tracks)
    while True:
        for tr in tracks:
            if not tr.v.armed:
                tr.mark_end()
        if all(not math.isnan(tr.e_end) for tr in tracks):
            return
        if tracks[0].v.time_s > cap_time_s:
            flying = [tr.v.sysid for tr in tracks if tr.v.armed]
            raise FlightTimeout(f"sysid {flying} not disarmed by t = {cap_time_s:.0f} s "
                                "simulated")
        _step_all(tracks, none)


def _result(tracks: Sequence[_Track]) -> FleetFlight:
    return FleetFlight(tuple(tr.result() for tr in tracks), tracks[0].v.time_s)


def _without_takeoff_point(am: AutoMission) -> AutoMission:
    """The mission without a first NAV_WAYPOINT where NAV_TAKEOFF ends (within 0.5 m: the
    take-off point itself), as the energy bench uploads it (energy_bench.fly.mission_items):
    AUTO would stop there once more, a zero-length leg that costs ~4 % on a 40 m square."""
    home, takeoff, first = am.items[0], am.items[1], am.items[2]
    here = MissionFrame(home.latitude_deg, home.longitude_deg)
    if first.command != NAV_WAYPOINT or \
            math.hypot(*here.to_local(first.latitude_deg, first.longitude_deg)) >= 0.5 or \
            abs(first.altitude_m - takeoff.altitude_m) >= 0.5:
        return am
    rest = tuple(replace(it, seq=it.seq - 1) for it in am.items[3:])
    return replace(am, items=(home, takeoff, *rest))


def fly_auto_mission(spec: MissionSpec, seed: int, noise: bool = True,
                     turbulence_m_s: float = 0.0,
                     step_s: float = AutoVehicle.STEP_S) -> FleetFlight:
    """Every vehicle's waypoints as ArduCopter AUTO (``auto_mission``), in lockstep."""
    frame = mission_frame(spec)
    tracks = []
    for k, vm in enumerate(spec.vehicles):
        am = _without_takeoff_point(auto_mission(spec, vm.sysid, frame))
        params = {**BASE_PARAMS, **am.params, **_wind_params(spec, turbulence_m_s)}
        v = _new_vehicle(vm.sysid, am.home, seed + 1000 * k, noise, params, step_s)
        _command(v, "mission", v.commands.set_mission(am.items))
        tracks.append((_Track(v, _frame_of(v, frame), [], [], [], [], []), am))
    _wait_ready([tr.v for tr, _ in tracks])
    for tr, _ in tracks:
        cmd = tr.v.commands
        _command(tr.v, "GUIDED", cmd.set_mode(FlightMode.GUIDED))
        tr.mark_arm()
        _command(tr.v, "arming", cmd.arm())
        _command(tr.v, "AUTO", cmd.set_mode(FlightMode.AUTO))
    hold = spec.finish == "hold"
    cap = tracks[0][0].v.time_s + max(am.cap_s for _, am in tracks)
    only = [tr for tr, _ in tracks]
    none = [None] * len(only)
    while True:
        _step_all(only, none)
        for tr in only:
            if (hold and tr.v.modes.mission.finished) or not tr.v.armed:
                tr.mark_end()
            elif tr.v.modes.mode != FlightMode.AUTO:
                raise FlightError(f"sysid {tr.v.sysid} left AUTO for "
                                  f"{tr.v.modes.mode.name} at t = {tr.v.time_s:.1f} s")
        if all(not math.isnan(tr.e_end) for tr in only):
            return _result(only)
        if only[0].v.time_s > cap:
            raise FlightTimeout(f"AUTO not finished by t = {cap:.0f} s simulated")
