"""Engine and session factory; creates the tables and the first-run admin account.

SQLite runs in WAL mode with ``synchronous=NORMAL``: a commit is in the WAL (OS page cache)
before it returns, so a killed GCS process loses nothing committed; only a power cut can lose
the last commits (never corrupt the file). Every multi-row change (a mission and its audit
entry) is one ``Session.commit()``: one transaction.
"""

from __future__ import annotations

from sqlalchemy import create_engine, event, inspect, select, text
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from gcs.db.models import Base, User

# columns added after the first release: (table, column, SQL type); created on start-up in a
# database made before them (create_all adds tables, never columns). Nullable, no default.
ADDED_COLUMNS = (("flights", "end_reason", "VARCHAR(128)"),
                 ("users", "disabled_at", "TIMESTAMP WITH TIME ZONE"))


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 15.0})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn, _record) -> None:  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


def add_missing_columns(engine: Engine) -> list[str]:
    """ALTER TABLE … ADD COLUMN for each of ADDED_COLUMNS the database lacks; their names."""
    added = []
    existing = {t: {c["name"] for c in inspect(engine).get_columns(t)}
                for t in {t for t, _, _ in ADDED_COLUMNS}}
    with engine.begin() as conn:
        for table, column, sql_type in ADDED_COLUMNS:
            if column not in existing[table]:
                conn.execute(text(f"ALTER TABLE {table} ADD COLUMN {column} {sql_type}"))
                added.append(f"{table}.{column}")
    return added


def init_db(engine: Engine, first_admin_password: str) -> sessionmaker[Session]:
    """Create missing tables and columns; on an empty user table add ``admin`` who must change
    the password."""
    from gcs.auth import hash_password

    Base.metadata.create_all(engine)
    add_missing_columns(engine)
    factory = sessionmaker(engine, expire_on_commit=False)
    with factory() as s:
        if s.scalar(select(User).limit(1)) is None:
            s.add(User(username="admin", password_hash=hash_password(first_admin_password),
                       role="admin", must_change_password=True))
            s.commit()
    return factory
