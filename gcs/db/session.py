"""Engine and session factory for SQLite (the default) or PostgreSQL (``postgresql+psycopg://``,
psycopg 3); the schema by migration (gcs.db.migrate) and the first-run admin account.

SQLite runs in WAL mode with ``synchronous=NORMAL``: a commit is in the WAL (OS page cache)
before it returns, so a killed GCS process loses nothing committed; only a power cut can lose
the last commits (never corrupt the file). PostgreSQL: a commit has returned once the server
has its WAL record (``synchronous_commit=on``, the default); sessions run in UTC. Every
multi-row change (a mission and its audit entry) is one ``Session.commit()``: one transaction.
"""

from __future__ import annotations

from sqlalchemy import create_engine, event, insert, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import Session, sessionmaker

from gcs.db.migrate import Migration, migration_lock, upgrade
from gcs.db.models import User

DIALECTS = ("sqlite", "postgresql")


class UnsupportedDatabase(ValueError):
    """A database URL of a kind the GCS does not run on (the message names the kinds)."""


def make_engine(url: str) -> Engine:
    try:
        dialect = make_url(url).get_backend_name()
    except ArgumentError as exc:
        raise UnsupportedDatabase(f"database URL: {exc}") from None
    if dialect == "sqlite":
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 15.0})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn, _record) -> None:  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        return engine
    if dialect == "postgresql":
        # timestamps come back in UTC whatever the server's TimeZone; a dead connection in the
        # pool (server restarted) is replaced instead of failing the request
        return create_engine(url, pool_pre_ping=True,
                             connect_args={"options": "-c timezone=UTC",
                                           "connect_timeout": 10})
    raise UnsupportedDatabase(f"database URL {make_url(url).render_as_string(True)}: the GCS "
                              f"runs on {' or '.join(DIALECTS)} (sqlite:///FILE or "
                              "postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB)")


def init_db(engine: Engine, first_admin_password: str) -> sessionmaker[Session]:
    """Migrate the schema to head (gcs.db.migrate); on an empty user table add ``admin`` who
    must change the password. Both in one locked step: GCSs starting at once make one admin."""
    migrate_and_seed(engine, first_admin_password)
    return sessionmaker(engine, expire_on_commit=False)


def migrate_and_seed(engine: Engine, first_admin_password: str) -> Migration:
    from gcs.auth import hash_password

    with migration_lock(engine) as conn:
        done = upgrade(conn)
        if conn.scalar(select(User.id).limit(1)) is None:
            conn.execute(insert(User).values(
                username="admin", password_hash=hash_password(first_admin_password),
                role="admin", must_change_password=True))
    return done
