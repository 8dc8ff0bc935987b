"""A collect mission flown by one companion per vehicle, as on board (issue 13 item 3).

``companion_urls`` (gcs.core.config) names several companions, each driving its own vehicle
(``GET /api/v1/health`` says which sysid). ``MembersCoordinator`` is the GCS's part:

- **Assignment, once for the formation** (``gcs.member_plan.formation_assignment``, in a
  spawned process): who takes which sensors, in which order, on which layer. Each member's
  companion gets a one-vehicle collect mission — every sensor of the farm (the reports are by
  farm index), its ``member`` share (layer, its sensors in order), its battery — plans its own
  pass points, dwells and trajectory on board and flies it with its ordinary executor; it lands
  at its own end.
- **Progress shared through the GCS link**: every second the farm's progress as the GCS folds
  every vehicle's reports (``/farm/progress``) is pushed to each flying member
  (``POST /missions/{id}/farm``): it skips a sensor another member completed. A member replans
  its own route on board (a sensor of its own left incomplete, a deviation).
- **Handoff**: a member whose mission ended (its link lost, its battery at the reserve, a
  failsafe: its companion's record says so; or its companion stopped answering) while sensors
  of its share are not complete: the remaining members get every incomplete sensor
  (``handoff_assignment``: ``replan_collection`` from where they are, with what their
  batteries hold) and each its new share (``POST /missions/{id}/assignment``: it replans on
  board from where it is). The events say who left and who took what.
- **Common start**: each member holds at its layer after its take-off (paused as soon as it
  tracks) until every member is up, then all go together (a single companion's formation
  waits for its highest layer the same way: the layers keep the separation only once all are
  up).
- **Separation**: no companion sees the others' vehicles, so the GCS measures it from the
  telemetry (both armed and above ``AIRBORNE_M``).

The run is ``running`` while a member is active; then ``done`` when every sensor is
complete, else ``failed`` naming what is left.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from companion.mission.plan import Fix
from ecoswarm_common.sensor_report import farm_progress
from gcs.core.errors import CompanionError, Conflict, GcsError, PlanFailed
from gcs.member_plan import (
    Assignment,
    Refused,
    Share,
    formation_assignment,
    handoff_assignment,
    local_m,
    solve,
)
from gcs.telemetry.hub import TelemetryHub

WATCH_PERIOD_S = 0.2  # separation from telemetry
SHARE_PERIOD_S = 1.0  # progress pushed, member records read
AIRBORNE_M = 1.0  # above home: counted in the separation
SETTLE_S = 5.0  # no member active this long (wall) with sensors left: the run failed
ACTIVE = ("planned", "flying", "paused")
TAKES_MORE = ("preflight", "takeoff", "tracking", "replanning")  # a member's phases


@dataclass
class Member:
    sysid: int
    url: str
    share: Share
    battery_wh: float
    companion_id: str | None = None
    record: dict = field(default_factory=dict)
    state: str = "planned"  # its companion's mission state, or "lost"
    unanswered_since: float | None = None

    @property
    def active(self) -> bool:
        return self.state in ACTIVE

    @property
    def takes_more(self) -> bool:
        return self.state == "flying" and self.record.get("phase") in TAKES_MORE


@dataclass
class MembersRun:
    mission_id: int
    body: dict
    members: dict[int, Member]
    assignment: Assignment
    events: list[str] = field(default_factory=list)
    min_separation_m: float | None = None
    handoffs: int = 0
    idle_since: float | None = None
    task: asyncio.Task | None = None
    state: str = "running"
    message: str = ""
    released: bool = False  # the common start: every member at its layer, then all go


class MembersCoordinator:
    """Owned by ``gcs.execution.Executor``; ``post``/``get`` are its companion calls."""

    def __init__(self, hub: TelemetryHub, urls: list[str], post, get) -> None:  # noqa: ANN001
        self.hub, self.urls = hub, [u.rstrip("/") for u in urls]
        self._post, self._get = post, get
        self._pool: ProcessPoolExecutor | None = None

    def _solver(self) -> ProcessPoolExecutor:
        if self._pool is None:  # spawned: this process has threads
            self._pool = ProcessPoolExecutor(max_workers=1,
                                             mp_context=mp.get_context("spawn"))
        return self._pool

    async def _solve(self, fn, *args) -> Assignment:  # noqa: ANN001
        """``fn(*args)`` in the solver process; a refusal is a ``PlanFailed`` (422)."""
        out = await asyncio.wrap_future(self._solver().submit(solve, fn, *args))
        if isinstance(out, Refused):
            raise PlanFailed(out.message, field=out.field)
        return out

    # -- start ---------------------------------------------------------------------------------
    async def drivers(self) -> dict[int, str]:
        """sysid → the companion that drives it (each companion's health)."""
        out: dict[int, str] = {}
        for url in self.urls:
            try:
                h = await self._get(url, "/api/v1/health")
            except GcsError:
                continue
            for v in h.get("vehicles", []):
                if v.get("sysid") is not None:
                    out.setdefault(int(v["sysid"]), url)
        return out

    async def start(self, mission_id: int, body: dict) -> MembersRun:
        drivers = await self.drivers()
        sysids = [v["sysid"] for v in body["vehicles"]]
        missing = [s for s in sysids if s not in drivers]
        if missing:
            raise Conflict(f"no companion of companion_urls drives sysid {missing} "
                           f"(they drive {sorted(drivers)})", field="vehicles")
        for i, s in enumerate(sysids):  # a companion flies one mission at a time
            other = next((t for t in sysids[:i] if drivers[t] == drivers[s]), None)
            if other is not None:
                raise Conflict(f"sysid {other} and {s} are both driven by {drivers[s]}: one "
                               "companion per vehicle (companion_urls)", field="vehicles")
        batteries = {}
        for v in body["vehicles"]:
            batteries[v["sysid"]] = v.get("battery_wh") or (await self._get(
                drivers[v["sysid"]], f"/api/v1/vehicles/{v['sysid']}/battery"))["battery_wh"]
        assignment = await self._solve(formation_assignment, body, self._fixes(sysids),
                                       batteries)
        members = {sh.sysid: Member(sh.sysid, drivers[sh.sysid], sh, batteries[sh.sysid])
                   for sh in assignment.shares if sh.sensors}
        run = MembersRun(mission_id, body, members, assignment)
        for m in members.values():  # each plans its share on board
            r = await self._post(m.url, "/api/v1/missions", self._member_body(body, m))
            m.companion_id = str(r["id"])
        started = await asyncio.gather(*(
            self._post(m.url, f"/api/v1/missions/{m.companion_id}/start", {})
            for m in members.values()), return_exceptions=True)
        failed = [(m, r) for m, r in zip(members.values(), started, strict=True)
                  if isinstance(r, BaseException)]
        if failed:  # nobody flies a part of a formation that did not start
            await asyncio.gather(*(
                self._post(m.url, f"/api/v1/missions/{m.companion_id}/abort", {})
                for m, r in zip(members.values(), started, strict=True)
                if not isinstance(r, BaseException)), return_exceptions=True)
            m, exc = failed[0]
            raise CompanionError(f"sysid {m.sysid}'s companion did not start its share: "
                                 f"{getattr(exc, 'message', exc)}")
        # the common start: each holds at its layer once up (the pause waits for tracking)
        # until every member is there (_release), as a single companion's formation does
        held = await asyncio.gather(*(
            self._post(m.url, f"/api/v1/missions/{m.companion_id}/pause", {})
            for m in members.values()), return_exceptions=True)
        for m, r in zip(members.values(), held, strict=True):
            if isinstance(r, BaseException):
                self._event(run, f"sysid {m.sysid} not held at its layer: "
                            f"{getattr(r, 'message', r)}")
        self._event(run, "assigned: " + "; ".join(
            f"sysid {m.sysid} (layer {m.share.layer}): {self._names(run, m.share.sensors)}"
            for m in members.values()))
        run.task = asyncio.create_task(self._watch(run))
        return run

    @staticmethod
    def _member_body(body: dict, m: Member) -> dict:
        vehicle = next(v for v in body["vehicles"] if v["sysid"] == m.sysid)
        return {**body, "auto_estimate": False,
                "vehicles": [{**vehicle, "battery_wh": m.battery_wh}],
                "member": {"layer": m.share.layer, "sensors": list(m.share.sensors)}}

    def _fixes(self, sysids: list[int]) -> dict[int, Fix]:
        out = {}
        for s in sysids:
            st = self.hub.vehicles.get(s)
            if st is not None and st.lat is not None and st.connected():
                out[s] = Fix(st.lat, st.lon, st.relative_alt_m,
                             bool(st.armed and (st.relative_alt_m or 0.0) > AIRBORNE_M))
        return out

    # -- in flight -----------------------------------------------------------------------------
    async def _watch(self, run: MembersRun) -> None:
        last_share = 0.0
        while run.state == "running":
            await asyncio.sleep(WATCH_PERIOD_S)
            self._separation(run)
            if time.monotonic() - last_share < SHARE_PERIOD_S:
                continue
            last_share = time.monotonic()
            try:
                await self._share_and_read(run)
                await self._release(run)
                await self._handoff(run)
                self._conclude(run)
            except Exception as exc:  # noqa: BLE001 - the watch must outlive one bad tick
                self._event(run, f"coordinator: {type(exc).__name__}: {exc}")

    def remaining_kb(self, run: MembersRun) -> dict[int, float]:
        """kB each of the mission's sensors still holds, as the vehicles report it."""
        rows = {r["index"]: r for r in farm_progress(
            {s: v.sensors for s, v in self.hub.vehicles.items()})["sensors"]}
        out = {}
        for i, s in enumerate(run.body["sensors"]):
            r = rows.get(i)
            out[i] = s["data_kb"] if r is None or r["remaining_kb"] is None \
                else float(r["remaining_kb"])
        return out

    async def _share_and_read(self, run: MembersRun) -> None:
        left = self.remaining_kb(run)
        for m in run.members.values():
            if not m.active:
                continue
            with contextlib.suppress(GcsError):  # it may just have ended
                await self._post(m.url, f"/api/v1/missions/{m.companion_id}/farm",
                                 {"remaining_kb": {str(i): kb for i, kb in left.items()}})
            try:
                m.record = await self._get(m.url, f"/api/v1/missions/{m.companion_id}")
                m.state, m.unanswered_since = m.record["state"], None
            except GcsError as exc:
                now = time.monotonic()
                m.unanswered_since = m.unanswered_since or now
                if now - m.unanswered_since > 3.0:
                    m.state = "lost"
                    m.record = {**m.record, "reason": f"companion not answering: {exc}"}
            if m.state == "done":
                self._event(run, f"sysid {m.sysid} flew its share and landed")
            elif not m.active:
                self._event(run, f"sysid {m.sysid} leaves the formation: its mission "
                            f"{m.state}: {m.record.get('reason') or m.record.get('phase')}")

    async def _release(self, run: MembersRun) -> None:
        """Every active member up at its layer and holding: all go at once (a member that
        ended before is not waited for)."""
        if run.released:
            return
        active = [m for m in run.members.values() if m.active]
        if not active or not all(m.state == "paused" and m.record.get("phase") == "tracking"
                                 for m in active):
            return
        run.released = True
        await asyncio.gather(*(self._post(m.url, f"/api/v1/missions/{m.companion_id}/resume",
                                          {}) for m in active), return_exceptions=True)
        self._event(run, f"sysid {[m.sysid for m in active]} at their layers: go")

    async def _handoff(self, run: MembersRun) -> None:
        left = self.remaining_kb(run)
        gone = [m for m in run.members.values() if not m.active
                and any(left[i] > 1e-3 for i in m.share.sensors)]
        takers = [m for m in run.members.values() if m.takes_more]
        if not gone or not takers:
            return
        here, energy = {}, {}
        for m in takers:
            st = self.hub.vehicles[m.sysid]
            here[m.sysid] = local_m(run.assignment.plan, Fix(st.lat, st.lon, st.relative_alt_m))
            if st.battery_pct is not None:
                energy[m.sysid] = m.battery_wh * st.battery_pct / 100.0
        handed = sorted({i for m in gone for i in m.share.sensors if left[i] > 1e-3})
        try:
            new = await self._solve(handoff_assignment, run.assignment.plan, here, left, energy)
        except PlanFailed as exc:  # named in the log, the others fly on
            self._event(run, f"handoff of {self._names(run, handed)} failed: {exc.message}")
            for m in gone:
                m.share = Share(m.sysid, m.share.layer, ())
            return
        run.handoffs += 1
        for m in gone:
            m.share = Share(m.sysid, m.share.layer, ())
        took = []
        for sh in new.shares:
            m = run.members[sh.sysid]
            if set(sh.sensors) == {i for i in m.share.sensors if left[i] > 1e-3}:
                m.share = sh  # what it still has to do: no stop, no replan on board
                took.append(f"sysid {sh.sysid} keeps its own")
                continue
            try:
                await self._post(m.url, f"/api/v1/missions/{m.companion_id}/assignment",
                                 {"sensors": list(sh.sensors)})
            except GcsError as exc:
                self._event(run, f"sysid {m.sysid} refused its new share: {exc.message}")
                continue
            m.share = sh
            took.append(f"sysid {sh.sysid} takes {self._names(run, sh.sensors)}")
        dropped = f"; left uncollected: {', '.join(new.uncollected)}" if new.uncollected else ""
        self._event(run, f"handoff of {self._names(run, handed)} from sysid "
                    f"{[m.sysid for m in gone]}: " + "; ".join(took) + dropped)

    def _conclude(self, run: MembersRun) -> None:
        if any(m.active for m in run.members.values()):
            run.idle_since = None
            return
        left = {i: kb for i, kb in self.remaining_kb(run).items() if kb > 1e-3}
        if not left:
            run.state, run.message = "done", "every sensor's data collected"
            self._event(run, run.message)
            return
        run.idle_since = run.idle_since or time.monotonic()
        if time.monotonic() - run.idle_since > SETTLE_S:  # the last reports may lag
            names = [run.body["sensors"][i].get("name") or f"S{i + 1}" for i in left]
            run.state = "failed"
            run.message = (f"every member ended with {len(left)} sensors not complete: "
                           f"{', '.join(names)}")
            self._event(run, run.message)

    def _separation(self, run: MembersRun) -> None:
        plan = run.assignment.plan
        pts = []
        for s in run.members:
            st = self.hub.vehicles.get(s)
            if st is None or st.lat is None or not st.armed or \
                    (st.relative_alt_m or 0.0) <= AIRBORNE_M:
                continue
            pts.append(local_m(plan, Fix(st.lat, st.lon, st.relative_alt_m)))
        for i, a in enumerate(pts):
            for b in pts[i + 1:]:
                d = float(np.linalg.norm(a - b))
                if run.min_separation_m is None or d < run.min_separation_m:
                    run.min_separation_m = d

    # -- operator and views --------------------------------------------------------------------
    async def act(self, run: MembersRun, action: str) -> None:
        errors = []
        for m in run.members.values():
            if m.active:
                try:
                    await self._post(m.url, f"/api/v1/missions/{m.companion_id}/{action}", {})
                except GcsError as exc:
                    errors.append(f"sysid {m.sysid}: {exc.message}")
        if action in ("abort", "return-home"):
            run.state = "aborted"
            self._event(run, f"operator {action}")
        if errors:
            raise Conflict("; ".join(errors), field="action")

    def view(self, run: MembersRun) -> dict:
        vs, measured, replans = [], {}, run.handoffs
        for m in run.members.values():
            st = self.hub.vehicles.get(m.sysid)
            vs.append({"sysid": m.sysid, "current_item": None, "items": None,
                       "fraction": m.record.get("progress"), "mode": st.mode if st else None,
                       "armed": st.armed if st else None, "companion": m.url,
                       "companion_mission": m.companion_id, "member_state": m.state,
                       "layer": m.share.layer, "sensors": list(m.share.sensors),
                       "reason": m.record.get("reason")})
            mine = (m.record.get("measured") or {}).get(str(m.sysid))
            if mine is not None:
                measured[str(m.sysid)] = mine
            replans += int(m.record.get("replans") or 0)
        return {"mission_id": run.mission_id, "state": run.state, "via": "companions",
                "message": run.message or (run.events[-1] if run.events else ""),
                "vehicles": vs, "measured": measured, "min_separation_m": run.min_separation_m,
                "replans": replans, "handoffs": run.handoffs, "events": list(run.events)}

    @staticmethod
    def _names(run: MembersRun, idx) -> str:  # noqa: ANN001
        sensors = run.body["sensors"]
        return ", ".join(sensors[i].get("name") or f"S{i + 1}" for i in idx) if idx else "none"

    @staticmethod
    def _event(run: MembersRun, text: str) -> None:
        run.events.append(text)

    async def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
