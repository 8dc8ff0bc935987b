"""Engine and session factory; creates the tables and the first-run admin account."""

from __future__ import annotations

from sqlalchemy import create_engine, event, select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from gcs.db.models import Base, User


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_conn, _record) -> None:  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


def init_db(engine: Engine, first_admin_password: str) -> sessionmaker[Session]:
    """Create missing tables; on an empty user table add ``admin`` who must change password."""
    from gcs.auth import hash_password

    Base.metadata.create_all(engine)
    factory = sessionmaker(engine, expire_on_commit=False)
    with factory() as s:
        if s.scalar(select(User).limit(1)) is None:
            s.add(User(username="admin", password_hash=hash_password(first_admin_password),
                       role="admin", must_change_password=True))
            s.commit()
    return factory
