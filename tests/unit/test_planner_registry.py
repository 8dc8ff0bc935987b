"""The planner registry: every planner registered once, in a stable order, with what it
requires of a scenario; the companion's and the mission schema's planner lists come from it."""

from __future__ import annotations

import typing
from types import SimpleNamespace

import pytest

from companion.planning import registry
from companion.planning.errors import InvalidInput
from companion.planning.planner_entry import PlannerEntry
from companion.planning.scenario import Requirements

pytestmark = pytest.mark.unit


def test_every_planner_once_in_a_stable_order() -> None:
    assert registry.PLANNERS == ("minvel", "minacc", "minjerk", "minsnap", "optacc", "optdacc",
                                 "optddacc", "irrtoptacc", "irrtoptdacc", "irrtoptddacc",
                                 "minenergy")
    assert registry.planners_of_kind("discrete") == registry.PLANNERS[4:10]
    for name in registry.planners_of_kind("discrete"):
        needs = registry.planner(name).requires
        assert needs.start_to_goal_only and needs.max_steps == 2000 and needs.reachable_in_horizon
    for name in registry.planners_of_kind("polynomial") + registry.planners_of_kind("energy"):
        assert registry.planner(name).requires == Requirements()


def test_the_companion_and_the_mission_schema_list_the_registry() -> None:
    from companion.mission.schema import Planner
    from companion.planner import PLANNERS

    assert PLANNERS[0] == "minenergy" and set(PLANNERS) == set(registry.PLANNERS)
    assert typing.get_args(Planner) == PLANNERS


def test_unknown_and_twice_registered_planners_are_refused() -> None:
    with pytest.raises(InvalidInput, match="unknown planner 'warp'") as caught:
        registry.planner("warp")
    assert caught.value.field == "planner"
    entry = PlannerEntry("twin", "polynomial", Requirements(), lambda sc: None)  # type: ignore
    module = SimpleNamespace(__name__="fake", PLANNER_ENTRIES=(entry, entry))
    with pytest.raises(ValueError, match="'twin' registered twice"):
        registry._collect((module,))
