"""The companion service: links, router, autopilots, missions; what the API and CLI drive.

With ``signing_keys`` (a key store directory) the router checks signatures per vehicle
(companion.signing_gate) and each Autopilot signs with its vehicle's key.

Threads: one reader per link (routing happens there), one housekeeping loop at 10 Hz of
vehicle time (our heartbeats at 1 Hz, telemetry rates, GCS-link watch), one per flying mission.
Every public method returns quickly; none is called from inside the event loop with blocking
work except through ``run_in_threadpool`` (see companion.api.deps).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.autopilot import Autopilot, AutopilotError
from companion.clock import Clock, Periodic, raise_thread_priority
from companion.executor import Command, ExecutorSettings, MissionRun, measure_frame
from companion.link import Frame, Link, open_transport
from companion.mission.collect import battery_wh, plan_collect
from companion.mission_store import ACTIVE, MissionRecord, MissionStore
from companion.planner import MissionPlan, MissionSpec, ObstacleSpec, mission_frame, plan_mission
from companion.router import Router
from companion.settings import CompanionSettings
from companion.signing_gate import SigningGate
from ecoswarm_common.keys import KeyStore

log = logging.getLogger(__name__)
M = mavlink2
RATE_REQUESTS = frozenset({M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM, M.MAVLINK_MSG_ID_COMMAND_LONG})


class ServiceError(RuntimeError):
    """An operator request that cannot be done now; ``status`` is the HTTP status to answer."""

    def __init__(self, message: str, status: int = 409, field: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.field = field


class CompanionService:
    def __init__(self, settings: CompanionSettings) -> None:
        self.settings = settings
        self.clock = Clock(settings.speedup)
        keys = KeyStore(settings.signing_keys).load_all() if settings.signing_keys else {}
        self.signing_keys = keys
        self.router = Router(on_local=self._on_local, gate=SigningGate(keys))
        self.links: list[Link] = []
        self.autopilots: list[Autopilot] = []
        self._ap_of_link: dict[Link, Autopilot] = {}
        self.gcs_heartbeat_s: float | None = None
        self.store = MissionStore(settings.state_dir / "missions" if settings.state_dir else None)
        self._specs: dict[str, tuple[MissionSpec, MissionPlan]] = {}
        self.runs: dict[str, MissionRun] = {}
        self._rates_due: set[int] = set()
        self._start_lock = threading.Lock()
        self._stop = threading.Event()
        self._house = threading.Thread(target=self._housekeeping, name="housekeeping",
                                       daemon=True)
        self.exec_settings = ExecutorSettings(
            gcs_loss_action=settings.gcs_loss_action,
            replan_deviation_m=settings.replan_deviation_m,
            replan_after_s=settings.replan_after_s, max_replans=settings.max_replans,
            takeoff_timeout_s=settings.takeoff_timeout_s, min_battery_pct=settings.min_battery_pct)

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> None:
        for i, uri in enumerate(self.settings.autopilots):
            link = Link(f"autopilot{i}", "autopilot", open_transport(uri), self.router.handle)
            ap = Autopilot(uri, self.router, self.clock, self.settings.link_timeout_s,
                           self.signing_keys)
            self._ap_of_link[link] = ap
            self.autopilots.append(ap)
            self._add(link)
        for i, uri in enumerate(self.settings.gcs):
            self._add(Link(f"gcs{i}", "gcs", open_transport(uri), self.router.handle))
        self._house.start()

    def _add(self, link: Link) -> None:
        self.links.append(link)
        self.router.add(link)
        link.start()

    def stop(self) -> None:
        self._stop.set()
        for run in self.runs.values():
            run.stop_event.set()
        for link in self.links:
            link.close()

    # -- receive ---------------------------------------------------------------------------------
    def _on_local(self, link: Link, frame: Frame) -> None:
        msg = frame.msg
        if msg is None:
            return
        if link.role == "autopilot":
            ap = self._ap_of_link[link]
            if ap.sysid is None or frame.src_system == ap.sysid:
                ap.on_message(msg)
            return
        if frame.msg_id == M.MAVLINK_MSG_ID_HEARTBEAT and msg.type == M.MAV_TYPE_GCS:
            self.gcs_heartbeat_s = self.clock.now_s()
        elif frame.msg_id in RATE_REQUESTS and (
                frame.msg_id == M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM
                or msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL):
            # a GCS changed the streams on our link: re-assert what the companion needs
            target = getattr(msg, "target_system", 0)
            self._rates_due.update(ap.sysid for ap in self.autopilots
                                   if ap.sysid is not None and target in (0, ap.sysid))

    # -- housekeeping ---------------------------------------------------------------------------
    def _housekeeping(self) -> None:
        raise_thread_priority()
        loop = Periodic(self.clock, 10.0)
        k = 0
        rates_set: set[int] = set()
        while not self._stop.is_set():
            loop.wait()
            k += 1
            for ap in self.autopilots:
                if ap.sysid is None:
                    continue
                if k % 10 == 0:
                    ap.heartbeat()
                if ap.connected and (ap.sysid not in rates_set or ap.sysid in self._rates_due):
                    self._rates_due.discard(ap.sysid)
                    try:
                        self._set_rates(ap)
                        rates_set.add(ap.sysid)
                    except AutopilotError as exc:
                        log.warning("telemetry rates: %s", exc)
                if not ap.connected:
                    rates_set.discard(ap.sysid)

    def _set_rates(self, ap: Autopilot) -> None:
        ap.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.settings.position_rate_hz)
        ap.set_message_interval(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                self.settings.position_rate_hz)
        ap.set_message_interval(M.MAVLINK_MSG_ID_BATTERY_STATUS, 5.0)
        ap.set_message_interval(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0)

    # -- views -----------------------------------------------------------------------------------
    def gcs_state(self) -> str:
        if not self.settings.gcs:
            return "none"
        if self.gcs_heartbeat_s is None:
            return "waiting"
        return "lost" if self.gcs_lost() else "connected"

    def gcs_lost(self) -> bool:
        t = self.gcs_heartbeat_s
        return t is not None and self.clock.now_s() - t > self.settings.gcs_timeout_s

    def autopilot(self, sysid: int) -> Autopilot | None:
        return next((ap for ap in self.autopilots if ap.sysid == sysid), None)

    def known_sysids(self) -> list[int]:
        return [ap.sysid for ap in self.autopilots if ap.sysid is not None]

    # -- planning ------------------------------------------------------------------------------
    def check_sysids(self, spec: MissionSpec) -> None:
        for i, v in enumerate(spec.vehicles):
            if self.autopilot(v.sysid) is None:
                raise ServiceError(f"unknown sysid {v.sysid} (known: {self.known_sysids()})",
                                   422, f"vehicles[{i}].sysid")

    def plan(self, spec: MissionSpec) -> MissionPlan:
        """Plan from the vehicles' current positions (blocking: call it in a worker thread)."""
        self.check_sysids(spec)
        frame = mission_frame(spec)
        starts = {}
        probe = MissionPlan(frame, (), None, None)  # only its frame is used
        for v in spec.vehicles:
            ap = self.autopilot(v.sysid)
            if ap is None or not ap.connected or ap.frame_pair is None:
                continue
            vf = measure_frame(ap, probe)
            p = vf.to_enu(ap.position_ned() or (0.0, 0.0, 0.0))
            flying = ap.armed and ap.landed is False
            alt = v.waypoints[0].alt_m if v.waypoints else spec.altitude_m
            starts[v.sysid] = np.array([p[0], p[1], p[2] if flying else alt])
        if spec.kind == "collect":
            return plan_collect(spec, frame, starts, self.batteries_wh(spec))
        return plan_mission(spec, frame, starts)

    def batteries_wh(self, spec: MissionSpec) -> dict[int, float]:
        """Each vehicle's battery (Wh) unless the mission sets it: its BATT_CAPACITY × its
        airframe's nominal voltage (blocking: a parameter read)."""
        out = {}
        for v in spec.vehicles:
            ap = self.autopilot(v.sysid)
            if v.battery_wh is None:
                mah = ap.read_param("BATT_CAPACITY") if ap is not None and ap.connected else None
                out[v.sysid] = battery_wh(mah)
        return out

    def create_mission(self, request: dict, spec: MissionSpec,
                       figures: Callable[[MissionPlan], tuple[dict, ...]]) -> MissionRecord:
        plan = self.plan(spec)
        rec = self.store.create(spec.name, request, figures(plan))
        self._specs[rec.id] = (spec, plan)
        return rec

    # -- mission control -------------------------------------------------------------------------
    def start_mission(self, mission_id: str, spec_of: Callable[[dict], MissionSpec]) -> None:
        with self._start_lock:  # two /start calls must not both pass the checks
            self._start_mission(mission_id, spec_of)

    def _start_mission(self, mission_id: str, spec_of: Callable[[dict], MissionSpec]) -> None:
        rec = self.store.get(mission_id)
        if rec.state != "planned":
            raise ServiceError(f"mission {mission_id} is {rec.state}: only a planned mission "
                               "can start (create a new one)")
        busy = [r.id for r in self.store.all() if r.state in ACTIVE]
        if busy:
            raise ServiceError(f"mission {busy[0]} is still active")
        if mission_id not in self._specs:  # planned before a restart: plan again, now
            spec = spec_of(rec.request)
            self._specs[mission_id] = (spec, self.plan(spec))
        spec, plan = self._specs[mission_id]
        aps = {}
        planned = {vp.sysid for vp in plan.vehicles}  # a collect plan may leave some out
        for v in spec.vehicles:
            if v.sysid not in planned:
                continue
            ap = self.autopilot(v.sysid)
            if ap is None or not ap.connected:
                raise ServiceError(f"sysid {v.sysid} is not connected", 409)
            aps[v.sysid] = ap
        run = MissionRun(mission_id, spec, plan, aps, self.clock, self.store,
                         self.exec_settings, self.gcs_lost)
        self.runs[mission_id] = run
        self.store.update(mission_id, state="flying", phase="preflight")
        run.start()

    def share_progress(self, mission_id: str, remaining_kb: dict[int, float]) -> None:
        """The GCS's farm progress for a running collect mission (companion.collect_watch)."""
        run = self.runs.get(mission_id)
        if run is None or not run.is_alive() or run.collect is None:
            raise ServiceError(f"mission {mission_id} is not a collect mission in flight")
        run.collect.share(remaining_kb)

    def command(self, mission_id: str, kind: str, obstacle: ObstacleSpec | None = None,
                sensors: tuple[int, ...] = ()) -> None:
        rec = self.store.get(mission_id)
        run = self.runs.get(mission_id)
        if rec.state not in ACTIVE or run is None or not run.is_alive():
            raise ServiceError(f"mission {mission_id} is {rec.state}, not flying or paused")
        if kind == "pause" and rec.state == "paused":
            raise ServiceError("mission is already paused")
        if kind == "resume" and rec.state != "paused":
            raise ServiceError("mission is not paused")
        run.commands.put(Command(kind, obstacle, sensors))
