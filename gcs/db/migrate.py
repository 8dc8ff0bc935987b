"""Schema migrations at start-up: Alembic ``upgrade head`` on SQLite or PostgreSQL, one GCS at a
time, and the adoption of a database made before migrations.

- Several GCS processes may start at once on one database: on PostgreSQL the whole upgrade
  (and the first-run admin, gcs.db.session) is one transaction under an advisory lock
  (``pg_advisory_xact_lock``; PostgreSQL's DDL is transactional: all or nothing); on SQLite
  an exclusive ``flock`` on ``<database file>.migrate.lock``.
- A database with the GCS's tables but no ``alembic_version`` was made by ``create_all``
  (ecoswarm before migrations): columns added by the pre-0.2 start-up are added, then it is
  compared with revision 0001 (gcs.db.baseline); when it matches it is stamped 0001 and
  upgraded from there, else ``SchemaMismatch`` lists the differences and nothing is changed.

Blocking: call it from a worker thread in async code.
"""

from __future__ import annotations

import contextlib
import fcntl
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.config import Config
from alembic.migration import MigrationContext
from sqlalchemy import Column, inspect, text
from sqlalchemy.engine import Connection, Engine

from gcs.db.baseline import BASELINE, PRE_0_2_COLUMNS

MIGRATIONS_DIR = Path(__file__).with_name("migrations")
BASELINE_REVISION = "0001"
# one advisory-lock key for "migrating the ecoswarm GCS schema" in this database
LOCK_KEY = zlib.crc32(b"ecoswarm.gcs.migrate") - 2**31


class SchemaMismatch(RuntimeError):
    """An unversioned database whose tables are not the ones ecoswarm made: not adopted."""

    def __init__(self, url: str, differences: list[str]) -> None:
        self.differences = differences
        super().__init__(f"database {url} has GCS tables but no alembic_version and does not "
                         "match the schema ecoswarm made before migrations (revision "
                         f"{BASELINE_REVISION}): " + "; ".join(differences[:10]))


@dataclass(frozen=True, slots=True)
class Migration:
    """What start-up did to the schema: revisions before and after (None = no schema),
    whether an unversioned database was adopted, and the columns added to it."""

    dialect: str
    before: str | None
    after: str
    adopted: bool
    added_columns: tuple[str, ...] = ()


def alembic_config(connection: Connection | None = None) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.attributes["connection"] = connection
    return cfg


def current_revision(conn: Connection) -> str | None:
    return MigrationContext.configure(conn).get_current_revision()


def head_revision() -> str:
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, f"no revisions in {MIGRATIONS_DIR}"
    return head


@contextlib.contextmanager
def migration_lock(engine: Engine) -> Iterator[Connection]:
    """A connection in a transaction that no other GCS migrating this database holds too."""
    if engine.dialect.name == "postgresql":
        with engine.begin() as conn:
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": LOCK_KEY})
            yield conn
        return
    db = engine.url.database if engine.dialect.name == "sqlite" else None
    if not db or db == ":memory:" or db.startswith("file:"):
        with engine.begin() as conn:
            yield conn
        return
    with open(f"{db}.migrate.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released on close; blocking: a worker thread
        with engine.begin() as conn:
            yield conn


def schema_differences(conn: Connection, metadata) -> list[str]:  # noqa: ANN001
    """Alembic's autogenerate comparison of the live schema with ``metadata``, as sentences;
    [] when they match (tables, columns, types, nullability, indexes, foreign keys)."""
    ctx = MigrationContext.configure(conn, opts={"compare_type": True})
    out = []
    for diff in compare_metadata(ctx, metadata):
        for d in diff if isinstance(diff, list) else [diff]:
            out.append(" ".join(str(_name(x)) for x in d))
    return [d for d in out if "alembic_version" not in d]


def _name(x: object) -> object:
    return getattr(x, "name", x)


def adopt(conn: Connection) -> tuple[str, ...]:
    """Stamp an unversioned database made by ``create_all`` as the baseline, after adding the
    columns the pre-0.2 start-up used to add; the columns added. Raises SchemaMismatch."""
    insp = inspect(conn)
    tables = set(insp.get_table_names())
    added = []
    for table, column in PRE_0_2_COLUMNS:
        if table in tables and column not in {c["name"] for c in insp.get_columns(table)}:
            col: Column = BASELINE.tables[table].c[column]
            sql_type = col.type.compile(dialect=conn.dialect)
            conn.execute(text(f"ALTER TABLE {table} ADD COLUMN {column} {sql_type}"))
            added.append(f"{table}.{column}")
    diffs = schema_differences(conn, BASELINE)
    if diffs:
        raise SchemaMismatch(conn.engine.url.render_as_string(hide_password=True), diffs)
    command.stamp(alembic_config(conn), BASELINE_REVISION)
    return tuple(added)


def upgrade(conn: Connection) -> Migration:
    """Bring the schema to head on ``conn`` (inside migration_lock): create it on an empty
    database, adopt an unversioned one, apply the revisions it lacks."""
    before = current_revision(conn)
    adopted, added = False, ()
    if before is None and set(inspect(conn).get_table_names()) & set(BASELINE.tables):
        added = adopt(conn)
        adopted = True
    command.upgrade(alembic_config(conn), "head")
    after = current_revision(conn)
    assert after is not None
    return Migration(conn.dialect.name, before, after, adopted, added)
