"""Crash recovery, measured: kill -9 the companion or the GCS mid-mission, or the GCS under
write load, restart it on the same state dir, and check what the vehicle did and what the
files hold.

Scenarios (each a function on a running ``Stack`` that returns its facts; the integration
test asserts on them, ``run`` tabulates them):
- ``kill_companion``: mid-mission at 8 m/s (GCS → companion → SITL); the vehicle must brake
  along its path within its braking distance, not fly back, hold, fall back on its
  GUIDED-stream failsafe (→ LOITER); the GCS must show the mission lost; the restarted
  companion marks it failed (reason and an event), nothing resumes, GCS row and audit agree.
- ``kill_gcs``: mid-mission; the companion applies its GCS-loss action (RTL by default); after
  the restart the database is intact, the open flight is closed as interrupted with its frames
  counted from the .tlog, and the GCS sees the vehicle again.
- ``kill_gcs_writing``: REST writers (mission create + update) and a WebSocket client run while
  the GCS is killed; every acknowledged write must be in the file, no mission half-written.
Times: ``*_vehicle_s`` are the vehicle's own (simulated) seconds, ``*_wall_s`` wall seconds.
The stack runs with the SITL's GCS-loss failsafe off (its GCS heartbeats travel through the
companion); the full run adds one companion kill with it on (LOITER, then RTL).
"""

from __future__ import annotations

import asyncio
import json
import math
import random
import sqlite3
import statistics
import tempfile
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import httpx

from ecoswarm.reliability import Section
from ecoswarm.reliability.stack import Observer, Sample, Stack, StackError, wait_until
from firmware_sitl.params import ParameterStore
from gcs.tlog import iter_records, scan_tlog

HOLD_VEHICLE_S = 10.0  # vehicle seconds the failsafe hold is watched
DRIFT_GOAL_M = 2.0  # horizontal drift allowed while holding in LOITER
ALT_LOSS_GOAL_M = 1.0
KILL_SPEED_M_S = 8.0  # the companion is killed once the vehicle flies at least this fast
STOP_MARGIN_M = 1.0  # beyond the braking distance: the kill instant is known to ~0.1 s
FLYBACK_GOAL_M = 0.5  # how far back along its path the vehicle may come after stopping
HOLD_GOAL_M = 1.0  # how far from its stop point it may wander while holding


# -- vehicle behaviour after a kill ------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class VehicleOutcome:
    """What the vehicle did after the kill, from the Observer's samples."""

    modes: tuple[str, ...]  # distinct modes in order, from the kill on
    failsafe_mode: str | None  # the first mode other than the one at the kill
    time_to_failsafe_vehicle_s: float | None
    max_drift_m: float | None  # horizontal, from the failsafe entry point, while in LOITER
    alt_loss_m: float | None  # altitude at failsafe entry minus the lowest while in LOITER
    disarmed_in_air: bool  # disarmed while higher than 0.5 m: must never happen
    final_mode: str
    final_armed: bool
    final_offset_m: float  # horizontal distance of the last sample from the local origin (home)


def vehicle_outcome(samples: list[Sample], kill: Sample) -> VehicleOutcome:
    after = [s for s in samples if s.t_boot_s >= kill.t_boot_s]
    modes: list[str] = []
    for s in after:
        if not modes or modes[-1] != s.mode:
            modes.append(s.mode)
    entry = next((s for s in after if s.mode != kill.mode), None)
    drift = alt_loss = None
    if entry is not None and entry.mode == "LOITER":
        hold = [s for s in after if s.t_boot_s >= entry.t_boot_s and s.mode == "LOITER"]
        drift = max(math.hypot(s.north_m - entry.north_m, s.east_m - entry.east_m) for s in hold)
        alt_loss = max(0.0, entry.alt_m - min(s.alt_m for s in hold))
    last = after[-1] if after else kill
    return VehicleOutcome(
        tuple(modes), entry.mode if entry else None,
        entry.t_boot_s - kill.t_boot_s if entry else None, drift, alt_loss,
        any(not s.armed and s.alt_m > 0.5 for s in after), last.mode, last.armed,
        math.hypot(last.north_m, last.east_m))


@dataclass(frozen=True, slots=True)
class StopOutcome:
    """How the vehicle stopped once its stream died, along its velocity at the kill."""

    speed_at_kill_m_s: float  # horizontal
    stop_m: float  # furthest it got along that velocity from the kill point
    braking_m: float  # v²/(2a) + v·a/(2j) + carry-on·v, from the SITL's parameters
    flyback_m: float  # how far it came back along the line after the furthest point
    hold_m: float  # largest horizontal distance from the furthest point afterwards
    cross_m: float  # largest horizontal distance off the line


