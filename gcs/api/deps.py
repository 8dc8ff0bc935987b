"""FastAPI dependencies (``Annotated``): settings, DB session, bearer token, current user by
role, log-in limiter, hub."""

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
from gcs.login_limit import LoginLimiter
from gcs.telemetry.commands import Commander
from gcs.telemetry.hub import TelemetryHub

bearer = HTTPBearer(auto_error=False, description="token from POST /api/v1/auth/login")

# The whole public surface, (method, path): log-in, health, the page, its configuration and
# the API docs. Every other route needs a live token (tests walk app.routes against this).
PUBLIC_ROUTES = frozenset({
    ("POST", "/api/v1/auth/login"), ("GET", "/api/v1/health"), ("GET", "/api/v1/config"),
    ("GET", "/"), ("GET", "/openapi.json"), ("GET", "/docs"), ("GET", "/docs/oauth2-redirect"),
    ("GET", "/redoc")})
PUBLIC_MOUNTS = frozenset({"/static", "/vendor"})  # the files of web/
# POSTs a viewer may make: about their own session, or computing without storing anything;
# every other POST/PUT/PATCH/DELETE is for operators (or admins) only.
VIEWER_POSTS = frozenset({"/api/v1/auth/logout", "/api/v1/auth/password",
                          "/api/v1/files/parse", "/api/v1/plans"})
# every route under these (any method, reads too) is for admins: viewers and operators get 403
ADMIN_PREFIXES = ("/api/v1/users", "/api/v1/signing/keys")


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_sessions(request: Request) -> sessionmaker[Session]:
    return request.app.state.sessions


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as s:
        yield s


def get_gcs_id(request: Request) -> str:
    return request.app.state.gcs_id


SettingsDep = Annotated[Settings, Depends(get_settings)]
GcsIdDep = Annotated[str, Depends(get_gcs_id)]  # this GCS in a shared database
SessionsDep = Annotated[sessionmaker[Session], Depends(get_sessions)]
SessionDep = Annotated[Session, Depends(get_session)]


def get_token(cred: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]) -> str:
    """The caller's bearer token (the ``Authorization`` header; never a query parameter)."""
    if cred is None or not cred.credentials:
        raise Unauthorized("log in first: no bearer token")
    return cred.credentials


TokenDep = Annotated[str, Depends(get_token)]


def get_current_user(request: Request, token: TokenDep) -> User:
    with request.app.state.sessions() as s:
        user = user_for_token(s, token)
    if user is None:
        raise Unauthorized("the token is unknown, revoked or expired: log in again")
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


def get_login_limiter(request: Request) -> LoginLimiter:
    return request.app.state.login_limiter


LoginLimiterDep = Annotated[LoginLimiter, Depends(get_login_limiter)]


def get_hub(request: Request) -> TelemetryHub:
    return request.app.state.hub


def get_commander(request: Request) -> Commander:
    return request.app.state.commander


def get_executor(request: Request) -> Executor:
    return request.app.state.executor


HubDep = Annotated[TelemetryHub, Depends(get_hub)]
CommanderDep = Annotated[Commander, Depends(get_commander)]
ExecutorDep = Annotated[Executor, Depends(get_executor)]
