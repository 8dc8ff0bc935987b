"""The GCS schema by Alembic, on SQLite and a real PostgreSQL (tests/conftest.py): upgrade head
from empty equals the models, a database made before migrations is adopted (or refused when it
is not ours), GCSs starting at once migrate once and make one admin, and the rows several GCSs
share: a mission claimed by one cannot be started by another, recovery touches only its own."""

from __future__ import annotations

import sqlite3
import threading
from datetime import UTC, datetime
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, inspect, select, text
from sqlalchemy.engine import make_url

from gcs.core.errors import Conflict, NotFound
from gcs.db.baseline import BASELINE
from gcs.db.migrate import SchemaMismatch, head_revision, schema_differences
from gcs.db.models import AuditEntry, Base, Flight, Mission, User
from gcs.db.ownership import claim_mission, gcs_id, release_mission
from gcs.db.recovery import recover
from gcs.db.session import UnsupportedDatabase, init_db, make_engine, migrate_and_seed

pytestmark = pytest.mark.unit
BEFORE_ALEMBIC_SQL = Path(__file__).parents[1] / "data" / "gcs_schema_before_alembic.sql"


def make_pre_alembic(url: str, without_end_reason: bool = False) -> None:
    """A database as ecoswarm made it before migrations, one row (id 1) in each table: SQLite
    from the schema dump of that code, PostgreSQL from the frozen baseline (the same models
    through create_all)."""
    engine = make_engine(url)
    try:
        if engine.dialect.name == "sqlite":
            sql = BEFORE_ALEMBIC_SQL.read_text()
            if without_end_reason:
                sql = sql.replace(",\n\tend_reason VARCHAR(128)", "")
            con = sqlite3.connect(engine.url.database)
            con.executescript(sql)
            con.close()
        else:
            BASELINE.create_all(engine)
            if without_end_reason:
                with engine.begin() as conn:
                    conn.execute(text("ALTER TABLE flights DROP COLUMN end_reason"))
        with engine.begin() as conn:
            now = datetime(2026, 1, 1, tzinfo=UTC)
            conn.execute(BASELINE.tables["users"].insert().values(
                username="admin", password_hash="x", role="admin",
                must_change_password=False, created_at=now))
            conn.execute(BASELINE.tables["missions"].insert().values(
                name="old", body={"name": "old"}, created_by="admin", created_at=now,
                updated_at=now, state="running"))
            conn.execute(BASELINE.tables["audit"].insert().values(
                at=now, username="admin", action="mission.create", target="mission 1",
                detail={}, outcome="ok", message=""))
            conn.execute(text("INSERT INTO flights (sysid, started_at, path, frames) "
                              "VALUES (1, :t, '/gone.tlog', 0)"), {"t": now})
    finally:
        engine.dispose()


