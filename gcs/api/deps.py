"""FastAPI dependencies (``Annotated``): settings, DB session, current user by role, hub."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session, sessionmaker

from gcs.auth import user_for_token
from gcs.core.config import Settings
from gcs.core.errors import Forbidden, Unauthorized
from gcs.db.models import User
from gcs.execution import Executor
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

bearer = HTTPBearer(auto_error=False, description="token from POST /api/v1/auth/login")


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_sessions(request: Request) -> sessionmaker[Session]:
    return request.app.state.sessions


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as s:
        yield s


SettingsDep = Annotated[Settings, Depends(get_settings)]
SessionsDep = Annotated[sessionmaker[Session], Depends(get_sessions)]
SessionDep = Annotated[Session, Depends(get_session)]


def get_current_user(request: Request, cred: Annotated[HTTPAuthorizationCredentials | None,
                                                       Depends(bearer)]) -> User:
    if cred is None or not cred.credentials:
        raise Unauthorized("log in first: no bearer token")
    with request.app.state.sessions() as s:
        user = user_for_token(s, cred.credentials)
    if user is None:
        raise Unauthorized("the token is unknown or has expired: log in again")
    return user


def _active_user(user: Annotated[User, Depends(get_current_user)]) -> User:
    if user.must_change_password:
        raise Forbidden("change the first-run password before anything else "
                        "(POST /api/v1/auth/password)")
    return user


def _operator(user: Annotated[User, Depends(_active_user)]) -> User:
    if user.role not in ("operator", "admin"):
        raise Forbidden(f"user {user.username!r} is a viewer: viewers cannot command or edit")
    return user


def _admin(user: Annotated[User, Depends(_active_user)]) -> User:
    if user.role != "admin":
        raise Forbidden("only an admin can manage users")
    return user


AnyUser = Annotated[User, Depends(get_current_user)]  # even one who must change the password
ViewerUser = Annotated[User, Depends(_active_user)]
OperatorUser = Annotated[User, Depends(_operator)]
AdminUser = Annotated[User, Depends(_admin)]


def get_hub(request: Request) -> TelemetryHub:
    return request.app.state.hub


def get_commander(request: Request) -> Commander:
    return request.app.state.commander


def get_executor(request: Request) -> Executor:
    return request.app.state.executor


HubDep = Annotated[TelemetryHub, Depends(get_hub)]
CommanderDep = Annotated[Commander, Depends(get_commander)]
ExecutorDep = Annotated[Executor, Depends(get_executor)]
