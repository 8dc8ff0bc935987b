"""Two GCS processes on one PostgreSQL, measured: they start at once, each sees the other's
missions and audit entries, and one is killed (SIGKILL) under write load while the other goes
on writing (`ecoswarm bench reliability --only shared_db`).

``two_gcs(root, url, rounds)`` runs it on a database URL and returns its facts; the
integration test (tests/integration/test_gcs_postgres.py) asserts on them, ``run`` makes the
report section on a throwaway server (gcs.db.pgcluster). Each GCS is a real `ecoswarm gcs`
process (Stack.start_gcs: no SITL, no companion) with its own state dir and gcs_id.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from ecoswarm.reliability import Section
from ecoswarm.reliability.crash import WriteKill, db_read, kill_gcs_writing, mission_body
from ecoswarm.reliability.stack import ADMIN_PASSWORD, Stack, StackError


@dataclass(frozen=True, slots=True)
class SideWrites:
    """The writes of the GCS that was not killed, while the other one was."""

    acked: int  # missions created (201)
    failed: int  # any other answer or a transport error: goal 0
    found: int  # of the acknowledged, in the database afterwards


@dataclass(frozen=True, slots=True)
class SharedDb:
    start_both_wall_s: float  # both started at once, until both serve
    admins: int  # rows named admin after both first starts: goal 1
    revisions: tuple[str, ...]  # alembic_version rows: goal one, the head
    password_seen_by_b: bool  # the first-run password changed on A works on B
    a_sees_b_mission: bool
    b_sees_a_edit: bool
    audit_on_both: bool  # the same audit entries (B's create, A's update) through either
    kills: tuple[WriteKill, ...]  # A killed under load, restarted
    b_during_kills: tuple[SideWrites, ...]
    b_served_after: bool
    gcs_ids: tuple[str, ...]  # the two names the GCSs gave themselves
    notes: tuple[str, ...] = field(default=())


def _b_writer(c: httpx.Client, tag: str, stop: threading.Event, acked: list[int],
              failed: list[str]) -> None:
    body, k = mission_body(44.418163, 26.086555, tag), 0
    while not stop.is_set():
        k += 1
        try:
            r = c.post("/missions", json=dict(body, name=f"{tag}-{k}"))
        except httpx.HTTPError as exc:
            failed.append(f"{type(exc).__name__}")
            continue
        if r.status_code == 201:
            acked.append(r.json()["id"])
        else:
            failed.append(f"{r.status_code} {r.text[:120]}")
        time.sleep(0.02)


def _login(stack: Stack, password: str) -> httpx.Client | None:
    c = httpx.Client(base_url=f"{stack.gcs_url}/api/v1", timeout=20.0)
    r = c.post("/auth/login", json={"username": "admin", "password": password})
    if r.status_code != 200:
        c.close()
        return None
    c.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
    return c


def two_gcs(root: Path, url: str, rounds: int = 1) -> SharedDb:
    a, b = Stack(root / "a", database_url=url), Stack(root / "b", database_url=url)
    try:
        t0 = time.monotonic()
        started = [threading.Thread(target=s.start_gcs) for s in (a, b)]
        for t in started:
            t.start()
        for t in started:
            t.join(120)
        if not (a.alive("gcs") and b.alive("gcs")):
            raise StackError(f"a GCS did not start:\n{a.log_tail('gcs')}\n{b.log_tail('gcs')}")
        start_s = time.monotonic() - t0
        admins = len(db_read(url, "SELECT id FROM users WHERE username = 'admin'"))
        revisions = tuple(r[0] for r in db_read(url, "SELECT version_num FROM alembic_version"))
        ca = a.client()  # changes the first-run password: in the shared user table
        cb = _login(b, ADMIN_PASSWORD)
        password_seen = cb is not None
        if cb is None:
            raise StackError("GCS B refused the password set through GCS A")
        body = mission_body(44.418163, 26.086555, "from-b")
        mid = cb.post("/missions", json=body).raise_for_status().json()["id"]
        a_sees = any(m["id"] == mid for m in ca.get("/missions").json())
        ca.put(f"/missions/{mid}", json=dict(body, name="edited-on-a")).raise_for_status()
        b_sees = cb.get(f"/missions/{mid}").json()["name"] == "edited-on-a"
        audit_a, audit_b = ({(e["at"], e["action"], e["target"])
                             for e in c.get("/audit", params={"limit": 50}).json()}
                            for c in (ca, cb))
        audit_on_both = audit_a == audit_b and {("mission.create", f"mission {mid}"), (
            "mission.update", f"mission {mid}")} <= {(act, target) for _, act, target in audit_a}
        kills, sides = [], []
        for i in range(rounds):
            stop, acked, failed = threading.Event(), [], []
            writer = threading.Thread(target=_b_writer,
                                      args=(cb, f"b{i}", stop, acked, failed))
            writer.start()
            kills.append(kill_gcs_writing(a, i, ws_client=False))  # kills A, restarts it
            stop.set()
            writer.join(30)
            ids = {r[0] for r in db_read(url, "SELECT id FROM missions WHERE name LIKE :p",
                                         p=f"b{i}-%")}
            sides.append(SideWrites(len(acked), len(failed), len(set(acked) & ids)))
        b_after = cb.get("/missions").status_code == 200 and \
            a.client().get("/missions").status_code == 200
        ids = tuple(sorted(p.read_text().strip() for p in (a.gcs_dir / "gcs_id",
                                                            b.gcs_dir / "gcs_id")))
        return SharedDb(start_s, admins, revisions, password_seen, a_sees, b_sees,
                        audit_on_both, tuple(kills), tuple(sides), b_after, ids)
    finally:
        a.stop()
        b.stop()


def run(quick: bool) -> Section:
    import tempfile

    from gcs.db.pgcluster import PgCluster, PgUnavailable

    rounds = 2 if quick else 10
    try:
        cluster = PgCluster.start()
    except PgUnavailable as exc:
        return Section("Shared PostgreSQL", f"Not run: {exc}.\n", False)
    with cluster, tempfile.TemporaryDirectory(prefix="ecoswarm-shared-") as tmp:
        facts = two_gcs(Path(tmp), cluster.create_database("shared"), rounds)
    return _section(facts)


def _section(f: SharedDb) -> Section:
    lines = ["Two `ecoswarm gcs` processes, own state dirs, one PostgreSQL (a throwaway server "
             "from Debian's binaries, fsync on) on loopback; GCS A is SIGKILLed under 2 REST "
             "writers while GCS B writes too, then restarted.", "",
             f"- started at once, both serving after {f.start_both_wall_s:.1f} s: "
             f"{f.admins} admin row(s), schema revision(s) {', '.join(f.revisions)}",
             f"- first-run password changed on A accepted by B: {f.password_seen_by_b}; a "
             f"mission made on B listed on A: {f.a_sees_b_mission}; edited on A, read on B: "
             f"{f.b_sees_a_edit}; the same audit entries through either: {f.audit_on_both}",
             "", "| round | A acked creates | A acked updates | lost | half missions | "
             "integrity (amcheck) | durability | A restart (s) | B acked | B failed | B lost |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    misses = []
    for i, (k, b) in enumerate(zip(f.kills, f.b_during_kills, strict=True)):
        lost = k.lost_creates + k.lost_updates
        lines.append(f"| {i} | {k.acked_creates} | {k.acked_updates} | {lost} | "
                     f"{k.half_missions} | {k.integrity} | {k.journal_mode} | "
                     f"{k.restart_wall_s:.1f} | {b.acked} | {b.failed} | {b.acked - b.found} |")
        if lost or k.half_missions or k.integrity != "ok" or b.failed or b.acked != b.found:
            misses.append(f"round {i}: A lost {lost}, half {k.half_missions}, integrity "
                          f"{k.integrity}; B failed {b.failed}, lost {b.acked - b.found}")
    if (f.admins != 1 or len(f.revisions) != 1 or not f.password_seen_by_b
            or not f.a_sees_b_mission or not f.b_sees_a_edit or not f.audit_on_both
            or not f.b_served_after or len(set(f.gcs_ids)) != 2):
        misses.append("sharing: " + repr(f)[:300])
    acked = sum(k.acked_creates + k.acked_updates for k in f.kills)
    b_acked = sum(b.acked for b in f.b_during_kills)
    lines += ["", f"A: {acked} acknowledged writes over {len(f.kills)} kills, "
              f"{sum(k.lost_creates + k.lost_updates for k in f.kills)} lost; B: {b_acked} "
              f"acknowledged while A died and restarted, "
              f"{sum(b.failed for b in f.b_during_kills)} failed (goal 0 each).", ""]
    lines += [f"**Goal missed:** {m}" for m in misses] or ["All shared-database goals met."]
    figures: dict[str, float | int | str] = {
        "kills": len(f.kills), "acked_writes_a": acked, "acked_writes_b": b_acked,
        "lost_writes": sum(k.lost_creates + k.lost_updates for k in f.kills)
        + sum(b.acked - b.found for b in f.b_during_kills),
        "b_failed_writes": sum(b.failed for b in f.b_during_kills),
        "start_both_wall_s": round(f.start_both_wall_s, 2)}
    return Section("Shared PostgreSQL", "\n".join(lines) + "\n", not misses, figures)
