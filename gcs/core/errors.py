"""Typed GCS errors: each maps to one HTTP status and names the field at fault when it can."""

from __future__ import annotations


class GcsError(Exception):
    status_code = 400
    cause = "gcs_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def to_dict(self) -> dict:
        loc = ["body", *_split(self.field)] if self.field else []
        return {"cause": self.cause, "message": self.message, "field": self.field,
                "detail": [{"loc": loc, "msg": self.message, "type": self.cause}]}


def _split(field: str) -> list[str | int]:
    out: list[str | int] = []
    for part in field.replace("]", "").replace("[", ".").split("."):
        if part:
            out.append(int(part) if part.isdigit() else part)
    return out


class InvalidField(GcsError):
    """Input that parses but cannot be flown (above the fence, bad file, ...)."""

    status_code = 422
    cause = "invalid_input"


class NotFound(GcsError):
    status_code = 404
    cause = "not_found"


class Conflict(GcsError):
    status_code = 409
    cause = "conflict"


class LastAdmin(Conflict):
    """The change would leave no enabled admin (delete, disable or demote the last one)."""

    cause = "last_admin"


class Unauthorized(GcsError):
    status_code = 401
    cause = "unauthorized"


class Forbidden(GcsError):
    status_code = 403
    cause = "forbidden"


class AccountDisabled(Forbidden):
    """The right password of a user an admin has disabled."""

    cause = "account_disabled"


class VehicleUnavailable(GcsError):
    """No link to that vehicle (a state the operator can see and fix: 409, not a server fault)."""

    status_code = 409
    cause = "vehicle_unavailable"


class VehicleTimeout(GcsError):
    """The vehicle is connected but did not acknowledge in time."""

    status_code = 504
    cause = "vehicle_timeout"


class CommandRejected(GcsError):
    """The autopilot answered with a COMMAND_ACK / MISSION_ACK other than ACCEPTED."""

    status_code = 409
    cause = "command_rejected"


class PlanFailed(GcsError):
    """The planner refused the mission (infeasible, inside obstacle, ...)."""

    status_code = 422
    cause = "plan_failed"


class CompanionError(GcsError):
    """A companion did not answer, or refused what the GCS forwarded."""

    status_code = 502
    cause = "companion_error"


class DatabaseUnavailable(GcsError):
    """The database server does not answer (PostgreSQL down or unreachable): try again."""

    status_code = 503
    cause = "database_unavailable"