def braking_distance_m(speed_m_s: float, sitl_params: dict[str, float]) -> float:
    """The SITL's stop on a stale GUIDED stream (firmware_sitl.navigation.BrakeGoal): flown on
    for GUID_CARRY_ON, then an S-curve stop within WPNAV_ACCEL and PSC_JERK_XY."""
    p = ParameterStore()
    carry, a, j = (float(sitl_params.get(n, p[n]))
                   for n in ("GUID_CARRY_ON", "WPNAV_ACCEL", "PSC_JERK_XY"))
    return speed_m_s ** 2 / (2 * a) + speed_m_s * a / (2 * j) + carry * speed_m_s


def stop_outcome(samples: list[Sample], kill: Sample, sitl_params: dict[str, float],
                 ) -> StopOutcome:
    v = kill.speed_m_s
    un, ue = (kill.v_north_m_s / v, kill.v_east_m_s / v) if v > 0.1 else (1.0, 0.0)
    after = [s for s in samples if s.t_boot_s >= kill.t_boot_s]
    # the stop and the hold: until a mode other than the GUIDED stop and its LOITER (with
    # FS_GCS_ENABLE the GCS-loss RTL follows, which is not part of the stop)
    end = next((k for k, s in enumerate(after) if s.mode not in (kill.mode, "LOITER")),
               len(after))
    after = after[:end]
    along = [(s.north_m - kill.north_m) * un + (s.east_m - kill.east_m) * ue for s in after]
    cross = [abs(-(s.north_m - kill.north_m) * ue + (s.east_m - kill.east_m) * un)
             for s in after]
    i = max(range(len(after)), key=along.__getitem__)
    top = after[i]
    return StopOutcome(v, along[i], braking_distance_m(v, sitl_params),
                       along[i] - min(along[i:]),
                       max(math.hypot(s.north_m - top.north_m, s.east_m - top.east_m)
                           for s in after[i:]), max(cross))


# -- shared steps ------------------------------------------------------------------------------
def mission_body(lat: float, lon: float, name: str, north_m: float = 150.0,
                 alt_m: float = 6.0, v_max_m_s: float = 3.0) -> dict:
    """A straight leg north of (lat, lon), flown through the companion, held at the end."""
    dlat = math.degrees(north_m / 6_371_000.0)
    return {"name": name, "planner": "minjerk", "altitude_m": alt_m, "finish": "hold",
            "limits": {"v_max_m_s": v_max_m_s, "a_max_m_s2": 1.5},
            "vehicles": [{"sysid": 1, "waypoints": [{"lat": lat, "lon": lon, "alt_m": alt_m},
                                                    {"lat": lat + dlat, "lon": lon,
                                                     "alt_m": alt_m}]}]}


class MissionNeverTracked(StackError):
    """A mission failed (or timed out) before it tracked: the scenario could not set up."""


def fly_mission(c: httpx.Client, name: str, obs: Observer | None = None,
                notes: list[str] | None = None, attempts: int = 2, **leg: float) -> int:
    """Create and start a mission through the companion; return once it tracks (GCS id).

    A mission that fails before tracking (on a loaded machine the companion's stream can
    stall past GUID_TIMEOUT / speed-up) is tried again up to ``attempts`` times; each
    failure is appended to ``notes`` so the report shows it. ``leg``: ``mission_body``'s
    ``north_m`` / ``v_max_m_s``."""
    for attempt in range(attempts):
        try:
            return _fly_once(c, f"{name}-{attempt}" if attempt else name, obs, leg=leg)
        except MissionNeverTracked as exc:
            if notes is not None:
                notes.append(str(exc))
            if attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


