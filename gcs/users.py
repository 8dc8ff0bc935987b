"""User management by an admin: role, disable/enable, password reset, delete; each change and
its audit entry are one transaction, and no change may leave the GCS without an enabled admin.

The last-admin rule holds under concurrent requests (also from several GCS processes sharing
one database): the enabled admins' rows are locked first (``SELECT … FOR UPDATE`` on
PostgreSQL; SQLite has one writer, and the recount runs after this transaction's own write,
so it sees every committed change), the change is written, the enabled admins are counted
again, and the change is rolled back with ``LastAdmin`` when none is left.

Blocking (SQLAlchemy): call from sync routes. Disabling, deleting and resetting a password
revoke every token of the user in the same transaction; the caller closes their open
WebSockets (gcs.api.routes.ws.OpenSockets) once it has committed.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import UTC, datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gcs.auth import hash_password, revoke_all_tokens
from gcs.core.errors import Conflict, LastAdmin, NotFound
from gcs.db.models import AuditEntry, User


def _enabled_admins(session: Session, lock: bool = False) -> list[int]:
    q = (select(User.id).where(User.role == "admin", User.disabled_at.is_(None))
         .order_by(User.id))
    return list(session.scalars(q.with_for_update() if lock else q))


Entries = list[tuple[str, dict]]  # (audit action, detail) for each change made


def _change(session: Session, actor: str, username: str, verb: str,
            apply: Callable[[User], Entries], field: str | None = None) -> User:
    """Apply ``apply(user)`` under the last-admin rule and audit what it returns; commit."""
    _enabled_admins(session, lock=True)
    user = session.scalar(select(User).where(User.username == username))
    if user is None:
        raise NotFound(f"no user {username!r}", field="username")
    was_admin = user.role == "admin" and user.disabled_at is None
    entries = apply(user)
    session.flush()
    refused = was_admin and not _enabled_admins(session)
    if refused:
        session.rollback()
    for action, detail in entries:
        if refused:  # nothing was revoked
            detail = {k: v for k, v in detail.items() if k != "tokens_revoked"}
        session.add(AuditEntry(username=actor, action=action, target=username[:64],
                               detail=detail, outcome="conflict" if refused else "ok",
                               message="refused: the last enabled admin" if refused else ""))
    session.commit()
    if refused:
        raise LastAdmin(f"{username!r} is the last enabled admin and cannot be {verb}: add or "
                        f"enable another admin first", field=field)
    return user


def update_user(session: Session, actor: str, username: str, role: str | None = None,
                disabled: bool | None = None) -> User:
    """A new role and/or disabled/enabled, in one transaction. Disabling revokes the user's
    tokens."""
    def apply(u: User) -> Entries:
        entries: Entries = []
        if role is not None:
            entries.append(("user.role", {"from": u.role, "to": role}))
            u.role = role
        if disabled and u.disabled_at is None:
            u.disabled_at = datetime.now(UTC)
            entries.append(("user.disable", {"tokens_revoked": revoke_all_tokens(session, u.id)}))
        elif disabled is not None and not disabled:
            u.disabled_at = None
            entries.append(("user.enable", {}))
        return entries

    verb = "disabled" if disabled else f"made {role}"
    return _change(session, actor, username, verb, apply, "disabled" if disabled else "role")


def reset_password(session: Session, actor: str, username: str, new_password: str,
                   must_change: bool) -> User:
    """Set a password the user must (by default) change at the next log-in; the user's old
    tokens stop working."""
    def apply(u: User) -> Entries:
        u.password_hash = hash_password(new_password)
        u.must_change_password = must_change
        return [("user.password_reset", {"must_change_password": must_change,
                                         "tokens_revoked": revoke_all_tokens(session, u.id)})]

    return _change(session, actor, username, "reset", apply)


def delete_user(session: Session, actor: str, username: str) -> User:
    """Delete the user and their tokens (audit entries and missions keep the name)."""
    def apply(u: User) -> Entries:
        detail = {"role": u.role, "tokens_revoked": revoke_all_tokens(session, u.id)}
        session.delete(u)
        return [("user.delete", detail)]

    return _change(session, actor, username, "deleted", apply)


def create_user(session: Session, actor: str, username: str, password: str,
                role: str) -> User:
    if session.scalar(select(func.count()).select_from(User)
                      .where(User.username == username)):
        raise Conflict(f"user {username!r} exists", field="username")
    user = User(username=username, password_hash=hash_password(password), role=role,
                must_change_password=False)
    session.add(user)
    session.add(AuditEntry(username=actor, action="user.create", target=username,
                           detail={"role": role}))
    session.commit()
    return user
