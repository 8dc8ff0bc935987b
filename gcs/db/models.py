"""Tables: operators and their tokens, missions, the audit log, recorded flights (tlogs).

The schema is made and changed by the Alembic migrations in gcs/db/migrations (run at start-up
by gcs.db.migrate); a change here needs a new revision there (tests/unit/test_db_migrations.py
checks that upgrade head equals these models on SQLite and PostgreSQL)."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import JSON, DateTime, ForeignKey, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    password_hash: Mapped[str] = mapped_column(String(256))
    role: Mapped[str] = mapped_column(String(16))  # "viewer" | "operator" | "admin"
    must_change_password: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # set by an admin (PATCH /users/{name} {"disabled": true}): no log-in, no token works;
    # NULL = enabled (and in rows from before 0.3)
    disabled_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class Token(Base):
    __tablename__ = "tokens"

    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)  # sha256 hex
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class Mission(Base):
    __tablename__ = "missions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128))
    body: Mapped[dict] = mapped_column(JSON)  # a validated MissionIn, as JSON
    created_by: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    state: Mapped[str] = mapped_column(String(16), default="draft")
    # the GCS (gcs.db.ownership.gcs_id) executing it, or that last did; NULL before 0002
    run_by: Mapped[str | None] = mapped_column(String(64), nullable=True)


class AuditEntry(Base):
    __tablename__ = "audit"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    username: Mapped[str] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(64))  # "command.arm", "mission.update", ...
    target: Mapped[str] = mapped_column(String(64), default="")  # "vehicle 1", "mission 3"
    detail: Mapped[dict] = mapped_column(JSON, default=dict)
    outcome: Mapped[str] = mapped_column(String(32), default="ok")
    message: Mapped[str] = mapped_column(Text, default="")


class Flight(Base):
    __tablename__ = "flights"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    sysid: Mapped[int] = mapped_column(Integer, index=True)
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    path: Mapped[str] = mapped_column(String(512))
    frames: Mapped[int] = mapped_column(Integer, default=0)
    # why it ended: "disarmed", "gcs stopped", or "interrupted: …" (closed at the next start-up
    # after the GCS died with it open); NULL while recording (and in rows from before 0.2)
    end_reason: Mapped[str | None] = mapped_column(String(128), nullable=True)
    # the GCS (gcs.db.ownership.gcs_id) that recorded it; NULL in rows from before 0002
    recorded_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
