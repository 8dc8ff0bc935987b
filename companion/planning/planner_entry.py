"""What a planner module registers: its names, what it needs of a scenario, its entry point.

Each planner module ends with ``PLANNER_ENTRIES``, a tuple of ``PlannerEntry``;
``companion.planning.registry`` collects them. The registry is imported wherever planner names
are needed (the companion at start-up, the mission schema), so a module that registers keeps
heavy solver imports inside its entry point. ``kind`` tells a caller what the result is made
of, so that it can fly it: ``polynomial`` (piecewise polynomials through every waypoint),
``discrete`` (held accelerations on the δt grid, start → goal) or ``energy`` (least-energy
samples near the operator's polyline).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from companion.planning.result import PlanResult
from companion.planning.scenario import Requirements, Scenario

PlannerKind = Literal["polynomial", "discrete", "energy"]


@dataclass(frozen=True)
class PlannerEntry:
    """One planner: ``plan(scenario)`` returns a checked ``PlanResult`` or raises a typed
    ``PlanningError``; the registry has validated the scenario against ``requires`` first."""

    name: str
    kind: PlannerKind
    requires: Requirements
    plan: Callable[[Scenario], PlanResult]
