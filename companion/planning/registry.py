"""The planner registry: every planner by name, and the scenario entry points that use it.

The planner modules register themselves (each ends with ``PLANNER_ENTRIES``, see
``planner_entry``); adding a planner is a module with its entries and one line in
``_MODULES``. This is the face of the planning library: ``load_scenario`` /
``scenario_from_dict`` validate against the named planner's requirements, ``plan_scenario``
dispatches to its entry point.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from companion.planning import discrete, polyplan
from companion.planning import scenario as schema
from companion.planning.errors import InvalidInput
from companion.planning.minenergy import scenario_plan
from companion.planning.planner_entry import PlannerEntry, PlannerKind
from companion.planning.result import PlanResult
from companion.planning.scenario import Requirements, Scenario

_MODULES = (polyplan, discrete, scenario_plan)


def _collect(modules: tuple) -> dict[str, PlannerEntry]:
    entries: dict[str, PlannerEntry] = {}
    for module in modules:
        for entry in module.PLANNER_ENTRIES:
            if entry.name in entries:
                raise ValueError(f"planner {entry.name!r} registered twice ({module.__name__})")
            entries[entry.name] = entry
    return entries


REGISTRY: dict[str, PlannerEntry] = _collect(_MODULES)
PLANNERS: tuple[str, ...] = tuple(REGISTRY)
REQUIREMENTS: dict[str, Requirements] = {name: e.requires for name, e in REGISTRY.items()}


def planner(name: str) -> PlannerEntry:
    """The entry of planner ``name``; InvalidInput (field "planner") for an unknown name."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):  # TypeError: not a name at all (a list, say)
        raise InvalidInput(f"unknown planner {name!r}; one of {PLANNERS}",
                           field="planner") from None


def planners_of_kind(kind: PlannerKind) -> tuple[str, ...]:
    """The names of the planners whose results are of ``kind``, in registry order."""
    return tuple(name for name, e in REGISTRY.items() if e.kind == kind)


def scenario_from_dict(d: Any) -> Scenario:
    """A parsed JSON scenario, validated against its planner's requirements."""
    return schema.scenario_from_dict(d, REQUIREMENTS)


def load_scenario(path: str | Path) -> Scenario:
    """A scenario JSON file, validated against its planner's requirements."""
    return schema.load_scenario(path, REQUIREMENTS)


def with_planner(sc: Scenario, name: str) -> Scenario:
    """``sc`` to be planned by ``name`` (validated when it is planned)."""
    return replace(sc, planner=planner(name).name)


def plan_scenario(sc: Scenario) -> PlanResult:
    """Validate ``sc`` for its planner and plan it; a checked ``PlanResult``."""
    entry = planner(sc.planner)
    schema.validate(sc, entry.requires)
    return entry.plan(sc)
