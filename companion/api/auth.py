"""The API's bearer token: every route but ``GET /api/v1/health`` (and the OpenAPI page)
needs ``Authorization: Bearer <token>``.

Where the token comes from, first match wins: ``api_token`` (``ECOSWARM_COMPANION_API_TOKEN``);
the first line of ``api_token_file`` (must exist, non-empty); ``<state_dir>/api_token``, created
with mode 0600 on first start and reused after; with no state dir, a fresh random one per run.
The GCS is given the same token (``ECOSWARM_GCS_COMPANION_TOKEN`` or its token file option).
"""

from __future__ import annotations

import hmac
import os
import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from companion.settings import CompanionSettings

TOKEN_FILE = "api_token"
# the whole public surface, (method, path); every other route needs the token
PUBLIC_ROUTES = frozenset({("GET", "/api/v1/health"), ("GET", "/openapi.json"),
                           ("GET", "/docs"), ("GET", "/docs/oauth2-redirect"),
                           ("GET", "/redoc")})
bearer = HTTPBearer(auto_error=False, description="the companion's API token")


class ApiTokenError(ValueError):
    """The configured token file is missing, unreadable or empty (names the file)."""


def _read(path: os.PathLike[str] | str) -> str:
    try:
        with open(path, encoding="utf-8") as f:
            token = f.readline().strip()
    except OSError as exc:
        raise ApiTokenError(f"API token file {path}: {exc.strerror}") from exc
    if not token:
        raise ApiTokenError(f"API token file {path} is empty")
    return token


def resolve_api_token(settings: CompanionSettings) -> str:
    if settings.api_token:
        return settings.api_token
    if settings.api_token_file is not None:
        return _read(settings.api_token_file)
    if settings.state_dir is None:
        return secrets.token_urlsafe(32)
    path = settings.state_dir / TOKEN_FILE
    if path.exists():
        return _read(path)
    settings.state_dir.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    try:  # O_EXCL: never overwrite a token another process just wrote
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return _read(path)
    except OSError as exc:
        raise ApiTokenError(f"API token file {path}: {exc.strerror}") from exc
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(token + "\n")
    return token


def require_token(request: Request, cred: Annotated[HTTPAuthorizationCredentials | None,
                                                    Depends(bearer)]) -> None:
    """401 unless the bearer token matches (constant-time compare)."""
    expected: str = request.app.state.api_token
    given = cred.credentials if cred is not None else ""
    if not given or not hmac.compare_digest(given.encode(), expected.encode()):
        raise HTTPException(401, "missing or wrong API token (Authorization: Bearer ...)",
                            headers={"WWW-Authenticate": "Bearer"})


TokenRequired = Depends(require_token)
