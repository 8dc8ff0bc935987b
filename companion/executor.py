"""Flying a planned mission: pre-flight, arm, take off, stream setpoints, monitor, finish.

One thread per mission runs the state machine; its tracking phase is one fixed-rate loop on the
companion clock (``Periodic``: t0 + k/rate, no drift, late ticks skipped, never bursted) that,
every tick, handles operator commands, sends every vehicle its position + velocity +
acceleration + yaw setpoint for the common trajectory time τ, and checks tracking error,
separation, obstacle clearance and the links. Operator commands arrive through a queue;
nothing here blocks the HTTP server. Replanning (deviation beyond a threshold, an obstacle
added in flight) first brings the formation to a smooth stop along its paths (``TimeWarp``),
plans from the vehicles' current positions in a worker thread while holding, then restarts
all vehicles at one common time.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from companion.autopilot import Autopilot, AutopilotError
from companion.clock import Clock, Periodic, raise_thread_priority
from companion.collect_watch import CollectWatch
from companion.geo import VehicleFrame, vec_enu_to_ned
from companion.mission.plan import vehicle_figures
from companion.mission_store import MissionLog, MissionStore
from companion.mission_types import Command, ExecutorSettings, MissionFailure, _Ended
from companion.monitor import VehicleMonitor, formation_stats
from companion.outcomes import (
    EnergyMeter,
    FinishContext,
    finish,
    left_guided_reason,
    link_lost_reason,
    safe_mode,
)
from companion.planner import (
    MissionPlan,
    MissionSpec,
    plan_figures,
    planning_obstacles,
    replan_from,
)
from companion.planning.collection.problem import CollectionProblem
from companion.planning.geometry import point_distance
from companion.preflight import PreflightError, at_altitude, measure_frame, preflight_problem
from companion.replanning import Replanner
from companion.timewarp import TimeWarp, WarpState
from ecoswarm_common.guided import GUIDED_CARRY_ON_S

__all__ = ["Command", "ExecutorSettings", "MissionFailure", "MissionRun", "measure_frame",
           "preflight_problem"]

log = logging.getLogger(__name__)
# how long an autopilot flies a stalled stream on along its last setpoint (the SITL's
# GUID_CARRY_ON default): how far past its newest telemetry a vehicle's clock is taken to run
EXTRAPOLATION_S = GUIDED_CARRY_ON_S
# a collect plan shrinks every sensor's disk by this (m): deviations within it need no replan
COLLECT_TRACKING_MARGIN_M = CollectionProblem.__dataclass_fields__["tracking_margin_m"].default


class MissionRun(threading.Thread):
    """One mission's flight, on its own thread (module docstring). Its parts are composed, not
    mixed in: the mission's log (``MissionLog``), the energy meter and the end-of-flight
    functions (``companion.outcomes``), the replanner (``companion.replanning``)."""

    def __init__(self, mission_id: str, spec: MissionSpec, plan: MissionPlan,
                 autopilots: dict[int, Autopilot], clock: Clock, store: MissionStore,
                 settings: ExecutorSettings, gcs_lost: Callable[[], bool]) -> None:
        super().__init__(name=f"mission {mission_id}", daemon=True)
        self.mission_id, self.spec, self.plan = mission_id, spec, plan
        self.aps, self.clock, self.cfg = autopilots, clock, settings
        self.mission = MissionLog(store, mission_id)
        self.gcs_lost = gcs_lost
        self.commands: queue.Queue[Command] = queue.Queue()
        self.monitors = {s: VehicleMonitor() for s in autopilots}
        self.frames: dict[int, VehicleFrame] = {}
        self.yaw_ned: dict[int, float] = {}
        self.obstacles = tuple(spec.obstacles)
        self._obstacle_shapes = planning_obstacles(self.obstacles, plan.frame, 2)
        self.min_sep = math.inf
        self.min_clear = math.inf
        self.energy = EnergyMeter()
        if spec.kind == "collect":  # the plan counts on its tracking margin in every disk
            settings = replace(settings, replan_deviation_m=max(
                settings.replan_deviation_m, COLLECT_TRACKING_MARGIN_M))
        self.replanner = Replanner(settings, self.mission, self._plan_from,
                                   self._current_positions)
        self.loop: Periodic | None = None
        # a collect mission: members leave the flight (their sensors handed to the others)
        # instead of failing it; companion.collect_watch
        self.collect = CollectWatch(spec, autopilots) if spec.kind == "collect" else None
        self.left: dict[int, tuple[Autopilot, VehicleMonitor]] = {}
        self._paused_by_operator = False
        self._last_persist = -1e9
        self.stop_event = threading.Event()

    # -- helpers -------------------------------------------------------------------------------
    def _update(self, event: str | None = None, persist: bool = True, **changes: object) -> None:
        self.mission.update(event, persist, **changes)

    def _safe_mode(self, mode: str) -> None:
        safe_mode(self.aps, mode, self.mission)

    def _end(self, state: str, reason: str) -> str:
        """Stop measuring and record how the flight ended (``state``: failed | aborted)."""
        self._measure_end()
        self._update(event=reason, state=state, reason=reason)
        return state

    def _stats(self) -> dict:
        return formation_stats(self.monitors.values(), self.min_sep, self.min_clear)

    def _measure_end(self) -> None:
        aps = {**self.aps, **{s: ap for s, (ap, _) in self.left.items()}}
        mons = {**self.monitors, **{s: m for s, (_, m) in self.left.items()}}
        self._update(measured=self.energy.figures(aps, mons, self.clock, self.loop),
                     **self._stats())

    def _persist_progress(self, now: float, tau_s: float) -> None:
        persist = now - self._last_persist >= 1.0
        if persist:
            self._last_persist = now
        progress = min(1.0, max(0.0, tau_s / self.plan.duration_s)) if \
            self.plan.duration_s > 0 else 1.0
        self._update(persist=persist, progress=progress, **self._stats())

    # -- the state machine -----------------------------------------------------------------
    def run(self) -> None:
        try:
            self._update(event="start requested", state="flying", phase="preflight")
            self._preflight()
            self._takeoff()
            outcome = self._track()
            if outcome == "completed":
                finish(FinishContext(self.spec.finish, self.plan, self.aps, self.frames,
                                     self.yaw_ned, self.clock, self.cfg, self.mission,
                                     self._measure_end))
        except _Ended:
            pass
        except (MissionFailure, PreflightError, AutopilotError) as exc:
            self._update(event=f"failed: {exc}", state="failed", reason=str(exc))
            self._safe_mode("LOITER")
        except Exception as exc:  # a bug must still leave the vehicles safe
            log.exception("mission %s crashed", self.mission_id)
            self._update(state="failed", reason=f"internal error: {exc!r}")
            self._safe_mode("LOITER")
        finally:
            for s, ap in self.aps.items():
                if self.monitors[s].on_sample in ap.position_listeners:
                    ap.position_listeners.remove(self.monitors[s].on_sample)
            self.replanner.shutdown()
            if self.collect is not None:
                self.collect.shutdown()

    def _preflight(self) -> None:
        for sysid, ap in self.aps.items():
            why = preflight_problem(ap, self.cfg)
            if why:
                raise MissionFailure(f"pre-flight: sysid {sysid}: {why}")
            if self.cfg.gcs_loss_action == "continue":
                fs = ap.read_param("FS_GCS_ENABLE")
                if fs:
                    self._update(event=f"sysid {sysid}: gcs_loss_action=continue but the "
                                 "autopilot's FS_GCS_ENABLE=1 will RTL on its own")

    def _takeoff(self) -> None:
        self._update(phase="takeoff")
        alt = {s: float(self.plan.vehicle(s).waypoints_m[0, 2]) for s in self.aps}
        for sysid, ap in self.aps.items():
            # the measured energy covers the whole flight: from here (arming) to touchdown
            self.energy.arm(sysid, ap, self.clock)
            if ap.armed and ap.landed is False:
                ap.set_mode("GUIDED")  # already flying: fly from where it is
                continue
            ap.set_mode("GUIDED")
            ap.arm()
            ap.takeoff(alt[sysid])
        deadline = self.clock.now_s() + self.cfg.takeoff_timeout_s
        while True:
            waiting = [s for s, ap in self.aps.items() if not at_altitude(ap, alt[s])]
            if not waiting:
                break
            for s, ap in self.aps.items():
                if not ap.connected:
                    raise MissionFailure(f"take-off: autopilot link to sysid {s} lost")
                if ap.mode != "GUIDED":
                    raise MissionFailure(f"take-off: sysid {s} left GUIDED for {ap.mode}: "
                                         f"{ap.recent_text(5.0) or 'no reason given'}")
            if self.clock.now_s() > deadline:
                raise MissionFailure(f"take-off: sysid {waiting} not at altitude after "
                                     f"{self.cfg.takeoff_timeout_s:.0f} s")
            self._check_commands_before_tracking()
            self.clock.sleep(0.1)
        self.clock.sleep(1.0)  # let the climb settle
        for sysid, ap in self.aps.items():
            self.frames[sysid] = measure_frame(ap, self.plan)
            att = ap.latest.get("ATTITUDE")
            self.yaw_ned[sysid] = float(getattr(att, "yaw", 0.0))

    def _check_commands_before_tracking(self) -> None:
        try:
            cmd = self.commands.get_nowait()
        except queue.Empty:
            return
        if cmd.kind in ("abort", "return_home"):
            mode = "LOITER" if cmd.kind == "abort" else "RTL"
            self._safe_mode(mode)
            self._update(event=f"operator {cmd.kind} during take-off", state="aborted",
                         reason=f"operator {cmd.kind} during take-off: {mode}")
            raise _Ended()
        self.commands.put(cmd)  # pause/resume/obstacle: handled once tracking runs

    def _current_positions(self) -> dict[int, np.ndarray]:
        out = {}
        for s, ap in self.aps.items():
            p = ap.position_ned()
            if p is None:
                raise MissionFailure(f"sysid {s}: no LOCAL_POSITION_NED")
            out[s] = np.array(self.frames[s].to_enu(p))
        return out

    # -- tracking ------------------------------------------------------------------------------
    def _track(self) -> str:
        here = self._current_positions()
        far = [s for s in self.aps if np.linalg.norm(
            here[s] - self.plan.vehicle(s).waypoints_m[0]) > self.cfg.start_tolerance_m]
        if far:
            self._update(event=f"sysid {far} off the planned start: replanning from here")
            self.plan = self._plan_from(here, tau_s=0.0)
        for s, ap in self.aps.items():
            ap.position_listeners.append(self.monitors[s].on_sample)
        self.loop = loop = Periodic(self.clock, self.spec.setpoint_rate_hz)
        raise_thread_priority()
        vt_prev = self._vehicle_times()
        t_f = 0.0  # formation time: advances with the slowest vehicle's clock (see _advance)
        warp = TimeWarp(t_f)
        self._update(event="tracking", phase="tracking")
        end_since: float | None = None
        while True:
            loop.wait()
            if self.stop_event.is_set():  # the service is shutting down under us
                self._safe_mode("LOITER")
                self._update(event="companion stopped in flight: LOITER", state="failed",
                             reason="companion stopped in flight: vehicles in LOITER")
                return "failed"
            late = loop.late_s[-1] if loop.late_s else 0.0
            vts = self._vehicle_times(EXTRAPOLATION_S + late)
            if late > 2.0 * loop.period_s:
                for s, mon in self.monitors.items():
                    mon.mark_stall(vt_prev[s], vts[s])
            t_f += self._advance(vt_prev, vts, loop.period_s + late)
            vt_prev = vts
            now = t_f
            outcome = self._handle_commands(now, warp)
            if outcome:
                return outcome
            w = warp.state(now)
            if self.collect is not None:
                outcome = self._collect_tick(w.tau_s)
                if outcome:
                    return outcome
            for sysid, ap in list(self.aps.items()):
                if sysid not in self.aps:  # left the flight in this tick
                    continue
                if self.collect is not None and (not ap.connected or ap.mode != "GUIDED"):
                    # lost since the watch looked (its link monitor runs in another thread):
                    # it leaves the flight and hands its sensors over, as the watch would
                    outcome = self._collect_tick(w.tau_s)
                    if outcome:
                        return outcome
                    continue
                if not ap.connected:
                    return self._end("failed", link_lost_reason(self.aps, sysid, self.mission))
                if ap.mode != "GUIDED":
                    return self._end("failed", left_guided_reason(self.aps, sysid,
                                                                  self.mission))
                self._stream(sysid, ap, vts[sysid], w)
            self._monitor(vts)
            if self.gcs_lost():
                outcome = self._gcs_lost()
                if outcome:
                    return outcome
            if self.replanner.busy:
                plan = self.replanner.poll(now, warp)
                if plan is not None:
                    self._start_plan(plan, now, warp)
            elif w.tau_s >= self.plan.duration_s and w.rate == 1.0:
                end_since = now if end_since is None else end_since
                if now - end_since >= self.cfg.settle_s:
                    self.energy.trajectory_done(self.aps)
                    return "completed"
            self._persist_progress(self.clock.now_s(), w.tau_s)

    def _vehicle_times(self, cap_s: float = EXTRAPOLATION_S) -> dict[int, float]:
        """Each vehicle's clock now. When this loop woke ``late``, our reader threads were
        probably held up too: the vehicle's clock is then extrapolated that much further."""
        out = {}
        for s, ap in self.aps.items():
            vt = ap.vehicle_time_s(cap_s)
            out[s] = vt if vt is not None else self.clock.now_s()
        return out

    @staticmethod
    def _advance(prev: dict[int, float], now: dict[int, float], period_s: float) -> float:
        """How far formation time moves this tick: as far as the slowest vehicle's clock moved,
        at most this tick's period (plus our own lateness) and EXTRAPOLATION_S. A SITL that
        lags (or a vehicle whose telemetry stalls) slows the trajectory instead of being left
        behind by it; after a stall of the companion itself the reference catches up with the
        vehicle, which flew on along the last setpoint. On a real vehicle both clocks run at
        wall speed and this is the plain clock."""
        step = min(now[s] - prev[s] for s in now)
        return min(max(step, 0.0), period_s + EXTRAPOLATION_S)  # period_s includes lateness

    def _stream(self, sysid: int, ap: Autopilot, vt: float, w: WarpState) -> None:
        ref = self.plan.vehicle(sysid).reference
        s = ref.sample(w.tau_s)
        r, rd = w.rate, w.rate_dot_1_s
        vel = tuple(c * r for c in s.velocity_m_s)
        acc = tuple(a * r * r + v * rd for a, v in zip(s.acceleration_m_s2, s.velocity_m_s,
                                                       strict=True))
        frame = self.frames[sysid]
        ap.setpoint(int(self.clock.now_s() * 1000), frame.to_ned(s.position_m),
                    vec_enu_to_ned(vel), vec_enu_to_ned(acc), self.yaw_ned[sysid])
        self.monitors[sysid].log(vt, w.tau_s)

    def _monitor(self, vts: dict[int, float]) -> None:
        latest: dict[int, np.ndarray] = {}
        for sysid, mon in self.monitors.items():
            frame = self.frames[sysid]
            ref = self.plan.vehicle(sysid).reference
            for smp in mon.drain():
                t_meas = smp.boot_s
                tau = mon.tau_at(t_meas)
                if tau is None or tau <= 0.0:
                    continue
                p = np.array(frame.to_enu(smp.position_ned_m))
                err = float(np.linalg.norm(p - np.array(ref.sample(tau).position_m)))
                mon.trace.append((t_meas, tau, err))
                if not self.replanner.busy:
                    stalled = mon.near_stall(t_meas)
                    mon.add_error(err, stalled)
                    if not stalled:  # the host held the streamer, not the wind
                        self.replanner.check_deviation(sysid, err, t_meas, tau)
                for obs in self._obstacle_shapes:
                    self.min_clear = min(self.min_clear, point_distance(obs, p[:2]))
            if mon.latest is not None:
                smp = mon.latest
                age = vts[sysid] - smp.boot_s
                p = np.array(frame.to_enu(smp.position_ned_m))
                v = np.array(vec_enu_to_ned(smp.velocity_ned_m_s))
                latest[sysid] = p + v * max(0.0, min(age, 0.2))
        ids = sorted(latest)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                d = float(np.linalg.norm(latest[a] - latest[b]))
                if d < self.spec.min_separation_m <= self.min_sep:
                    self._update(event=f"separation of sysid {a} and {b}: {d:.2f} m < "
                                 f"{self.spec.min_separation_m:g} m")
                self.min_sep = min(self.min_sep, d)

    # -- operator commands ---------------------------------------------------------------------
    def _handle_commands(self, now: float, warp: TimeWarp) -> str | None:
        if self.replanner.pending and not self.replanner.busy:
            self.replanner.start(now, warp, self._ramp_s(now, warp))
        try:
            cmd = self.commands.get_nowait()
        except queue.Empty:
            return None
        w = warp.state(now)
        if cmd.kind == "pause":
            self._paused_by_operator = True
            warp.ramp_to(now, 0.0, self._ramp_s(now, warp))
            self._update(event=f"paused at τ={w.tau_s:.2f} s", state="paused")
        elif cmd.kind == "resume":
            self._paused_by_operator = False
            if not self.replanner.busy:
                warp.ramp_to(now, 1.0, max(0.5, 1.5 * self.spec.v_max_m_s /
                                           self.spec.a_max_m_s2))
            self._update(event=f"resumed at τ={w.tau_s:.2f} s", state="flying")
        elif cmd.kind in ("abort", "return_home"):
            mode, said = ("LOITER", "abort") if cmd.kind == "abort" else ("RTL", "return home")
            self._safe_mode(mode)
            self._measure_end()
            self._update(event=f"operator {said}: {mode}", state="aborted",
                         reason=f"operator {said}: vehicles in {mode}")
            return "aborted"
        elif cmd.kind == "assignment" and self.collect is not None:
            self.collect.assign(cmd.sensors)
            names = ", ".join(self.spec.sensors[i].name for i in cmd.sensors) or "none"
            self.replanner.request(f"new assignment from the GCS: {names}")
            if not self.replanner.busy:
                self.replanner.start(now, warp, self._ramp_s(now, warp))
        elif cmd.kind == "obstacle" and cmd.obstacle is not None:
            self.obstacles = self.obstacles + (cmd.obstacle,)
            self._obstacle_shapes = planning_obstacles(self.obstacles, self.plan.frame, 2)
            self.replanner.request("obstacle added in flight")
            if not self.replanner.busy:
                self.replanner.start(now, warp, self._ramp_s(now, warp))
        return None

    def _gcs_lost(self) -> str | None:
        if self.cfg.gcs_loss_action == "continue":
            if not any("GCS link lost" in e for e in self.mission.record.events[-5:]):
                self._update(event="GCS link lost: continuing (gcs_loss_action=continue)")
            return None
        self._safe_mode("RTL")
        return self._end("aborted", "GCS link lost: returning home (gcs_loss_action=rtl, as "
                                    "the thesis does)")

    # -- replanning (companion.replanning runs the stop and the planning) ------------------
    def _ramp_s(self, now: float, warp: TimeWarp) -> float:
        """How long a smooth stop from the current speed takes at a_max (s)."""
        tau = warp.state(now).tau_s
        speed = max(float(np.linalg.norm(self.plan.vehicle(s).reference.sample(
            tau).velocity_m_s)) for s in self.aps)
        return max(0.5, 1.5 * speed / self.spec.a_max_m_s2)

    def _plan_from(self, here: dict[int, np.ndarray], tau_s: float) -> MissionPlan:
        if self.collect is not None:
            return self.collect.replan(self.plan, here, self.aps)
        return replan_from(self.spec, self.plan, here, tau_s, self.obstacles)

    # -- collect missions (companion.collect_watch) --------------------------------------------
    def _collect_tick(self, tau_s: float) -> str | None:
        """Members that must go home leave the flight and the others replan over their
        sensors (the handoff); a sensor left incomplete after its pass asks for a replan."""
        assert self.collect is not None
        gone = self.collect.returning(self.aps)
        for sysid, why, rtl in gone:
            self._leave(sysid, why, rtl)
        if not self.aps:
            return self._end("failed", "every vehicle left the flight: "
                             + "; ".join(f"sysid {s}: {why}" for s, why, _ in gone))
        if gone:
            self.replanner.request(f"sysid {[s for s, _, _ in gone]} left the flight: its "
                                   f"sensors go to sysid {sorted(self.aps)}")
        elif not self.replanner.busy and not self.replanner.pending:
            why = self.collect.incomplete(self.plan, tau_s)
            if why:
                self.replanner.request(why)
        return None

    def _leave(self, sysid: int, why: str, rtl: bool) -> None:
        ap, mon = self.aps.pop(sysid), self.monitors.pop(sysid)
        self.left[sysid] = (ap, mon)
        if mon.on_sample in ap.position_listeners:
            ap.position_listeners.remove(mon.on_sample)
        if rtl:  # not from the setpoint loop: the mode's confirmation takes a while
            threading.Thread(target=self._rtl, args=(ap,), daemon=True).start()
        self._update(event=f"sysid {sysid} leaves the flight: {why}")

    def _rtl(self, ap: Autopilot) -> None:
        try:
            ap.set_mode("RTL")
        except AutopilotError as exc:
            self._update(event=f"sysid {ap.sysid}: RTL not confirmed: {exc}")

    def _start_plan(self, plan: MissionPlan, now: float, warp: TimeWarp) -> None:
        """Fly ``plan`` from its start, every vehicle at one common time."""
        self.plan = plan
        for mon in self.monitors.values():
            mon.reset_log()
        warp.restart(now)
        if self._paused_by_operator:
            warp.ramp_to(now, 0.0, 0.0)
        figures = tuple(plan_figures(plan)) if self.collect is None else tuple(
            v.model_dump() for v in vehicle_figures(plan, auto=False))  # new routes, visits
        dropped = plan.info.get("uncollected") or []
        left = f"; left uncollected (the batteries cannot carry them): {', '.join(dropped)}" \
            if dropped else ""
        self._update(event=f"replanned: {plan.duration_s:.1f} s to go{left}", phase="tracking",
                     vehicles=figures)

