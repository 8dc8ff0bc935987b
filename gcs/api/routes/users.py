"""Users (admin only): list, create, change role, disable/enable, reset password, delete.

Every change is audit-logged (``user.create``, ``user.role``, ``user.disable``,
``user.enable``, ``user.password_reset``, ``user.delete``; never a password). The last enabled
admin cannot be demoted, disabled or deleted (409 ``last_admin``). Disabling, deleting and a
password reset revoke the user's tokens: their next request is 401 and their open WebSockets
are closed (4401) at once.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request
from sqlalchemy import select

from gcs import users
from gcs.api.deps import AdminUser, SessionDep
from gcs.db.models import User
from gcs.schemas.auth import PasswordResetIn, UserIn, UserOut, UserPatchIn

router = APIRouter(prefix="/users", tags=["users"])
Username = Annotated[str, Path(min_length=1, max_length=64)]


def _out(u: User) -> UserOut:
    return UserOut(username=u.username, role=u.role, must_change_password=u.must_change_password,
                   disabled=u.disabled_at is not None)


def _close_sockets(request: Request, user: User) -> None:
    request.app.state.open_sockets.revoke(user.id)


@router.get("", response_model=list[UserOut])
def list_users(_: AdminUser, session: SessionDep) -> list[UserOut]:
    return [_out(u) for u in session.scalars(select(User).order_by(User.username))]


@router.post("", response_model=UserOut, status_code=201)
def create_user(body: UserIn, admin: AdminUser, session: SessionDep) -> UserOut:
    return _out(users.create_user(session, admin.username, body.username, body.password,
                                  body.role))


@router.patch("/{username}", response_model=UserOut)
def change_user(username: Username, body: UserPatchIn, admin: AdminUser, session: SessionDep,
                request: Request) -> UserOut:
    """``{"role": "operator"}``, ``{"disabled": true}`` (or both); 404 for an unknown user."""
    user = users.update_user(session, admin.username, username, body.role, body.disabled)
    if body.disabled:
        _close_sockets(request, user)
    return _out(user)


@router.post("/{username}/password", response_model=UserOut)
def reset_password(username: Username, body: PasswordResetIn, admin: AdminUser,
                   session: SessionDep, request: Request) -> UserOut:
    """Set the user's password (they must change it at their next log-in unless
    ``must_change_password`` is false); their old tokens stop working."""
    user = users.reset_password(session, admin.username, username, body.new_password,
                                body.must_change_password)
    _close_sockets(request, user)
    return _out(user)


@router.delete("/{username}", status_code=204)
def delete_user(username: Username, admin: AdminUser, session: SessionDep,
                request: Request) -> None:
    _close_sockets(request, users.delete_user(session, admin.username, username))
