"""Mission execution: through the companion's HTTP API, or as a plain MAVLink waypoint mission
(AUTO) to any ArduCopter-compatible autopilot when there is no companion.

``via="auto"`` picks the companion when ``companion_url`` is set and its health answers, else
MAVLink. Pause = LOITER (hold in place), resume = AUTO (continues the current item), abort =
LOITER and forget, return-home = RTL; through the companion these are its own endpoints.
A companion that stops answering turns a running mission ``lost`` (its vehicles are on their
own failsafes); when it answers again its own verdict (e.g. ``failed`` after a restart) wins.

With ``companion_urls`` (one companion per vehicle) a collect mission is flown ``via
"companions"``: the GCS assigns the sensors and coordinates the members (``gcs.members``).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

import httpx

from gcs.core.errors import (
    CommandRejected,
    CompanionError,
    Conflict,
    GcsError,
    VehicleUnavailable,
)
from gcs.members import MembersCoordinator, MembersRun
from gcs.missions.items import vehicle_items
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

ACTIONS = ("start", "pause", "resume", "abort", "return-home")
# POST /missions plans before it answers: above the planners' 20 s solver wall
# (companion.planning.scenario time_limit_s) plus corridor and energy estimates
PLAN_TIMEOUT_S = 60.0


@dataclass
class Run:
    mission_id: int
    via: str
    sysids: list[int]
    state: str = "uploading"
    companion_id: str | None = None
    message: str = ""
    counts: dict[int, int] = field(default_factory=dict)
    flown: bool = False  # seen armed since the start
    # MAVLink runs: per sysid (energy used, Wh, at the start; vehicle time_boot_ms) and
    # the figures measured once all have landed and disarmed (the companion measures its own)
    energy_start: dict[int, tuple[float, float]] = field(default_factory=dict)
    measured: dict[str, dict] = field(default_factory=dict)
    members: MembersRun | None = None  # via "companions" (gcs.members)


class Executor:
    def __init__(self, hub: TelemetryHub, commander: Commander, companion_url: str = "",
                 client: httpx.AsyncClient | None = None, companion_token: str = "",
                 companion_urls: list[str] | None = None) -> None:
        self.hub, self.cmd = hub, commander
        urls = list(companion_urls or ())
        # one companion for every vehicle (as before), or the only one of companion_urls
        self.companion_url = (companion_url or (urls[0] if len(urls) == 1 else "")).rstrip("/")
        self.client = client or httpx.AsyncClient(timeout=5.0)
        if companion_token:  # the companion API's bearer token (companion/api/auth.py)
            self.client.headers["Authorization"] = f"Bearer {companion_token}"
        self.runs: dict[int, Run] = {}
        self.members = MembersCoordinator(
            hub, urls, lambda base, path, body: self._post(path, body, PLAN_TIMEOUT_S, base),
            self._get) if urls else None

    async def companion_available(self) -> bool:
        if not self.companion_url:
            return False
        try:
            r = await self.client.get(f"{self.companion_url}/api/v1/health", timeout=1.0)
            return r.status_code == 200
        except httpx.HTTPError:
            return False

    async def start(self, mission_id: int, body: dict, via: str = "auto") -> Run:
        current = self.runs.get(mission_id)
        if current and current.state in ("uploading", "running", "paused"):
            raise Conflict(f"mission {mission_id} is already {current.state}", field="id")
        if self.members is not None and body.get("kind") == "collect" and via != "mavlink":
            via = "companions"  # one companion per vehicle: gcs.members
        if via == "auto":
            via = "companion" if await self.companion_available() else "mavlink"
        if via == "companion" and not self.companion_url:
            raise Conflict("no companion configured (ECOSWARM_GCS_COMPANION_URL)", field="via")
        if via == "mavlink" and body.get("kind") == "collect":
            raise Conflict("a collect mission is planned and flown by the companion (it "
                           "replans from the sensors' progress); no companion answers", field="via")
        sysids = [v["sysid"] for v in body["vehicles"]]
        missing = [s for s in sysids if s not in self.hub.vehicles
                   or not self.hub.vehicles[s].connected()]
        if via == "mavlink" and missing:
            raise VehicleUnavailable(f"vehicle(s) {missing} not connected", field="vehicles")
        run = self.runs[mission_id] = Run(mission_id, via, sysids)
        try:
            if via == "companions":
                assert self.members is not None
                run.members = await self.members.start(mission_id, body)
            elif via == "companion":
                await self._start_companion(run, body)
            else:
                await asyncio.gather(*(self._start_mavlink(run, body, s) for s in sysids))
        except GcsError as exc:
            run.state, run.message = "failed", exc.message
            raise
        run.state = "running"
        return run

    async def _start_mavlink(self, run: Run, body: dict, sysid: int) -> None:
        st = self.hub.vehicles[sysid]
        if st.lat is None or st.alt_amsl_m is None:
            raise VehicleUnavailable(f"vehicle {sysid} has no position yet", field="vehicles")
        if st.armed and st.landed_state not in (None, 1):
            raise Conflict(f"vehicle {sysid} is flying: land it or use go-to", field="vehicles")
        home = (st.lat, st.lon, st.alt_amsl_m - (st.relative_alt_m or 0.0))
        items = vehicle_items(body, sysid, home)
        await self.cmd.upload_mission(sysid, items)
        run.counts[sysid] = len(items)
        run.energy_start[sysid] = (st.energy_used_wh, st.time_boot_ms)
        await self.cmd.set_mode(sysid, "GUIDED")
        if not st.armed:
            await self.cmd.arm(sysid, True)
        await self.cmd.set_mode(sysid, "AUTO")

    async def _start_companion(self, run: Run, body: dict) -> None:
        # the stored body as the shared schema dumps it: every field (allocation,
        # separation_m, dt_s, sensors, ...), the companion validates it with the same model
        r = await self._post("/api/v1/missions", body, timeout_s=PLAN_TIMEOUT_S)
        run.companion_id = str(r["id"])
        await self._post(f"/api/v1/missions/{run.companion_id}/start", {},
                         timeout_s=PLAN_TIMEOUT_S)  # plans again after a restart

    async def _get(self, base: str, path: str) -> dict:
        """GET a companion's ``path`` (``base``: its URL); CompanionError when it fails."""
        try:
            r = await self.client.get(f"{base}{path}", timeout=2.0)
        except httpx.HTTPError as exc:
            raise CompanionError(f"companion {base} unreachable: {type(exc).__name__}") \
                from None
        if r.status_code >= 400:
            raise CompanionError(f"companion {base} refused {path} ({r.status_code}): "
                                 f"{r.text[:500]}")
        return r.json()

    async def _post(self, path: str, payload: dict, timeout_s: float | None = None,
                    base: str | None = None) -> dict:
        try:
            r = await self.client.post(f"{base or self.companion_url}{path}", json=payload,
                                       timeout=timeout_s or self.client.timeout)
        except httpx.TimeoutException:
            raise CompanionError(f"companion did not answer {path} in time") from None
        except httpx.HTTPError as exc:
            raise CompanionError(f"companion unreachable: {type(exc).__name__} {exc}") from None
        if r.status_code >= 400:
            try:
                detail = r.json()
            except ValueError:
                detail = r.text
            raise CompanionError(f"companion refused {path} ({r.status_code}): {detail}")
        return r.json() if r.content else {}

    async def act(self, mission_id: int, action: str) -> Run:
        run = self.runs.get(mission_id)
        if run is None or run.state in ("failed",):
            raise Conflict(f"mission {mission_id} is not running", field="id")
        if run.members is not None:
            assert self.members is not None
            await self.members.act(run.members, action)
        elif run.via == "companion":
            await self._post(f"/api/v1/missions/{run.companion_id}/{action}", {})
        else:
            mode = {"pause": "LOITER", "resume": "AUTO", "abort": "LOITER",
                    "return-home": "RTL"}[action]
            errors = []
            for sysid, res in zip(run.sysids, await asyncio.gather(
                    *(self.cmd.set_mode(s, mode) for s in run.sysids), return_exceptions=True),
                    strict=True):
                if isinstance(res, Exception):
                    errors.append(f"vehicle {sysid}: {res}")
            if errors:
                raise CommandRejected("; ".join(errors), field="action")
        run.state = {"pause": "paused", "resume": "running", "abort": "aborted",
                     "return-home": "returning"}[action]
        return run

    async def progress(self, mission_id: int) -> dict:
        run = self.runs.get(mission_id)
        if run is None:
            return {"mission_id": mission_id, "state": "idle", "via": None, "vehicles": []}
        if run.members is not None:
            assert self.members is not None
            out = self.members.view(run.members)
            run.state = out["state"]
            return out
        if run.via == "companion" and run.state not in ("failed",):
            return await self._companion_progress(run)
        return self._mavlink_progress(run)

    async def _companion_progress(self, run: Run) -> dict:
        """The companion's own view: state, phase and progress of the flown trajectory."""
        try:
            r = await self.client.get(
                f"{self.companion_url}/api/v1/missions/{run.companion_id}", timeout=2.0)
            m = r.json() if r.status_code == 200 else {}
            why = f"companion answered {r.status_code}"
        except (httpx.HTTPError, ValueError) as exc:
            m, why = {}, f"companion not answering ({type(exc).__name__})"
        if m:
            run.state = {"flying": "running", "planned": "uploading"}.get(m["state"], m["state"])
            run.message = m.get("reason") or m.get("phase") or ""
        elif run.state in ("uploading", "running", "paused", "returning"):
            # the companion died or lost the record: the vehicles are on their own failsafes
            run.state, run.message = "lost", why
        vs = []
        for s in run.sysids:
            st = self.hub.vehicles.get(s)
            vs.append({"sysid": s, "current_item": None, "items": None,
                       "fraction": m.get("progress"), "mode": st.mode if st else None,
                       "armed": st.armed if st else None})
        # the formation figures the companion monitored in flight, for the operator
        flown = {k: m.get(k) for k in ("min_separation_m", "min_clearance_m", "tracking_rms_m",
                                       "tracking_max_m", "replans")}
        return {"mission_id": run.mission_id, "state": run.state, "via": run.via,
                "message": run.message if m else why, "vehicles": vs,
                "measured": m.get("measured") or {}, **flown}

    def _mavlink_progress(self, run: Run) -> dict:
        mission_id = run.mission_id
        vs = []
        for s in run.sysids:
            st = self.hub.vehicles.get(s)
            seq = st.mission_seq if st else None
            total = run.counts.get(s)
            vs.append({"sysid": s, "current_item": seq, "items": total,
                       "fraction": (min(1.0, seq / max(1, total - 1))
                                    if seq is not None and total else None),
                       "mode": st.mode if st else None, "armed": st.armed if st else None})
        run.flown = run.flown or any(v["armed"] for v in vs)
        if run.state in ("running", "returning") and run.flown and all(
                v["armed"] is False for v in vs):
            run.state = "done"
            for s, (e0, t0) in run.energy_start.items():
                st = self.hub.vehicles.get(s)
                t1 = st.time_boot_ms if st else None
                run.measured[str(s)] = {  # the GCS's view of the battery: arming to disarm
                    "energy_wh": st.energy_used_wh - e0 if st else None,
                    "duration_s": (t1 - t0) / 1000.0 if t0 is not None and t1 is not None
                    else None}  # vehicle time
        if run.state == "done":
            for v in vs:
                v["fraction"] = 1.0
        return {"mission_id": mission_id, "state": run.state, "via": run.via,
                "message": run.message, "vehicles": vs, "measured": run.measured}

    def member_shares(self) -> dict[int, int]:
        """Sensor index → the member whose share it is now, of the latest run via
        "companions" (empty without one)."""
        for run in reversed(list(self.runs.values())):
            if run.members is not None:
                return {i: m.sysid for m in run.members.members.values()
                        for i in m.share.sensors}
        return {}

    async def close(self) -> None:
        if self.members is not None:
            await self.members.close()
        await self.client.aclose()