def _fly_once(c: httpx.Client, name: str, obs: Observer | None, timeout_s: float = 120.0,
              leg: dict[str, float] | None = None) -> int:
    v = wait_until(lambda: next((v for v in c.get("/vehicles").json() if v["sysid"] == 1
                                 and v["connected"] and v["gps_fix"] >= 3), None),
                   60, "the GCS to see vehicle 1")
    body = mission_body(v["lat"], v["lon"], name, **(leg or {}))  # type: ignore[index]
    r = c.post("/missions", json=body)
    if r.status_code != 201:
        raise StackError(f"mission create refused ({r.status_code}): {r.text[:300]}")
    mid = r.json()["id"]
    r = c.post(f"/missions/{mid}/start", json={"via": "companion"})
    if r.status_code != 200:
        raise StackError(f"mission start refused ({r.status_code}): {r.text[:300]}")
    deadline = time.monotonic() + timeout_s
    while True:
        p = c.get(f"/missions/{mid}/progress").json()
        if p["message"] == "tracking" and (p["vehicles"][0]["fraction"] or 0.0) > 0.1:
            return mid
        if p["state"] in ("failed", "aborted", "done") or time.monotonic() > deadline:
            said = "; ".join(t for _, t in obs.texts[-4:]) if obs else ""
            raise MissionNeverTracked(f"mission {name!r} never tracked: {p['state']}: "
                                      f"{p['message']} (the vehicle said: {said})")
        time.sleep(0.3)