def test_upgrade_from_empty_equals_the_models(database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        first = migrate_and_seed(engine, "admin")
        assert (first.before, first.after, first.adopted) == (None, head_revision(), False)
        with engine.connect() as conn:
            assert schema_differences(conn, Base.metadata) == []
            assert "alembic_version" in inspect(conn).get_table_names()
        again = migrate_and_seed(engine, "admin")
        assert (again.before, again.after, again.adopted) == (head_revision(),) * 2 + (False,)
        with engine.connect() as conn:
            assert conn.scalar(select(func.count()).select_from(User)) == 1
    finally:
        engine.dispose()


@pytest.mark.parametrize("without_end_reason", [False, True], ids=["0.2", "pre-0.2"])
def test_database_made_before_migrations_is_adopted(database_url: str,
                                                    without_end_reason: bool) -> None:
    make_pre_alembic(database_url, without_end_reason)
    engine = make_engine(database_url)
    try:
        done = migrate_and_seed(engine, "admin")
        assert (done.before, done.after, done.adopted) == (None, head_revision(), True)
        assert done.added_columns == (("flights.end_reason",) if without_end_reason else ())
        with engine.connect() as conn:
            assert schema_differences(conn, Base.metadata) == []
        sessions = init_db(engine, "admin")  # a second start: nothing more to do
        with sessions() as s:
            assert [u.username for u in s.scalars(select(User))] == ["admin"]  # not twice
            assert s.get(Mission, 1).run_by is None and s.get(AuditEntry, 1) is not None
        rec = recover(sessions, owner="me")  # rows from before name no GCS: this one's
        assert (rec.flights_closed, rec.missions_interrupted) == ((1,), (1,))
        with sessions() as s:
            assert s.get(Flight, 1).end_reason.startswith("interrupted: tlog unreadable")
            assert s.get(Mission, 1).state == "interrupted"
            assert s.scalar(select(func.count()).select_from(AuditEntry)) == 2  # + interrupted
    finally:
        engine.dispose()


def test_unversioned_database_that_is_not_ours_is_refused_untouched(
        database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        with engine.begin() as conn:
            conn.execute(text("CREATE TABLE missions (id INTEGER PRIMARY KEY, title TEXT)"))
        with pytest.raises(SchemaMismatch) as exc:
            migrate_and_seed(engine, "admin")
        assert "no alembic_version" in str(exc.value) and exc.value.differences
        password = make_url(database_url).password
        assert password is None or password not in str(exc.value)  # the URL is shown hidden
        with engine.connect() as conn:
            assert set(inspect(conn).get_table_names()) == {"missions"}  # nothing changed
    finally:
        engine.dispose()


def test_gcss_starting_at_once_migrate_once_and_make_one_admin(database_url: str) -> None:
    engines = [make_engine(database_url) for _ in range(4)]  # four pools: four processes
    errors: list[BaseException] = []
    gate = threading.Barrier(len(engines))

    def start(engine) -> None:  # noqa: ANN001
        gate.wait()
        try:
            init_db(engine, "admin")
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=start, args=(e,)) for e in engines]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    try:
        assert errors == []
        with engines[0].connect() as conn:
            assert conn.scalar(select(func.count()).select_from(User)) == 1
            assert conn.scalar(text("SELECT version_num FROM alembic_version")) == \
                head_revision()
    finally:
        for e in engines:
            e.dispose()


def test_a_mission_claimed_by_one_gcs_cannot_be_started_by_another(database_url: str) -> None:
    engines = [make_engine(database_url) for _ in range(2)]
    try:
        a, b = (init_db(e, "admin") for e in engines)
        with a() as s:
            s.add_all([Mission(name=f"m{i}", body={}, created_by="admin") for i in range(6)])
            s.commit()
        assert claim_mission(a, 1, "gcs-a") == "draft"
        with pytest.raises(Conflict, match="uploading on GCS gcs-a"):
            claim_mission(b, 1, "gcs-b")
        assert claim_mission(a, 1, "gcs-a") == "uploading"  # its own: the executor decides
        release_mission(a, 1, "gcs-a", "draft")  # a start that failed gives it back
        assert claim_mission(b, 1, "gcs-b") == "draft"
        with pytest.raises(NotFound):
            claim_mission(b, 99, "gcs-b")
        # at the same moment, from two pools: exactly one wins each mission
        for mission_id in range(2, 7):
            gate, wins, losses = threading.Barrier(2), [], []

            def race(sessions, owner: str, mid: int = mission_id, g=gate, w=wins,  # noqa: ANN001
                     lo=losses) -> None:
                g.wait()
                try:
                    claim_mission(sessions, mid, owner)
                    w.append(owner)
                except Conflict:
                    lo.append(owner)

            threads = [threading.Thread(target=race, args=(sess, name))
                       for sess, name in ((a, "gcs-a"), (b, "gcs-b"))]
            for t in threads:
                t.start()
            for t in threads:
                t.join(30)
            assert len(wins) == 1 and len(losses) == 1, (mission_id, wins, losses)
            with a() as s:
                assert s.get(Mission, mission_id).run_by == wins[0]
    finally:
        for e in engines:
            e.dispose()


