"""The schema as it stood when migrations began (revision ``0001``), frozen: what migration
0001 creates and what an unversioned database (made by ``create_all`` before Alembic) must
match to be adopted (gcs.db.migrate). Never edit it: later changes are new revisions."""

from __future__ import annotations

from sqlalchemy import (
    JSON,
    Boolean,
    Column,
    DateTime,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
)

BASELINE = MetaData()
TZ = DateTime(timezone=True)

Table("users", BASELINE,
      Column("id", Integer, primary_key=True),
      Column("username", String(64), nullable=False),
      Column("password_hash", String(256), nullable=False),
      Column("role", String(16), nullable=False),
      Column("must_change_password", Boolean, nullable=False),
      Column("created_at", TZ, nullable=False),
      Index("ix_users_username", "username", unique=True))
Table("tokens", BASELINE,
      Column("token_hash", String(64), primary_key=True),
      Column("user_id", Integer, ForeignKey("users.id", ondelete="CASCADE"), nullable=False),
      Column("expires_at", TZ, nullable=False),
      Index("ix_tokens_user_id", "user_id"))
Table("missions", BASELINE,
      Column("id", Integer, primary_key=True),
      Column("name", String(128), nullable=False),
      Column("body", JSON, nullable=False),
      Column("created_by", String(64), nullable=False),
      Column("created_at", TZ, nullable=False),
      Column("updated_at", TZ, nullable=False),
      Column("state", String(16), nullable=False))
Table("audit", BASELINE,
      Column("id", Integer, primary_key=True),
      Column("at", TZ, nullable=False),
      Column("username", String(64), nullable=False),
      Column("action", String(64), nullable=False),
      Column("target", String(64), nullable=False),
      Column("detail", JSON, nullable=False),
      Column("outcome", String(32), nullable=False),
      Column("message", Text, nullable=False),
      Index("ix_audit_at", "at"))
Table("flights", BASELINE,
      Column("id", Integer, primary_key=True),
      Column("sysid", Integer, nullable=False),
      Column("started_at", TZ, nullable=False),
      Column("ended_at", TZ, nullable=True),
      Column("path", String(512), nullable=False),
      Column("frames", Integer, nullable=False),
      Column("end_reason", String(128), nullable=True),
      Index("ix_flights_sysid", "sysid"))

# columns a database made before 0.2 lacks (create_all never added columns; the start-up added
# them, nullable, no default): adoption adds them before comparing
PRE_0_2_COLUMNS = (("flights", "end_reason"),)
