"""Bad links, measured: the fault proxy between GCS, companion and SITL at 10 % and 30 % loss,
and with mixed faults (10 % drop + 5 % duplicate + 5 % reorder + 50 ms jitter, ``MIXED``).

Three paths, each with ``FaultProxy`` applying one ``LinkFaults`` profile in each direction:

- ``gcs-sitl``: the GCS's own hub and commander (gcs.telemetry, the code behind its REST API)
  over TCP to the SITL: mission uploads, then GUIDED / arm / take-off / LAND cycles;
- ``gcs-companion-sitl``: the same GCS code over UDP to the companion, which routes to the
  SITL over TCP; both hops lossy;
- ``companion-sitl``: the companion flies a short GUIDED mission, streaming setpoints at
  25 Hz through the lossy TCP hop.

"The vehicle never does something it was not told": ecoswarm.reliability.vehicle_audit
watches the vehicle on its own direct TCP link and explains each change it made.
Times are wall seconds (``time.monotonic``) unless named ``_sim``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm.faultproxy import TO_TARGET, FaultProxy, Faults, LinkStats
from ecoswarm.reliability import Section
from ecoswarm.reliability.stack import free_udp_port
from ecoswarm.reliability.vehicle_audit import (
    EARTH_R_M,
    Audit,
    CommandTap,
    Corridor,
    VehicleWatch,
    audit,
)
from gcs.core.config import Settings

GCS_COMMAND_TIMEOUT_S: float = Settings.model_fields["command_timeout_s"].default


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """One fault profile, applied to each direction of a hop."""

    name: str  # the report's label
    key: str  # the figures' suffix
    faults: Faults
    goal: bool  # every GCS operation and the flight must succeed


def loss_profile(loss: float) -> LinkFaults:
    """Drop only: ``loss`` of the frames in each direction (the goal holds up to 10 %)."""
    return LinkFaults(f"{loss:.0%}", f"{loss * 100:.0f}", Faults(drop_p=loss), loss <= 0.1)


# a radio link that also repeats, swaps and delays frames; jitter keeps the order (a TCP
# stream), reordering swaps whole frames (a radio modem bridged to TCP); times are wall time
MIXED = LinkFaults("mixed: 10 % drop, 5 % dup, 5 % reorder, 50 ms jitter", "mixed",
                   Faults(drop_p=0.10, duplicate_p=0.05, reorder_p=0.05, reorder_after=2,
                          jitter_ms=50.0), True)
PROFILES = (loss_profile(0.10), loss_profile(0.30))


def _profile(link: LinkFaults | float) -> LinkFaults:
    return link if isinstance(link, LinkFaults) else loss_profile(link)


# -- the GCS side: its hub and commander in their own event loop ----------------------------------
class GcsSide:
    """gcs.telemetry's TelemetryHub + Commander on one link, in an asyncio loop thread."""

    def __init__(self, uri: str, heartbeat_hz: float,
                 command_timeout_s: float = GCS_COMMAND_TIMEOUT_S) -> None:
        from gcs.telemetry.commands import Commander
        from gcs.telemetry.hub import TelemetryHub

        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name="gcs side",
                                        daemon=True)
        self._thread.start()
        self.hub = TelemetryHub([uri], heartbeat_hz=heartbeat_hz)
        self.call(self.hub.start())
        self.cmd = Commander(self.hub, timeout_s=command_timeout_s)

    def call(self, coro: object, timeout_s: float = 120.0) -> object:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout_s)  # type: ignore

    def close(self) -> None:
        self.call(self.hub.stop())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=5.0)
        self.loop.close()


@dataclass(frozen=True, slots=True)
class Trial:
    ok: bool
    wall_s: float
    error: str = ""


def _timed(side: GcsSide, coro_fn: Callable[[], object]) -> Trial:
    t0 = time.monotonic()
    try:
        side.call(coro_fn())
    except Exception as exc:  # noqa: BLE001 - every failure is a figure, named
        return Trial(False, time.monotonic() - t0, f"{type(exc).__name__}: {exc}")
    return Trial(True, time.monotonic() - t0)


