"""Log-in and user schemas."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Role = Literal["viewer", "operator", "admin"]


class LoginIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=256)


class TokenOut(BaseModel):
    access_token: str
    token_type: str = "bearer"
    username: str
    role: str
    must_change_password: bool


class PasswordIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    old_password: str = Field(min_length=1, max_length=256)
    new_password: str = Field(min_length=8, max_length=256)


class UserIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    password: str = Field(min_length=8, max_length=256)
    role: Role = "viewer"


class UserPatchIn(BaseModel):
    """An admin's change to a user: a new role, disabled or enabled (at least one)."""

    model_config = ConfigDict(extra="forbid")
    role: Role | None = None
    disabled: bool | None = None

    @model_validator(mode="after")
    def _something(self) -> UserPatchIn:
        if self.role is None and self.disabled is None:
            raise ValueError("nothing to change: give role and/or disabled")
        return self


class PasswordResetIn(BaseModel):
    """An admin sets a user's password; by default the user must change it at next log-in."""

    model_config = ConfigDict(extra="forbid")
    new_password: str = Field(min_length=8, max_length=256)
    must_change_password: bool = True


class UserOut(BaseModel):
    username: str
    role: str
    must_change_password: bool
    disabled: bool = False


class AuditOut(BaseModel):
    at: str
    username: str
    action: str
    target: str
    outcome: str
    message: str
    detail: dict
