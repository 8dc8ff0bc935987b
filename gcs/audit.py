"""The audit log: every command and mission change, with who and when (blocking; call it from
sync routes or through ``run_in_threadpool``)."""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from gcs.db.models import AuditEntry


def record(sessions: sessionmaker[Session], username: str, action: str, target: str = "",
           detail: dict | None = None, outcome: str = "ok", message: str = "") -> None:
    with sessions() as s:
        s.add(AuditEntry(username=username, action=action, target=target, detail=detail or {},
                         outcome=outcome, message=message[:2000]))
        s.commit()
