"""Typed planning errors: each names its cause, so callers can show it to the operator.

Every planner raises one of these instead of returning a trajectory it cannot stand behind.
"""

from __future__ import annotations


class PlanningError(Exception):
    """Base of all planning errors. ``cause`` is a short machine-readable tag."""

    cause: str = "planning_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field  # the scenario field at fault, e.g. "vehicles[0].waypoints[3]"

    def to_dict(self) -> dict[str, str | None]:
        return {"cause": self.cause, "message": self.message, "field": self.field}


class InvalidInput(PlanningError):
    """Malformed input: NaN, duplicate consecutive waypoints, wrong dimensions, bad limits."""

    cause = "invalid_input"


class InsideObstacle(PlanningError):
    """A start, goal or waypoint lies inside an obstacle inflated by the safety distance."""

    cause = "inside_obstacle"


class Infeasible(PlanningError):
    """The problem has no solution: horizon too short for the limits, or the solver says so."""

    cause = "infeasible"


class Unreachable(PlanningError):
    """No collision-free path to the goal was found within the time limit."""

    cause = "unreachable"


class SolverTimeout(PlanningError):
    """The solver hit its time limit without a usable solution."""

    cause = "solver_timeout"


class SolverFailure(PlanningError):
    """The solver stopped for a numerical or internal reason."""

    cause = "solver_failure"


class ConstraintViolation(PlanningError):
    """The final check found a limit, obstacle or separation violated: never returned silently."""

    cause = "constraint_violation"