def test_recovery_touches_only_the_rows_of_the_gcs_that_restarts(database_url: str,
                                                                  tmp_path: Path) -> None:
    engine = make_engine(database_url)
    try:
        sessions = init_db(engine, "admin")
        with sessions() as s:
            for owner in ("gcs-a", "gcs-b"):
                s.add(Mission(name=owner, body={}, created_by="admin", state="running",
                              run_by=owner))
                s.add(Flight(sysid=1, path=str(tmp_path / f"{owner}.tlog"), recorded_by=owner))
            s.commit()
        first = recover(sessions, owner="gcs-a")
        assert (len(first.flights_closed), len(first.missions_interrupted)) == (1, 1)
        with sessions() as s:
            states = {m.run_by: m.state for m in s.scalars(select(Mission))}
            ended = {f.recorded_by: f.ended_at for f in s.scalars(select(Flight))}
        assert states == {"gcs-a": "interrupted", "gcs-b": "running"}  # b still flies it
        assert ended["gcs-a"] is not None and ended["gcs-b"] is None
    finally:
        engine.dispose()


def test_gcs_id_is_made_once_and_kept(tmp_path: Path) -> None:
    first = gcs_id(tmp_path)
    assert first == gcs_id(tmp_path) == (tmp_path / "gcs_id").read_text().strip()
    assert gcs_id(tmp_path, "field-laptop-2") == "field-laptop-2"
    assert gcs_id(tmp_path / "other") != first


def test_unsupported_database_url_is_a_typed_error() -> None:
    for url in ("mysql://u:secret@h/db", "not a url"):
        with pytest.raises(UnsupportedDatabase) as exc:
            make_engine(url)
        assert "secret" not in str(exc.value)


def test_a_value_the_database_cannot_store_is_422_never_500(tmp_path: Path,
                                                            database_url: str) -> None:
    """PostgreSQL refuses NUL characters in text (SQLite keeps them): a typed 422, nothing
    half-written."""
    from gcs.app import create_app
    from gcs.core.config import Settings

    with TestClient(create_app(Settings(state_dir=tmp_path, links=[], tile_url="",
                                        database_url=database_url))) as c:
        h = {"Authorization": "Bearer " + c.post("/api/v1/auth/login", json={
            "username": "admin", "password": "admin"}).json()["access_token"]}
        c.post("/api/v1/auth/password", headers=h,
               json={"old_password": "admin", "new_password": "operator-pass-1"})
        body = {"name": "nul\x00name", "vehicles": [{"sysid": 1, "waypoints": [
            {"lat": 44.4182, "lon": 26.0866, "alt_m": 10},
            {"lat": 44.4185, "lon": 26.0866, "alt_m": 10}]}]}
        r = c.post("/api/v1/missions", headers=h, json=body)
        missions = c.get("/api/v1/missions", headers=h).json()
        if database_url.startswith("postgresql"):
            assert r.status_code == 422 and r.json()["cause"] == "invalid_input", r.text
            assert "NUL" in r.json()["message"] and missions == []
        else:
            assert r.status_code == 201 and len(missions) == 1


def test_postgresql_down_is_503_and_the_gcs_recovers_when_it_is_back(tmp_path: Path,
                                                                     pg_cluster) -> None:  # noqa: ANN001
    """Its own server (the session's stays up): stopped under a running GCS, a request is a
    typed 503 naming the cause; started again, the pool replaces its dead connections."""
    from gcs.app import create_app
    from gcs.core.config import Settings
    from gcs.db.pgcluster import PgCluster

    with PgCluster.start() as pg, TestClient(create_app(Settings(
            state_dir=tmp_path, links=[], tile_url="",
            database_url=pg.create_database("gcs")))) as c:
        token = c.post("/api/v1/auth/login", json={"username": "admin", "password": "admin"}
                       ).json()["access_token"]
        h = {"Authorization": f"Bearer {token}"}
        assert c.get("/api/v1/auth/me", headers=h).status_code == 200
        pg.stop()
        r = c.get("/api/v1/auth/me", headers=h)
        assert r.status_code == 503 and r.json()["cause"] == "database_unavailable", r.text
        assert r.headers["retry-after"] == "2" and pg.password not in r.text
        pg.resume()
        assert c.get("/api/v1/auth/me", headers=h).status_code == 200
