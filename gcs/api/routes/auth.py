"""Log-in, log-out, password change and the audit log (users: routes/users.py)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from sqlalchemy import select

from gcs.api.deps import (
    AnyUser,
    LoginLimiterDep,
    SessionDep,
    SettingsDep,
    TokenDep,
    ViewerUser,
)
from gcs.auth import (
    authenticate,
    hash_password,
    issue_token,
    revoke_other_tokens,
    revoke_token,
    verify_password,
)
from gcs.core.errors import AccountDisabled, InvalidField, Unauthorized
from gcs.db.models import AuditEntry, User
from gcs.schemas.auth import AuditOut, LoginIn, PasswordIn, TokenOut, UserOut

router = APIRouter(tags=["auth"])


@router.post("/auth/login", response_model=TokenOut)
def login(body: LoginIn, request: Request, session: SessionDep, settings: SettingsDep,
          limiter: LoginLimiterDep) -> TokenOut:
    """429 with Retry-After once a user name or an address has too many recent failures."""
    address = request.client.host if request.client else "unknown"
    limiter.check(body.username, address)  # before the password is even looked at
    user = authenticate(session, body.username, body.password)
    if user is None:
        locked = limiter.fail(body.username, address)
        if locked:  # an unknown name may be a password typed in the wrong box: not recorded
            known = session.scalar(select(User.id).where(User.username == body.username))
            who = body.username if known is not None else "(unknown user)"
            for key in locked:
                target = "user name" if key.startswith("user:") else f"address {address}"
                session.add(AuditEntry(username=who, action="auth.lockout", target=target[:64],
                                       outcome="locked",
                                       message=f"log-in locked for up to "
                                               f"{settings.login_window_s:g} s after repeated "
                                               f"failures from {address}"))
            session.commit()
        raise Unauthorized("wrong user name or password", field="password")
    if user.disabled_at is not None:  # only said to whoever knows the password
        raise AccountDisabled(f"user {user.username!r} is disabled: an admin can enable it")
    limiter.succeed(body.username)
    token = issue_token(session, user, settings.token_ttl_s)
    return TokenOut(access_token=token, username=user.username, role=user.role,
                    must_change_password=user.must_change_password)


@router.post("/auth/logout", status_code=204)
def logout(user: AnyUser, token: TokenDep, session: SessionDep) -> None:
    """Revoke this token (the user's other sessions stay)."""
    revoke_token(session, token)


@router.get("/auth/me", response_model=UserOut)
def me(user: AnyUser) -> UserOut:
    return UserOut(username=user.username, role=user.role,
                   must_change_password=user.must_change_password)


@router.post("/auth/password", response_model=UserOut)
def change_password(body: PasswordIn, user: AnyUser, token: TokenDep,
                    session: SessionDep) -> UserOut:
    """Also revokes every other token of the user (this one stays valid)."""
    row = session.get(User, user.id)
    if row is None or not verify_password(body.old_password, row.password_hash):
        raise InvalidField("the current password is wrong", field="old_password")
    if body.new_password == body.old_password:
        raise InvalidField("the new password must differ from the old one",
                           field="new_password")
    row.password_hash = hash_password(body.new_password)
    row.must_change_password = False
    session.add(AuditEntry(username=row.username, action="user.password", target=row.username))
    session.commit()
    revoke_other_tokens(session, row.id, keep=token)
    return UserOut(username=row.username, role=row.role, must_change_password=False)


@router.get("/audit", response_model=list[AuditOut])
def audit_log(_: ViewerUser, session: SessionDep,
              limit: int = Query(100, ge=1, le=1000)) -> list[AuditOut]:
    rows = session.scalars(select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit))
    return [AuditOut(at=r.at.isoformat(), username=r.username, action=r.action, target=r.target,
                     outcome=r.outcome, message=r.message, detail=r.detail or {}) for r in rows]