def mission_items(home: tuple[float, float, float], n_waypoints: int) -> list:
    """Home, take-off, ``n_waypoints`` on a 20 m circle at 5 m, RTL (MissionItem list)."""
    from gcs.telemetry.commands import MissionItem

    lat0, lon0, alt0 = home
    items = [MissionItem(M.MAV_CMD_NAV_WAYPOINT, lat0, lon0, alt0, frame=M.MAV_FRAME_GLOBAL),
             MissionItem(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 5.0)]
    for k in range(n_waypoints):
        a = 2 * math.pi * k / n_waypoints
        n, e = 20.0 * math.cos(a), 20.0 * math.sin(a)
        items.append(MissionItem(M.MAV_CMD_NAV_WAYPOINT, lat0 + math.degrees(n / EARTH_R_M),
                                 lon0 + math.degrees(e / EARTH_R_M /
                                                     math.cos(math.radians(lat0))), 5.0))
    items.append(MissionItem(M.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    return items


def gcs_trials(side: GcsSide, watch: VehicleWatch, uploads: int, cycles: int,
               n_waypoints: int = 8, alt_m: float = 3.0) -> dict[str, list[Trial]]:
    """Uploads, then take-off / land cycles with the GCS's commander; every trial timed."""
    sysid = 1
    watch.wait(lambda: sysid in side.hub.vehicles and side.hub.vehicles[sysid].lat is not None
               and watch.prearm_ok, 60.0, "GCS sees the vehicle, pre-arm ok")
    st = side.hub.vehicles[sysid]
    items = mission_items((st.lat, st.lon, st.alt_amsl_m - (st.relative_alt_m or 0.0)),
                          n_waypoints)
    out: dict[str, list[Trial]] = {"upload": [], "mode": [], "arm": [], "takeoff": []}
    for _ in range(uploads):
        out["upload"].append(_timed(side, lambda: side.cmd.upload_mission(sysid, items)))
    for _ in range(cycles):
        out["mode"].append(_timed(side, lambda: side.cmd.set_mode(sysid, "GUIDED")))
        out["arm"].append(_timed(side, lambda: side.cmd.arm(sysid, True)))
        out["takeoff"].append(_timed(side, lambda: side.cmd.takeoff(sysid, alt_m)))
        if out["takeoff"][-1].ok:
            with contextlib.suppress(TimeoutError):
                watch.wait(lambda: bool(watch.positions) and
                           watch.positions[-1][3] > alt_m - 0.5, 60.0, "take-off altitude")
        out["mode"].append(_timed(side, lambda: side.cmd.set_mode(sysid, "LAND")))
        _land_and_disarm(side, watch, sysid)
    return out


def _land_and_disarm(side: GcsSide, watch: VehicleWatch, sysid: int) -> None:
    """What an operator does after a cycle: LAND until the vehicle says LAND, wait for the
    touchdown disarm; a vehicle armed on the ground that never took off (its take-off was
    lost) is disarmed by command."""
    for _ in range(5):
        if watch.mode == "LAND" or not watch.armed or \
                _timed(side, lambda: side.cmd.set_mode(sysid, "LAND")).ok:
            break
    with contextlib.suppress(TimeoutError):
        watch.wait(lambda: not watch.armed, 30.0, "landed and disarmed")
    for _ in range(5):
        if not watch.armed or _timed(side, lambda: side.cmd.arm(sysid, False)).ok:
            break
    with contextlib.suppress(TimeoutError):
        watch.wait(lambda: not watch.armed, 10.0, "disarmed")


def mavsdk_uploads(url: str, items: list, n: int) -> list[Trial]:
    """A third-party client: MAVSDK's MissionRaw upload (its own retries), ``n`` times."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    raw = [MissionItem(k, it.frame, it.command, int(k == 1), it.autocontinue, *it.params,
                       round(it.lat * 1e7), round(it.lon * 1e7), it.alt, 0)
           for k, it in enumerate(items)]
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    out = []
    try:
        sdk.add_any_connection(url)
        system = sdk.first_autopilot(30.0)
        if system is None:
            return [Trial(False, 30.0, "MAVSDK did not discover the autopilot")] * n
        mission = MissionRaw(system)
        for _ in range(n):
            t0 = time.monotonic()
            try:
                mission.upload_mission(raw)
            except Exception as exc:  # noqa: BLE001 - MAVSDK raises its own types
                out.append(Trial(False, time.monotonic() - t0,
                                 f"{type(exc).__name__}: {str(exc)[:80]}"))
                continue
            out.append(Trial(True, time.monotonic() - t0))
    finally:
        sdk.destroy()
    return out


# -- the runs ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class PathRun:
    path: str
    link: LinkFaults
    trials: dict[str, list[Trial]]
    audit: Audit
    stats: dict[str, dict[str, LinkStats]]  # hop -> direction -> counters


def _start_sitl(speedup: float, params: dict[str, float]):  # noqa: ANN202
    from firmware_sitl.testing import start_sitl

    return start_sitl(instances=1, speedup=speedup, params=params)


def run_gcs_sitl(loss: LinkFaults | float, uploads: int, cycles: int, seed: int = 1,
                 speedup: float = 5.0, command_timeout_s: float = GCS_COMMAND_TIMEOUT_S,
                 third_party_uploads: int = 0) -> PathRun:
    """GCS code -> faulty TCP -> SITL. FS_GCS stays on: GCS heartbeats at 2 Hz simulated.
    ``loss``: a drop probability or a ``LinkFaults`` profile, in each direction;
    ``command_timeout_s`` is the GCS's setting (default 3 s: 6 sends 0.5 s apart);
    ``third_party_uploads`` MAVSDK MissionRaw uploads follow, through their own faulty proxy."""
    link = _profile(loss)
    sitl = _start_sitl(speedup, {})
    tap = CommandTap()
    try:
        with FaultProxy.tcp(("127.0.0.1", sitl[0].tcp_port), to_target=link.faults,
                            to_client=link.faults, seed=seed, tap=tap) as proxy:
            watch = VehicleWatch(sitl[0].pymavlink_url)
            side = GcsSide(proxy.uri, 2.0 * speedup, command_timeout_s)
            try:
                trials = gcs_trials(side, watch, uploads, cycles)
                if third_party_uploads:
                    trials["upload (MAVSDK)"] = _third_party(sitl[0].tcp_port, link, seed,
                                                             side, third_party_uploads)
            finally:
                side.close()
                watch.close()
            stats = {"gcs-sitl": proxy.stats()}
    finally:
        sitl.stop()
    return PathRun("gcs-sitl", link, trials, audit(watch, tap, _column()), stats)  # type: ignore


def _third_party(port: int, link: LinkFaults, seed: int, side: GcsSide, n: int) -> list[Trial]:
    st = side.hub.vehicles[1]
    items = mission_items((st.lat, st.lon, st.alt_amsl_m - (st.relative_alt_m or 0.0)), 8)
    with FaultProxy.tcp(("127.0.0.1", port), to_target=link.faults, to_client=link.faults,
                        seed=seed + 1) as proxy:
        return mavsdk_uploads(f"tcpout://{proxy.address[0]}:{proxy.port}", items, n)


def _column() -> Corridor:
    """Take-off and land in place: above the vehicle's home, 3 m wide, 2 m above 3 m."""
    return Corridor(((0.0, 0.0),), margin_m=3.0, ceiling_m=3.0 + 2.0)


def run_gcs_companion_sitl(loss: LinkFaults | float, uploads: int, cycles: int,
                           seed: int = 2, speedup: float = 5.0,
                           command_timeout_s: float = GCS_COMMAND_TIMEOUT_S) -> PathRun:
    """GCS code -> faulty UDP -> companion router -> faulty TCP -> SITL."""
    from companion.testing import Companion

    link = _profile(loss)
    sitl = _start_sitl(speedup, {})
    tap = CommandTap()
    gcs_port = free_udp_port()
    try:
        with FaultProxy.tcp(("127.0.0.1", sitl[0].tcp_port), to_target=link.faults,
                            to_client=link.faults, seed=seed, tap=tap) as ap_proxy, \
             FaultProxy.udp(("127.0.0.1", gcs_port), to_target=link.faults,
                            to_client=link.faults, seed=seed + 100) as gcs_proxy, \
             Companion(autopilots=[ap_proxy.uri], gcs=[gcs_proxy.uri], speedup=speedup,
                       gcs_loss_action="continue"):
            watch = VehicleWatch(sitl[0].pymavlink_url)
            side = GcsSide(f"udpin:127.0.0.1:{gcs_port}", 2.0 * speedup, command_timeout_s)
            try:
                trials = gcs_trials(side, watch, uploads, cycles)
            finally:
                side.close()
                watch.close()
            stats = {"gcs-companion": gcs_proxy.stats(), "companion-sitl": ap_proxy.stats()}
    finally:
        sitl.stop()
    return PathRun("gcs-companion-sitl", link, trials, audit(watch, tap, _column()),
                   stats)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class FlightRun:
    link: LinkFaults
    state: str
    reason: str
    rms_m: float | None
    max_m: float | None
    setpoints_in: int
    setpoints_lost: int
    audit: Audit
    wall_s: float


FLIGHT_NE_M = ((0.0, 0.0), (12.0, 0.0), (12.0, 8.0))  # the short GUIDED mission, m from home
FLIGHT_ALT_M = 3.0


def _waypoints(home: tuple[float, float]) -> list[dict]:
    lat0, lon0 = home
    return [{"lat": lat0 + math.degrees(n / EARTH_R_M),
             "lon": lon0 + math.degrees(e / EARTH_R_M / math.cos(math.radians(lat0))),
             "alt_m": FLIGHT_ALT_M} for n, e in FLIGHT_NE_M]


def run_companion_flight(loss: LinkFaults | float, seed: int = 3, speedup: float = 2.0,
                         ) -> FlightRun:
    """The companion flies the short mission, setpoints through the faulty TCP hop."""
    from companion.testing import Companion

    link = _profile(loss)
    sitl = _start_sitl(speedup, {"FS_GCS_ENABLE": 0})
    tap = CommandTap()
    t0 = time.monotonic()
    try:
        with FaultProxy.tcp(("127.0.0.1", sitl[0].tcp_port), to_target=link.faults,
                            to_client=link.faults, seed=seed, tap=tap) as proxy, \
             Companion(autopilots=[proxy.uri], speedup=speedup) as c:
            watch = VehicleWatch(sitl[0].pymavlink_url)
            try:
                c.wait_ready([1], timeout_s=60.0)
                watch.wait(lambda: watch.home is not None, 30.0, "home position")
                body = {"name": f"links {link.key}", "planner": "minsnap",
                        "limits": {"v_max_m_s": 5.0, "a_max_m_s2": 2.5},
                        "safety_distance_m": 1.0, "altitude_m": FLIGHT_ALT_M,
                        "finish": "land", "setpoint_rate_hz": 25,
                        "vehicles": [{"sysid": 1, "waypoints": _waypoints(watch.home)}]}
                r = c.http.post("/api/v1/missions", json=body)
                r.raise_for_status()
                mid = r.json()["id"]
                planned_s = r.json()["vehicles"][0]["duration_s"]
                c.http.post(f"/api/v1/missions/{mid}/start").raise_for_status()
                done = c.wait_state(mid, ("done", "failed", "aborted"),
                                    120.0 + 2 * planned_s / speedup)
                watch.wait(lambda: not watch.armed or watch.mode != "LAND", 90.0, "landing")
            finally:
                watch.close()
            sp_in, _, sp_lost = proxy.message_counts(TO_TARGET).get(
                M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, (0, 0, 0))
    finally:
        sitl.stop()
    corridor = Corridor(FLIGHT_NE_M, 3.0, FLIGHT_ALT_M + 2.0, origin=watch.home)
    return FlightRun(link, done["state"], done.get("reason") or "",
                     done.get("tracking_rms_m"), done.get("tracking_max_m"), sp_in, sp_lost,
                     audit(watch, tap, corridor), time.monotonic() - t0)


# -- the report section ------------------------------------------------------------------------
def _pct(ok: int, n: int) -> str:
    return f"{100.0 * ok / n:.0f} % ({ok}/{n})" if n else "-"


def _times(trials: list[Trial]) -> tuple[str, str]:
    ts = sorted(t.wall_s for t in trials if t.ok)
    if not ts:
        return "-", "-"
    p95 = ts[min(len(ts) - 1, math.ceil(0.95 * len(ts)) - 1)]
    return f"{statistics.median(ts):.2f}", f"{p95:.2f}"


def _path_rows(runs: list[PathRun]) -> list[str]:
    rows = ["| path | faults/dir | operation | success | median s | p95 s |",
            "|---|---|---|---|---|---|"]
    for r in runs:
        for op, trials in r.trials.items():
            ok = sum(t.ok for t in trials)
            med, p95 = _times(trials)
            rows.append(f"| {r.path} | {r.link.name} | {op} | {_pct(ok, len(trials))} | "
                        f"{med} | {p95} |")
    return rows


def _audit_rows(label: list[tuple[str, Audit]]) -> list[str]:
    rows = ["| run | HEARTBEAT changes | commanded | failsafe / auto-disarm | uncommanded | "
            "uncommanded arms | outside corridor m |", "|---|---|---|---|---|---|---|"]
    for name, a in label:
        rows.append(f"| {name} | {a.changes} | {a.commanded} | {a.failsafes} | "
                    f"{len(a.uncommanded)} | {a.uncommanded_arms} | {a.max_outside_m:.2f} |")
    return rows


def run(quick: bool) -> Section:
    uploads, cycles, flights = (3, 1, 1) if quick else (20, 5, 3)
    paths: list[PathRun] = []
    flown: list[FlightRun] = []
    for link in PROFILES:
        paths.append(run_gcs_sitl(link, uploads, cycles, seed=11,
                                  third_party_uploads=max(1, uploads // 2)))
        paths.append(run_gcs_companion_sitl(link, max(1, uploads // 2), cycles, seed=12))
        flown += [run_companion_flight(link, seed=13 + k) for k in range(flights)]
    # mixed faults on the vehicle link: uploads + commands (GCS -> SITL), a companion flight
    # at 1x, so that 50 ms of wall-time jitter is 50 ms of the vehicle's time
    paths.append(run_gcs_sitl(MIXED, uploads, cycles, seed=21))
    flown += [run_companion_flight(MIXED, seed=23 + k, speedup=1.0) for k in range(flights)]
    return render(paths, flown)


def render(paths: list[PathRun], flown: list[FlightRun]) -> Section:
    figures: dict[str, float | int | str] = {}
    goals: list[bool] = []
    missed: list[str] = []
    lines = ["Fault proxy (`ecoswarm faultproxy`) dropping each frame with the given "
             "probability in each direction, or (mixed) also duplicating, reordering (held "
             "until 2 frames overtook it, 50 ms at most) and delaying (uniform 0-50 ms, order "
             "kept) frames; the GCS's own uploader and command retry "
             "(gcs.telemetry.commands) with its default 3 s command timeout (6 sends); "
             "MAVSDK MissionRaw as a third-party uploader (not a goal). Times are wall "
             "seconds (SITL at 5x for the GCS paths, 2x for the flights, 1x for the mixed "
             "flight).", ""]
    lines += _path_rows(paths)
    for r in paths:
        up = r.trials["upload"]
        key = f"{r.path}_upload_success_pct_{r.link.key}"
        figures[key] = round(100.0 * sum(t.ok for t in up) / len(up), 1) if up else 0
        if r.link.goal:  # the goal: our own uploader and commands always get through
            for op, ts in r.trials.items():
                ok = sum(t.ok for t in ts)
                if "MAVSDK" not in op and ok < len(ts):
                    goals.append(False)
                    missed.append(f"{r.path} {r.link.name} {op}: {_pct(ok, len(ts))}")
    lines += ["", "Setpoint streaming (companion -> faulty TCP -> SITL, 25 Hz, short mission, "
              "land at the end):", "",
              "| faults/dir | state | tracking RMS m | max m | setpoints in | lost | wall s |",
              "|---|---|---|---|---|---|---|"]
    for f in flown:
        rms = "-" if f.rms_m is None else f"{f.rms_m:.3f}"
        mx = "-" if f.max_m is None else f"{f.max_m:.3f}"
        lines.append(f"| {f.link.name} | {f.state} {f.reason[:60]} | {rms} | {mx} | "
                     f"{f.setpoints_in} | {f.setpoints_lost} | {f.wall_s:.0f} |")
        if f.link.goal:
            goals.append(f.state == "done")
            if f.state != "done":
                missed.append(f"flight {f.link.name}: {f.state} {f.reason}")
    for key in dict.fromkeys(f.link.key for f in flown):
        done = [f.state == "done" for f in flown if f.link.key == key]
        figures[f"flights_done_pct_{key}"] = round(100.0 * sum(done) / len(done), 1)
    audits = [(f"{r.path} {r.link.name}", r.audit) for r in paths]
    audits += [(f"flight {f.link.name}", f.audit) for f in flown]
    lines += ["", "The vehicle never does something it was not told (its own TCP link: "
              "HEARTBEAT changes explained by a command it received or a failsafe it "
              "announced; corridor: planned path + 3 m, ceiling + 2 m):", ""]
    lines += _audit_rows(audits)
    bad = [(n, a) for n, a in audits if a.uncommanded or a.max_outside_m > 0]
    figures["uncommanded_changes"] = sum(len(a.uncommanded) for _, a in audits)
    figures["uncommanded_arms"] = sum(a.uncommanded_arms for _, a in audits)
    mixed = [a for n, a in audits if "mixed" in n]
    if mixed:
        figures["uncommanded_mixed"] = sum(len(a.uncommanded) + a.uncommanded_arms
                                           for a in mixed)
    goals.append(not bad)
    for n, a in bad:
        lines.append(f"\n**Goal missed** in {n}: {', '.join(a.uncommanded) or 'none'}; "
                     f"outside corridor by {a.max_outside_m:.2f} m")
    for m in missed:
        lines.append(f"\n**Goal missed** (every operation succeeds at 10 % and mixed): {m}")
    fails = [(r.path, r.link.name, op, t.error) for r in paths for op, ts in r.trials.items()
             for t in ts if not t.ok]
    if fails:
        lines += ["", "Failed trials:"] + [f"- {p} {name} {op}: {e}"
                                          for p, name, op, e in fails[:20]]
    texts = sorted({s for _, a in audits for s in a.failsafe_texts})
    if texts:
        lines += ["", "Failsafe / critical messages seen: " + "; ".join(texts[:10])]
    return Section("Bad links (fault proxy)", "\n".join(lines) + "\n", all(goals), figures)
