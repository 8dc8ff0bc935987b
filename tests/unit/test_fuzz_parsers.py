"""Property-based fuzzing of the scenario, mission-body and mission-file parsers.

Contract checked (ecoswarm/reliability/fuzz_targets.py): a valid parsed object, or the
module's typed error with a message; never another exception, never NaN accepted. The seeds
are the real files (examples/, shared/testdata/missions/), mutated. Each @example once broke
the contract and is kept as a regression.
"""

from __future__ import annotations

import copy
import json

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ecoswarm.reliability import fuzz_targets as ft
from ecoswarm.reliability.fuzz import run_target

pytestmark = pytest.mark.unit
FUZZ = settings(max_examples=100, derandomize=True, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))


def _scenario(**changes: object) -> dict:
    doc = copy.deepcopy(ft.SCENARIOS[0])
    doc.update(changes)
    return doc


def _plan(edit) -> str:  # noqa: ANN001
    doc = copy.deepcopy(ft.PLAN_FILES[0])
    edit(doc)
    return json.dumps(doc)


def test_seed_files_are_there() -> None:
    assert len(ft.SCENARIOS) >= 5 and ft.PLAN_FILES and ft.WAYPOINT_TEXTS


@FUZZ
@given(ft.SCENARIO_DICT.strategy)
@example(_scenario(dt_s=10 ** 400))  # bug: OverflowError in math.isfinite
@example(_scenario(dt_s=1e-300, horizon_s=1e300))  # bug: round(inf) OverflowError
def test_scenario_dict(doc) -> None:
    ft.check_scenario_dict(doc)


@FUZZ
@given(ft.SCENARIO_TEXT.strategy)
@example("[" * 50_000)  # bug: RecursionError out of load_scenario
@example('{"planner": "\udcff"}')  # bug: UnicodeDecodeError out of load_scenario
def test_scenario_file(text) -> None:
    ft.check_scenario_text(text)


@FUZZ
@given(ft.COMPANION_BODY.strategy)
def test_companion_mission_body(doc) -> None:
    ft.check_companion_body(doc)


@FUZZ
@given(ft.GCS_BODY.strategy)
@example({**ft.GCS_BODIES[0], "name": "a\x00b"})  # bug: KML export not well-formed XML
def test_gcs_mission_body_and_kml(doc) -> None:
    ft.check_gcs_body(doc)


def _set_command(doc: dict) -> None:
    doc["mission"]["items"][0]["command"] = float("inf")


def _set_home_alt(doc: dict) -> None:
    doc["mission"]["plannedHomePosition"][2] = float("nan")


@FUZZ
@given(ft.PLAN.strategy)
@example((_plan(_set_command), False))  # bug: OverflowError from int(inf)
@example((_plan(lambda d: d.update(geoFence={"polygons": -1e308})), False))  # bug: TypeError
@example((_plan(lambda d: d.update(rallyPoints=[1])), False))  # bug: AttributeError
@example((_plan(_set_home_alt), True))  # bug: NaN home altitude accepted
@example(("[" * 50_000, False))  # bug: RecursionError
def test_plan_file(case) -> None:
    ft.check_plan_text(case)


@FUZZ
@given(ft.WAYPOINTS.strategy)
def test_waypoints_file(case) -> None:
    ft.check_waypoints_text(case)


def test_the_bench_runner_counts_and_groups_failures() -> None:
    """run_target keeps going after a failure and groups by kind (so it can report > 0)."""
    def check(data: bytes) -> None:
        if len(data) % 2:
            raise ValueError("odd")
        if len(data) == 4:
            raise ft.FuzzFailure("four", "four bytes")

    target = ft.Target("demo", "demo", st.binary(max_size=8), check)
    result = run_target(target, max_examples=200, budget_s=600)
    assert result.inputs >= 50 and 0 < result.failures < result.inputs
    assert "four" in result.kinds and any(k.startswith("ValueError") for k in result.kinds)
