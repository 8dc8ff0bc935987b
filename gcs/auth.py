"""Passwords (stdlib scrypt, salted) and opaque bearer tokens (only their SHA-256 is stored).

Roles: ``viewer`` may read; ``operator`` may also command and edit missions; ``admin`` may
also manage users. A user with ``must_change_password`` may only change the password.

Tokens expire ``token_ttl_s`` after log-in (absolute, no sliding renewal: see gcs/README.md,
"Security"); log-out revokes the token, a password change revokes the user's other tokens.
Every request looks its token and its user up: a disabled user's tokens (``disabled_at`` set)
are refused from the next request on, and disabling, deleting or resetting the password of a
user revokes all their tokens (gcs.users).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import hmac
import os
import secrets
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from gcs.db.models import Token, User

ROLES = ("viewer", "operator", "admin")
_N, _R, _P = 2**14, 8, 1  # scrypt cost: ~20 ms, 16 MiB


def hash_password(password: str) -> str:
    salt = os.urandom(16)
    dk = hashlib.scrypt(password.encode(), salt=salt, n=_N, r=_R, p=_P, dklen=32)
    enc = base64.b64encode
    return f"scrypt${_N}${_R}${_P}${enc(salt).decode()}${enc(dk).decode()}"


def verify_password(password: str, stored: str) -> bool:
    try:
        scheme, n, r, p, salt_b64, dk_b64 = stored.split("$")
        if scheme != "scrypt":
            return False
        dk = hashlib.scrypt(password.encode(), salt=base64.b64decode(salt_b64), n=int(n),
                            r=int(r), p=int(p), dklen=32)
    except (ValueError, TypeError):
        return False
    return hmac.compare_digest(dk, base64.b64decode(dk_b64))


@functools.cache
def _dummy_hash() -> str:
    """A hash to verify against when the user does not exist: one scrypt either way."""
    return hash_password(secrets.token_urlsafe(16))


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def issue_token(session: Session, user: User, ttl_s: float) -> str:
    token = secrets.token_urlsafe(32)
    now = datetime.now(UTC)
    session.execute(delete(Token).where(Token.expires_at < now))
    session.add(Token(token_hash=_digest(token), user_id=user.id,
                      expires_at=now + timedelta(seconds=ttl_s)))
    session.commit()
    return token


def user_for_token(session: Session, token: str) -> User | None:
    row = session.get(Token, _digest(token))
    if row is None:
        return None
    expires = row.expires_at if row.expires_at.tzinfo else row.expires_at.replace(tzinfo=UTC)
    if expires <= datetime.now(UTC):
        return None
    user = session.get(User, row.user_id)
    return user if user is not None and user.disabled_at is None else None


def revoke_token(session: Session, token: str) -> None:
    session.execute(delete(Token).where(Token.token_hash == _digest(token)))
    session.commit()


def revoke_other_tokens(session: Session, user_id: int, keep: str) -> int:
    """Revoke every token of ``user_id`` but ``keep`` (the caller's); returns how many."""
    result = session.execute(delete(Token).where(Token.user_id == user_id,
                                                 Token.token_hash != _digest(keep)))
    session.commit()
    return int(result.rowcount or 0)  # type: ignore[attr-defined]


def revoke_all_tokens(session: Session, user_id: int) -> int:
    """Delete every token of ``user_id`` (in the caller's transaction); returns how many."""
    result = session.execute(delete(Token).where(Token.user_id == user_id))
    return int(result.rowcount or 0)  # type: ignore[attr-defined]


def authenticate(session: Session, username: str, password: str) -> User | None:
    user = session.scalar(select(User).where(User.username == username))
    if user is None:
        verify_password(password, _dummy_hash())  # same cost whether or not the user exists
        return None
    return user if verify_password(password, user.password_hash) else None