def db_read(url: str, sql: str, **params: object) -> list[tuple]:
    """Rows of ``sql`` from the GCS database as a fresh reader sees it (SQLite: read-only)."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    u = make_url(url)
    if u.get_backend_name() == "sqlite":
        u = u.set(database=f"file:{u.database}", query={"mode": "ro", "uri": "true"})
    engine = create_engine(u)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql), params)]
    finally:
        engine.dispose()


def db_rows(url: str) -> dict[str, set]:
    """Row keys in the GCS database: mission ids, audit ids, flight ids (read-only)."""
    return {t: {r[0] for r in db_read(url, f"SELECT id FROM {t}")}
            for t in ("missions", "audit", "flights")}


def db_checks(url: str) -> tuple[str, str]:
    """(integrity, durability) as a fresh reader sees it. SQLite: PRAGMA integrity_check and
    journal_mode ("wal"). PostgreSQL: amcheck's bt_index_check of every B-tree index of the
    GCS tables, heap included ("ok" or the error), and "synchronous_commit=<setting>"."""
    if not url.startswith("postgresql"):
        path = url.removeprefix("sqlite:///")
        con = sqlite3.connect(path, timeout=15)
        try:
            return (con.execute("PRAGMA integrity_check").fetchone()[0],
                    con.execute("PRAGMA journal_mode").fetchone()[0])
        finally:
            con.close()
    from sqlalchemy import create_engine, text
    from sqlalchemy.exc import DBAPIError

    engine = create_engine(url)
    try:
        with engine.begin() as conn:
            sync = conn.scalar(text("SHOW synchronous_commit"))
            try:
                conn.execute(text("CREATE EXTENSION IF NOT EXISTS amcheck"))
                indexes = conn.scalars(text(
                    "SELECT c.oid::regclass::text FROM pg_index i JOIN pg_class c ON "
                    "c.oid = i.indexrelid JOIN pg_am a ON a.oid = c.relam WHERE a.amname = "
                    "'btree' AND i.indrelid::regclass::text IN ('users', 'tokens', "
                    "'missions', 'audit', 'flights')")).all()
                for ix in indexes:
                    conn.execute(text("SELECT bt_index_check(CAST(:ix AS regclass), true)"),
                                 {"ix": ix})
            except DBAPIError as exc:
                return f"failed: {str(exc.orig).splitlines()[0]}", f"synchronous_commit={sync}"
        return ("ok" if indexes else "no indexes"), f"synchronous_commit={sync}"
    finally:
        engine.dispose()


DURABLE = ("wal", "synchronous_commit=on")  # db_checks' second value when commits survive


def wait_hold(obs: Observer, kill: Sample, mode: str | None, timeout_s: float) -> None:
    """Wait until the vehicle has been out of the kill-time mode for HOLD_VEHICLE_S (vehicle
    time), or in ``mode`` for that long."""
    def held() -> bool:
        after = [s for s in obs.since(kill.t_wall_s) if s.mode != kill.mode
                 and (mode is None or s.mode == mode)]
        return bool(after) and obs.last().t_boot_s - after[0].t_boot_s >= HOLD_VEHICLE_S
    wait_until(held, timeout_s, f"the vehicle to hold {mode or 'a failsafe mode'}")


# -- scenario 1: companion killed mid-mission ---------------------------------------------------
@dataclass(frozen=True, slots=True)
class CompanionKill:
    vehicle: VehicleOutcome
    gcs_state_while_dead: str  # the GCS's execution state with the companion gone
    gcs_message_while_dead: str
    restart_wall_s: float
    record_state: str  # the companion's record after its restart
    record_reason: str
    restart_start_status: int  # POST /start on that record after the restart (409 expected)
    mode_before_restart: str
    mode_after_restart: str  # the vehicle's mode HOLD_VEHICLE_S after the restart
    fs_gcs_enable: int  # the SITL's GCS-loss failsafe (its GCS heartbeats came via the companion)
    gcs_row_state: str
    audit_last_state: str | None  # "to" of the last mission.state audit entry of the mission
    stop: StopOutcome  # how it stopped from the speed it had at the kill
    record_last_event: str  # the companion record's last event after the restart
    notes: tuple[str, ...] = ()  # missions that failed before tracking and were tried again


def kill_companion(stack: Stack, obs: Observer, name: str = "companion-kill",
                   speed_m_s: float = KILL_SPEED_M_S) -> CompanionKill:
    """Fly a 200 m leg planned at ``speed_m_s`` + 0.5 m/s, SIGKILL the companion once the
    vehicle flies at ``speed_m_s`` (the Observer should sample at 25 Hz: ``position_hz``)."""
    c, notes = stack.client(), []
    mid = fly_mission(c, name, obs, notes, north_m=200.0, v_max_m_s=speed_m_s + 0.5)
    companion_id = next(m["id"] for m in reversed(stack.companion().get("/missions").json())
                        if m["state"] == "flying")
    obs.wait(lambda s: s.speed_m_s >= speed_m_s, 120, f"the vehicle to fly at {speed_m_s:g} m/s")
    kill = obs.last()  # the newest sample before the kill: where the stop is measured from
    stack.kill("companion")
    wait_hold(obs, kill, None, 120)
    p = c.get(f"/missions/{mid}/progress").json()
    outcome = vehicle_outcome(obs.since(kill.t_wall_s), kill)
    stop = stop_outcome(obs.since(kill.t_wall_s), kill, stack.sitl_params)
    mode_before = obs.last().mode
    restart = stack.start_companion()
    rec = stack.companion().get(f"/missions/{companion_id}").json()
    start = stack.companion().post(f"/missions/{companion_id}/start")
    wait_until(lambda: c.get(f"/missions/{mid}/progress").json()["state"] == "failed", 30,
               "the GCS to see the mission failed")
    t = obs.last().t_boot_s
    wait_until(lambda: obs.last().t_boot_s - t >= HOLD_VEHICLE_S, 60, "vehicle time to pass")
    row = c.get(f"/missions/{mid}").json()
    audits = [a for a in c.get("/audit", params={"limit": 1000}).json()
              if a["target"] == f"mission {mid}" and a["action"] == "mission.state"]
    return CompanionKill(outcome, p["state"], p["message"], restart, rec["state"],
                         rec.get("reason") or "", start.status_code, mode_before,
                         obs.last().mode, int(stack.sitl_params.get("FS_GCS_ENABLE", 1)),
                         row["state"], audits[0]["detail"].get("to") if audits else None,
                         stop, (rec.get("events") or [""])[-1], tuple(notes))


# -- scenario 2: GCS killed mid-mission ---------------------------------------------------------
@dataclass(frozen=True, slots=True)
class GcsKill:
    vehicle: VehicleOutcome
    companion_state: str  # the companion's record once the vehicle settled
    companion_reason: str
    integrity: str  # PRAGMA integrity_check on the file right after the kill
    journal_mode: str
    rows_missing: dict[str, int]  # rows committed before the kill and absent after restart
    restart_wall_s: float
    flight_end_reason: str
    flight_frames_db: int
    flight_frames_file: int
    flight_end_matches_last_frame: bool
    tlog_torn_bytes: int
    tlog_gap_s: float  # kill time minus the last record's time: what the kill lost
    tlog_frames_lost_est: float  # gap × the log's frame rate over its last 5 s
    track_points: int  # replay points the restarted GCS serves for the flight
    reconnected: bool
    mission_row_state: str
    notes: tuple[str, ...] = ()  # missions that failed before tracking and were tried again


def kill_gcs(stack: Stack, obs: Observer, name: str = "gcs-kill") -> GcsKill:
    c, notes = stack.client(), []
    mid = fly_mission(c, name, obs, notes)
    db = stack.db_url
    wait_until(lambda: any(f["ended_at"] is None for f in c.get("/flights").json()), 30,
               "an open flight")
    flight = next(f for f in c.get("/flights").json() if f["ended_at"] is None)
    companion_id = next(m["id"] for m in reversed(stack.companion().get("/missions").json())
                        if m["state"] == "flying")
    before = db_rows(db)
    kill, t_kill = obs.last(), time.time()
    stack.kill("gcs")
    integrity, journal = db_checks(db)
    wait_until(lambda: obs.last().mode != kill.mode, 60, "the companion's GCS-loss action")
    wait_until(lambda: not obs.last().armed or obs.last().mode == "LOITER", 180,
               "the vehicle to land or hold")
    outcome = vehicle_outcome(obs.since(kill.t_wall_s), kill)
    rec = stack.companion().get(f"/missions/{companion_id}").json()
    restart = stack.start_gcs()
    c = stack.client()
    after = db_rows(db)
    missing = {k: len(before[k] - after[k]) for k in before}
    row = next(f for f in c.get("/flights").json() if f["id"] == flight["id"])
    (path, ended), = db_read(db, "SELECT path, ended_at FROM flights WHERE id = :i",
                             i=flight["id"])
    data = Path(path).read_bytes()
    extent = scan_tlog(data)
    ended_s = _iso_s(ended) if isinstance(ended, str) else ended.timestamp()
    rate = _tail_rate_hz(data)
    gap = t_kill - (extent.last_t_s or t_kill)
    track = c.get(f"/flights/{flight['id']}/track").json()["points"]
    reconnected = bool(wait_until(lambda: any(v["sysid"] == 1 and v["connected"]
                                              for v in c.get("/vehicles").json()),
                                  30, "the restarted GCS to see the vehicle"))
    return GcsKill(
        outcome, rec["state"], rec.get("reason") or "", integrity, journal, missing, restart,
        row.get("end_reason") or "", row["frames"], extent.frames,
        extent.last_t_s is not None and abs(ended_s - extent.last_t_s) < 1e-3,
        extent.torn_bytes, gap, gap * rate, len(track), reconnected,
        c.get(f"/missions/{mid}").json()["state"], tuple(notes))


def _iso_s(text: str) -> float:
    """UNIX seconds of a SQLite DATETIME text (SQLAlchemy stores UTC without a zone)."""
    t = datetime.fromisoformat(text)
    return (t if t.tzinfo else t.replace(tzinfo=UTC)).timestamp()


def _tail_rate_hz(data: bytes, window_s: float = 5.0) -> float:
    stamps = [t / 1e6 for t, _, _ in iter_records(data)]
    if len(stamps) < 2:
        return 0.0
    tail = [t for t in stamps if t >= stamps[-1] - window_s]
    return (len(tail) - 1) / max(1e-6, tail[-1] - tail[0])


# -- scenario 3: GCS killed under write load ------------------------------------------------------
@dataclass(frozen=True, slots=True)
class WriteKill:
    acked_creates: int
    acked_updates: int
    writer_rows_found: int  # missions of this round present in the file after the kill
    lost_creates: int  # acknowledged (201) and absent: goal 0
    lost_updates: int  # acknowledged (200) and not in the row: goal 0
    half_missions: int  # a mission without its audit entry or the reverse: goal 0
    integrity: str
    journal_mode: str
    ws_messages: int
    restart_wall_s: float


@dataclass
class _Writes:
    creates: dict[int, str] = field(default_factory=dict)  # id -> name
    updates: dict[int, str] = field(default_factory=dict)  # id -> new name
    lock: threading.Lock = field(default_factory=threading.Lock)


def _writer(c: httpx.Client, body: dict, tag: str, out: _Writes, stop: threading.Event) -> None:
    k = 0
    while not stop.is_set():
        k += 1
        try:
            r = c.post("/missions", json=dict(body, name=f"{tag}-{k}"))
            if r.status_code != 201:
                continue
            mid = r.json()["id"]
            with out.lock:
                out.creates[mid] = f"{tag}-{k}"
            r = c.put(f"/missions/{mid}", json=dict(body, name=f"{tag}-{k}-u"))
            if 200 <= r.status_code < 300:
                with out.lock:
                    out.updates[mid] = f"{tag}-{k}-u"
        except httpx.HTTPError:
            return  # the GCS is gone


def _ws_reader(url: str, token: str, counter: list[int], stop: threading.Event) -> None:
    import websockets

    async def read() -> None:
        try:
            async with websockets.connect(url, open_timeout=5, additional_headers={
                    "Authorization": f"Bearer {token}"}) as ws:
                while not stop.is_set():
                    try:
                        await asyncio.wait_for(ws.recv(), 0.5)
                        counter[0] += 1
                    except TimeoutError:
                        continue
        except (OSError, websockets.WebSocketException):
            return
    asyncio.run(read())


def kill_gcs_writing(stack: Stack, round_no: int, writers: int = 2,
                     load_s: tuple[float, float] = (1.0, 2.5),
                     ws_client: bool = True) -> WriteKill:
    """REST writers (and a WebSocket client: it needs a vehicle's telemetry) on the GCS,
    SIGKILL at a random moment of the load, then every acknowledged write looked up in the
    database (``stack.db_url``: SQLite or PostgreSQL) and the GCS restarted."""
    c = stack.client()
    token = c.headers["Authorization"].split()[1]
    body = mission_body(44.418163, 26.086555, "w")
    db = stack.db_url
    out, stop, ws_count = _Writes(), threading.Event(), [0]
    ws_url = stack.gcs_url.replace("http", "ws") + "/api/v1/ws/telemetry"
    threads = []
    if ws_client:
        threads.append(threading.Thread(target=_ws_reader,
                                        args=(ws_url, token, ws_count, stop)))
        threads[0].start()
        wait_until(lambda: ws_count[0] > 0, 30, "the first WebSocket message")
    for i in range(writers):
        client = httpx.Client(base_url=str(c.base_url), headers=dict(c.headers), timeout=10)
        threads.append(threading.Thread(target=_writer,
                                        args=(client, body, f"r{round_no}w{i}", out, stop)))
        threads[-1].start()
    wait_until(lambda: out.creates, 30, "the first acknowledged write")
    time.sleep(random.uniform(*load_s))  # then kill at a random moment of the load
    stack.kill("gcs")
    stop.set()
    for t in threads:
        t.join(15)
    integrity, journal = db_checks(db)
    rows, audits = round_rows(db, f"r{round_no}w")
    created = {int(t.split()[1]) for a, t in audits if a == "mission.create"}
    updated = {int(t.split()[1]) for a, t in audits if a == "mission.update"}
    # a mission row and its audit entry are one transaction: one without the other is half
    half = len(created ^ set(rows)) + len(updated ^ {m for m, n in rows.items()
                                                     if n.endswith("-u")})
    lost_c = sum(1 for mid in out.creates if mid not in rows)
    lost_u = sum(1 for mid, name in out.updates.items() if rows.get(mid) != name)
    restart = stack.start_gcs()
    return WriteKill(len(out.creates), len(out.updates), len(rows), lost_c, lost_u, half,
                     integrity, journal, ws_count[0], restart)


def round_rows(url: str, prefix: str) -> tuple[dict[int, str], list[tuple[str, str]]]:
    """Missions named ``prefix…`` (id -> name) and the (action, target) of their create and
    update audit entries (the name is in the entry's JSON detail)."""
    rows = dict(db_read(url, "SELECT id, name FROM missions WHERE name LIKE :p", p=prefix + "%"))
    audits = []
    for action, target, detail in db_read(url, "SELECT action, target, detail FROM audit "
                                               "WHERE action IN ('mission.create', "
                                               "'mission.update')"):
        name = (json.loads(detail) if isinstance(detail, str) else detail or {}).get("name")
        if str(name).startswith(prefix):
            audits.append((action, target))
    return rows, audits


# -- the report section -----------------------------------------------------------------------
def _f(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None else format(x, fmt)


def _p95(xs: list[float]) -> float:
    return sorted(xs)[max(0, math.ceil(0.95 * len(xs)) - 1)]


def run(quick: bool) -> Section:
    n_comp, n_gcs, n_write = (1, 1, 1) if quick else (3, 2, 10)
    with tempfile.TemporaryDirectory(prefix="ecoswarm-crash-") as tmp, \
            Stack(Path(tmp), speedup=5.0) as stack:
        obs = Observer(stack.sitl_url, position_hz=25.0)
        try:
            comp = [kill_companion(stack, obs, f"companion-kill-{i}") for i in range(n_comp)]
            gcs = [kill_gcs(stack, obs, f"gcs-kill-{i}") for i in range(n_gcs)]
            writes = [kill_gcs_writing(stack, i) for i in range(n_write)]
        finally:
            obs.close()
    if not quick:  # the SITL's own GCS-loss failsafe on: its GCS heartbeats die with the companion
        with tempfile.TemporaryDirectory(prefix="ecoswarm-crash-") as tmp, \
                Stack(Path(tmp), speedup=5.0, sitl_params={"FS_GCS_ENABLE": 1}) as stack:
            obs = Observer(stack.sitl_url, position_hz=25.0)
            try:
                comp.append(kill_companion(stack, obs, "companion-kill-fs-gcs"))
            finally:
                obs.close()
    return _section(comp, gcs, writes)


def _section(comp: list[CompanionKill], gcs: list[GcsKill], writes: list[WriteKill]) -> Section:
    misses: list[str] = []
    lines = ["Real processes (SITL ×5 speed-up, companion, GCS) on loopback; each kill is "
             "SIGKILL. Vehicle seconds are simulated time.", "",
             f"### Companion killed mid-mission at ≥ {KILL_SPEED_M_S:g} m/s", "",
             "Stop: how far the vehicle flew on along its velocity at the kill (goal: within "
             "its braking distance v²/(2a) + v·a/(2j) + GUID_CARRY_ON·v, + "
             f"{STOP_MARGIN_M:g} m for the kill instant), came back after that (goal ≤ "
             f"{FLYBACK_GOAL_M:g} m) and wandered from that point while holding (goal ≤ "
             f"{HOLD_GOAL_M:g} m).", "",
             "| # | FS_GCS_ENABLE | speed at kill (m/s) | stop (m) | braking distance (m) | "
             "fly-back (m) | hold (m) | off path (m) | modes after kill | "
             "to failsafe (vehicle s) | drift (m) | "
             "alt loss (m) | disarmed in air | GCS shows | record after restart | resumed | "
             "restart in events | row = audit |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, k in enumerate(comp):
        v, st = k.vehicle, k.stop
        resumed = k.mode_after_restart != k.mode_before_restart or k.record_state != "failed"
        agree = k.gcs_row_state == k.audit_last_state == "failed"
        logged = "restarted while" in k.record_last_event
        lines.append(f"| {i} | {k.fs_gcs_enable} | {st.speed_at_kill_m_s:.2f} | "
                     f"{st.stop_m:.2f} | {st.braking_m:.2f} | {st.flyback_m:.2f} | "
                     f"{st.hold_m:.2f} | {st.cross_m:.2f} | {' → '.join(v.modes)} | "
                     f"{_f(v.time_to_failsafe_vehicle_s)} | "
                     f"{_f(v.max_drift_m)} | {_f(v.alt_loss_m)} | {v.disarmed_in_air} | "
                     f"{k.gcs_state_while_dead} | {k.record_state} | {resumed} | {logged} | "
                     f"{agree} |")
        if v.failsafe_mode != "LOITER" or v.disarmed_in_air or resumed or not agree \
                or not logged:
            misses.append(f"companion kill {i}: failsafe {v.failsafe_mode}, resumed {resumed}, "
                          f"row/audit agree {agree}, restart in events {logged}")
        if st.stop_m > st.braking_m + STOP_MARGIN_M or st.flyback_m > FLYBACK_GOAL_M \
                or st.hold_m > HOLD_GOAL_M:
            misses.append(f"companion kill {i}: stopped after {st.stop_m:.2f} m (braking "
                          f"distance {st.braking_m:.2f} m), fly-back {st.flyback_m:.2f} m, "
                          f"hold {st.hold_m:.2f} m")
        if (v.max_drift_m or 0) > DRIFT_GOAL_M or (v.alt_loss_m or 0) > ALT_LOSS_GOAL_M:
            misses.append(f"companion kill {i}: drift {_f(v.max_drift_m)} m (goal ≤ "
                          f"{DRIFT_GOAL_M}), altitude loss {_f(v.alt_loss_m)} m (goal ≤ "
                          f"{ALT_LOSS_GOAL_M})")
    lines += ["", "### GCS killed mid-mission", "",
              "| # | modes after kill | to failsafe (vehicle s) | ends | from home (m) | "
              "companion record | integrity | rows lost | flight closed as | frames db/file | "
              "tlog gap (ms) | frames lost (est.) | restart to serving (s) | reconnected |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, k in enumerate(gcs):
        v = k.vehicle
        lost = sum(k.rows_missing.values())
        ends = f"{v.final_mode}, {'armed' if v.final_armed else 'disarmed'}"
        lines.append(f"| {i} | {' → '.join(v.modes)} | {_f(v.time_to_failsafe_vehicle_s)} | "
                     f"{ends} | {v.final_offset_m:.1f} | "
                     f"{k.companion_state} | {k.integrity} | {lost} | {k.flight_end_reason} | "
                     f"{k.flight_frames_db}/{k.flight_frames_file} | {k.tlog_gap_s * 1e3:.0f} | "
                     f"{k.tlog_frames_lost_est:.1f} | {k.restart_wall_s:.1f} | "
                     f"{k.reconnected} |")
        if (k.integrity != "ok" or lost or v.disarmed_in_air or not k.reconnected
                or v.failsafe_mode != "RTL" or v.final_armed
                or k.flight_frames_db != k.flight_frames_file
                or not k.flight_end_matches_last_frame or k.journal_mode not in DURABLE):
            misses.append(f"GCS kill {i}: integrity {k.integrity}, rows lost {lost}, frames "
                          f"{k.flight_frames_db}/{k.flight_frames_file}, journal "
                          f"{k.journal_mode}, reconnected {k.reconnected}")
    lines += ["", "### GCS killed under write load (2 REST writers + 1 WebSocket client)", "",
              "| # | acked creates | acked updates | rows found | lost creates | lost updates | "
              "half missions | integrity | journal | WS msgs | restart (s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, w in enumerate(writes):
        lines.append(f"| {i} | {w.acked_creates} | {w.acked_updates} | {w.writer_rows_found} | "
                     f"{w.lost_creates} | {w.lost_updates} | {w.half_missions} | "
                     f"{w.integrity} | {w.journal_mode} | {w.ws_messages} | "
                     f"{w.restart_wall_s:.1f} |")
    lost_w = sum(w.lost_creates + w.lost_updates for w in writes)
    half_w = sum(w.half_missions for w in writes)
    bad_db = sum(1 for w in writes if w.integrity != "ok" or w.journal_mode not in DURABLE)
    if lost_w or half_w or bad_db:
        misses.append(f"write kills: {lost_w} acknowledged writes lost, {half_w} half "
                      f"missions, {bad_db} files not ok/WAL (goal 0 each)")
    restarts = [k.restart_wall_s for k in gcs] + [w.restart_wall_s for w in writes]
    gaps = [k.tlog_gap_s * 1e3 for k in gcs]
    fs = [k.vehicle.time_to_failsafe_vehicle_s for k in comp
          if k.vehicle.time_to_failsafe_vehicle_s is not None]
    lines += ["", "| summary | median | p95 | n |", "|---|---|---|---|",
              f"| GCS restart to serving (wall s) | {statistics.median(restarts):.2f} | "
              f"{_p95(restarts):.2f} | {len(restarts)} |"]
    if gaps:
        lines.append(f"| tlog lost at kill (ms) | {statistics.median(gaps):.0f} | "
                     f"{_p95(gaps):.0f} | {len(gaps)} |")
    if fs:
        lines.append(f"| companion kill → LOITER (vehicle s) | {statistics.median(fs):.2f} | "
                     f"{_p95(fs):.2f} | {len(fs)} |")
    acked = sum(w.acked_creates + w.acked_updates for w in writes)
    lines += ["", f"Acknowledged writes {acked}, lost {lost_w} (goal 0); half-written missions "
              f"{half_w} (goal 0)."]
    retried = [n for k in (*comp, *gcs) for n in k.notes]
    if retried:
        lines += ["", f"Mission starts tried again ({len(retried)}; set-up, not a kill "
                  "outcome):"] + [f"- {n}" for n in retried]
    lines += [""] + ([f"**Goal missed:** {m}" for m in misses] or ["All crash goals met."])
    figures: dict[str, float | int | str] = {
        "companion_kills": len(comp), "gcs_kills": len(gcs) + len(writes),
        "acked_writes": acked, "acked_writes_lost": lost_w, "half_missions": half_w,
        "gcs_restart_median_s": round(statistics.median(restarts), 3)}
    if gaps:
        figures["tlog_loss_at_kill_median_ms"] = round(statistics.median(gaps), 1)
    if fs:
        figures["companion_kill_to_loiter_median_vehicle_s"] = round(statistics.median(fs), 2)
    if comp:
        figures["companion_kill_max_flyback_m"] = round(max(k.stop.flyback_m for k in comp), 2)
        figures["companion_kill_max_stop_over_braking_m"] = round(
            max(k.stop.stop_m - k.stop.braking_m for k in comp), 2)
    return Section("Crash recovery", "\n".join(lines) + "\n", not misses, figures)


if __name__ == "__main__":  # python -m ecoswarm.reliability.crash [--full]
    import sys

    s = run("--full" not in sys.argv)
    print(s.markdown, json.dumps(s.figures))
