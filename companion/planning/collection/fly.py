"""Fly a collection plan (or the baseline) in the in-process SITL, in lockstep, and collect.

Every vehicle of the plan is a ``firmware_sitl`` vehicle at the 8 ms step (``FlightVehicle``,
as ``companion.mission.auto_estimate.AutoVehicle``: < 0.05 % energy change against 4 ms),
ideal sensors, home at its home in the mission frame, battery failsafes and the fence off (it
flies the plan, not the pack's limits), GCS failsafe off (no link here), the operator's wind
as the SITL's steady wind. All vehicles are stepped together, one 8 ms step each in turn:
1. boot (GPS fix and home), GUIDED, arm, NAV_TAKEOFF to its layer; all wait until the
   highest layer is reached and settled (``CLIMB_SETTLE_S``);
2. each streams its reference (``VehicleCollectionPlan.timeline``, mission frame → its NED)
   as GUIDED position + velocity + acceleration setpoints at ``SETPOINT_HZ``; at a planned
   dwell the reference clock waits while the sensor is not complete (up to ``HOLD_CAP``× the
   planned dwell) and skips what is left of the dwell once it is — the plan and the baseline
   alike ("hover until its data are in");
3. at its reference's end + ``END_SETTLE_S``, LAND; it is done when disarmed.
Data are collected along the TRUE trajectory, every step, from every sensor
(``collect_step``: ``ecoswarm_common.farm.collect`` at the true slant distances; this one
function is what the SITL's own collection, issue 13 item 1, replaces). Energy is the SITL
battery's, arming to disarming; the makespan runs from the first arming to the last
disarming; separation is the smallest true distance between two airborne vehicles, sampled
every ``RECORD_EVERY`` steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from companion.planning.collection.plan import CollectionPlan, VehicleCollectionPlan
from ecoswarm_common.farm import SensorProgress, collect
from firmware_sitl.types import FlightMode, GeoPoint, GuidedTarget
from firmware_sitl.vehicle import DEFAULT_HOME, Vehicle, VehicleConfig

SETPOINT_HZ = 25.0  # the companion's stream
CLIMB_SETTLE_S = 3.0
END_SETTLE_S = 1.0
HOLD_CAP = 3.0
RECORD_EVERY = 5
CAP_EXTRA_S = 300.0


class FlightVehicle(Vehicle):
    """The SITL vehicle at an 8 ms step, as ``companion.mission.auto_estimate.AutoVehicle``
    (not imported: companion.mission imports the planning library, not the other way)."""

    STEP_S = 0.008


class FlightError(RuntimeError):
    """The SITL refused a command or the flight did not end within its cap; says which."""


@dataclass(frozen=True, slots=True)
class VehicleFlight:
    sysid: int
    energy_wh: float  # SITL battery, arming to disarming
    duration_s: float
    battery_wh: float
    reserve_wh: float
    landed_from_home_m: float
    max_tracking_error_m: float

    @property
    def reserve_left_wh(self) -> float:
        return self.battery_wh - self.energy_wh


@dataclass(frozen=True, eq=False)
class Flight:
    kind: str
    vehicles: tuple[VehicleFlight, ...]
    collected_kb: tuple[float, ...]  # per sensor, farm order
    complete: tuple[bool, ...]
    makespan_s: float
    min_separation_m: float | None
    wall_s: float

    @property
    def all_collected(self) -> bool:
        return all(self.complete)

    @property
    def energy_wh(self) -> float:
        return sum(v.energy_wh for v in self.vehicles)

    @property
    def all_home_with_reserve(self) -> bool:
        return all(v.reserve_left_wh >= v.reserve_wh and v.landed_from_home_m < 3.0
                   for v in self.vehicles)


def collect_step(progress: list[SensorProgress], sensors_enu_m: np.ndarray,
                 ranges_m: np.ndarray, here_enu_m: np.ndarray, dt_s: float, sysid: int) -> float:
    """One step of collection by vehicle ``sysid`` at its true position (mission frame ENU, m):
    kB collected (``farm.collect`` over the sensors in range)."""
    slant = np.sqrt(np.sum((sensors_enu_m - here_enu_m) ** 2, axis=1))
    near = np.flatnonzero(slant <= ranges_m)
    if near.size == 0:
        return 0.0
    return collect([progress[j] for j in near], slant[near].tolist(), dt_s, sysid)


class _Pilot:
    """One vehicle: its SITL, reference clock and where it is in its flight."""

    def __init__(self, vp: VehicleCollectionPlan, home_m: np.ndarray, geo: tuple[float, float],
                 wind: tuple[float, float]) -> None:
        self.plan, self.home_m = vp, home_m
        self.v = FlightVehicle(VehicleConfig(sysid=vp.sysid, noise=False,
                                           home=GeoPoint(*geo, DEFAULT_HOME.altitude_amsl_m)))
        for name, value in (("FS_GCS_ENABLE", 0), ("BATT_FS_LOW_ACT", 0),
                            ("BATT_FS_CRT_ACT", 0), ("FENCE_ENABLE", 0),
                            ("SIM_WIND_SPD", wind[0]), ("SIM_WIND_DIR", wind[1] % 360.0),
                            ("SIM_WIND_TURB", 0.0)):
            self.v.params.set(name, value, persist=False)
        self.tau, self.stage = 0.0, "boot"
        self.holds = [(v.arrive_s, v.leave_s, v.sensor_index, v.dwell_s)
                      for v in vp.visits if v.dwell_s > 0.0]
        self.next_hold, self.held_s = 0, 0.0
        self.t_arm = self.t_done = math.nan
        self.e_arm, self.energy_wh, self.max_err = 0.0, math.nan, 0.0

    def enu(self) -> np.ndarray:
        x = self.v.x
        return np.array([self.home_m[0] + x[1], self.home_m[1] + x[0], -x[2]])

    def command(self, what: str, result) -> None:
        if not result.accepted:
            raise FlightError(f"vehicle {self.plan.sysid}: {what} refused at "
                              f"t = {self.v.time_s:.1f} s: {result.reason}")

    def setpoint(self) -> None:
        tl = self.plan.timeline
        i = min(int(self.tau * 50.0), len(tl.t_s) - 2)
        f = min(max((self.tau - tl.t_s[i]) / (tl.t_s[i + 1] - tl.t_s[i]), 0.0), 1.0)
        p, vel, acc = ((1 - f) * a[i] + f * a[i + 1] for a in (tl.position_m, tl.velocity_m_s,
                                                               tl.acceleration_m_s2))
        if self.tau >= tl.duration_s:
            vel, acc = vel * 0.0, acc * 0.0
        ned = (p[1] - self.home_m[1], p[0] - self.home_m[0], -p[2])
        self.command("setpoint", self.v.commands.set_guided_target(GuidedTarget(
            ned, (vel[1], vel[0], -vel[2]), (acc[1], acc[0], -acc[2]), 0.0, 0.0)))
        self.max_err = max(self.max_err, float(np.linalg.norm(self.enu() - p)))

    def advance(self, dt: float, progress: list[SensorProgress]) -> None:
        """Move the reference clock by ``dt``, waiting at dwells until the data are in."""
        nxt = self.tau + dt
        while self.next_hold < len(self.holds):
            arrive, leave, j, dwell = self.holds[self.next_hold]
            if nxt < arrive:
                break
            if progress[j].complete:
                self.next_hold += 1
                self.held_s = 0.0
                if self.tau < leave:
                    nxt = max(nxt, leave)
                continue
            if nxt >= leave:
                self.held_s += dt
                if self.held_s > (HOLD_CAP - 1.0) * dwell + 5.0:
                    self.next_hold += 1  # give up on it: reported as not collected
                    continue
                nxt = leave - 1e-6
            break
        self.tau = nxt


def fly_plan(plan: CollectionPlan) -> Flight:
    """Fly ``plan`` as the module docstring says; raises FlightError."""
    wall = time.perf_counter()
    problem = plan.problem
    xy = problem.sensor_xy_m()
    sensors = np.column_stack([xy, np.zeros(len(xy))])
    ranges = np.array([s.range_m for s in problem.sensors])
    progress = [SensorProgress(s) for s in problem.sensors]
    by_sysid = {v.sysid: v for v in problem.vehicles}
    pilots = []
    for vp in plan.vehicles:
        home = by_sysid[vp.sysid].home_m
        pilots.append(_Pilot(vp, home, problem.frame.to_geo(*home),
                             (problem.wind_speed_m_s, problem.wind_from_deg)))
    dt = pilots[0].v.STEP_S
    every = max(1, round(1.0 / (SETPOINT_HZ * dt)))
    cap = plan.makespan_s * HOLD_CAP + CAP_EXTRA_S
    top = max(vp.layer_m for vp in plan.vehicles)
    t_track = None
    min_sep = math.inf
    step = 0
    while any(p.stage != "done" for p in pilots):
        step += 1
        t = step * dt
        if t > cap:
            raise FlightError(f"{plan.kind}: not all landed within {cap:.0f} s simulated")
        for p in pilots:
            if p.stage == "done":
                continue
            cmd = p.v.commands
            if p.stage == "boot" and cmd.prearm_failure() is None:
                p.e_arm, p.t_arm = p.v.battery.state.energy_used_wh, t
                p.command("GUIDED", cmd.set_mode(FlightMode.GUIDED))
                p.command("arm", cmd.arm())
                p.command("take-off", cmd.takeoff(p.plan.layer_m))
                p.stage = "climb"
            elif p.stage == "track":
                if step % every == 0:
                    p.setpoint()
                p.advance(dt, progress)
                if p.tau >= p.plan.timeline.duration_s + END_SETTLE_S:
                    p.command("LAND", cmd.set_mode(FlightMode.LAND))
                    p.stage = "land"
            elif p.stage == "land" and not p.v.armed:
                p.energy_wh = p.v.battery.state.energy_used_wh - p.e_arm
                p.t_done, p.stage = t, "done"
                continue
            p.v.step()
            collect_step(progress, sensors, ranges, p.enu(), dt, p.plan.sysid)
        if t_track is None and all(p.stage == "climb" for p in pilots):
            t_track = max(p.t_arm for p in pilots) + top / float(
                pilots[0].v.params["WPNAV_SPEED_UP"]) + CLIMB_SETTLE_S
        if t_track is not None and t >= t_track:
            for p in pilots:
                if p.stage == "climb":
                    p.stage = "track"
        if step % RECORD_EVERY == 0 and len(pilots) > 1:
            up = [p.enu() for p in pilots if p.stage in ("climb", "track", "land")]
            for i in range(len(up)):
                for j in range(i + 1, len(up)):
                    min_sep = min(min_sep, float(np.linalg.norm(up[i] - up[j])))
    flights = tuple(VehicleFlight(p.plan.sysid, p.energy_wh, p.t_done - p.t_arm,
                                  p.plan.battery_wh, p.plan.reserve_wh,
                                  float(np.linalg.norm(p.enu()[:2] - p.home_m)), p.max_err)
                    for p in pilots)
    makespan = max(p.t_done for p in pilots) - min(p.t_arm for p in pilots)
    return Flight(plan.kind, flights, tuple(g.collected_kb for g in progress),
                  tuple(g.complete for g in progress), makespan,
                  None if len(pilots) < 2 else min_sep, time.perf_counter() - wall)
