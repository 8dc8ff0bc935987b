"""One small farm (8 sensors, 2 vehicles) planned by companion.planning.collection and flown,
with its nearest-neighbour baseline, in the in-process SITL in lockstep (firmware_sitl
vehicles at 8 ms, data collected along the true trajectory, energy from the SITL battery):
every sensor's data in, every vehicle landed at home with at least its reserve, the vehicles
kept apart by at least the separation, and less energy than the baseline. No timing."""

from __future__ import annotations

import pytest

from companion.collection import mission_plan
from companion.planning.collection.baseline import plan_baseline
from companion.planning.collection.fly import fly_plan
from companion.planning.collection.plan import plan_collection
from companion.planning.collection.random_farms import random_problem

pytestmark = pytest.mark.integration


def test_small_farm_flown_in_the_sitl_collects_everything_on_less_energy() -> None:
    draw, problem = random_problem(7, sensors=(8, 8), area_km2=(0.25, 0.25), vehicles=(2, 2))
    plan = plan_collection(problem)
    assert sorted(v.sensor for vp in plan.vehicles for v in vp.visits) == sorted(
        s.name for s in problem.sensors)
    flown = fly_plan(plan)
    base = fly_plan(plan_baseline(problem))
    assert flown.all_collected, [(s.name, kb, s.data_kb) for s, kb in
                                 zip(problem.sensors, flown.collected_kb, strict=True)]
    assert base.all_collected
    for v in flown.vehicles:
        assert v.reserve_left_wh >= v.reserve_wh, v
        assert v.landed_from_home_m < 3.0, v
    assert flown.all_home_with_reserve
    if len(flown.vehicles) > 1:
        assert flown.min_separation_m >= problem.separation_m - 0.5, flown.min_separation_m
    assert flown.energy_wh < base.energy_wh, (flown.energy_wh, base.energy_wh)
    # the planned energy is what the battery measured, within 10 %
    assert abs(plan.energy_wh - flown.energy_wh) < 0.10 * flown.energy_wh
    # and the plan is a MissionPlan the companion flies
    mp = mission_plan(plan)
    assert {v.sysid for v in mp.vehicles} == {v.sysid for v in plan.vehicles}
    assert mp.duration_s == pytest.approx(max(v.timeline.duration_s for v in plan.vehicles))


def test_bench_collection_quick_one_farm(tmp_path, capsys) -> None:
    import json
    import math

    from companion.planning.collection.bench import main

    out = tmp_path / "collection.json"
    assert main(["--quick", "--farms", "1", "--seed", "3", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "median energy ratio" in printed
    report = json.loads(out.read_text())
    (row,) = report["rows"]
    assert row["plan_collected"] and row["base_collected"]
    for key in ("plan_energy_wh", "base_energy_wh", "plan_makespan_s", "base_makespan_s",
                "solve_s", "energy_ratio", "makespan_ratio"):
        assert math.isfinite(row[key]) and row[key] > 0, (key, row[key])
    assert row["min_reserve_left_wh"] >= row["reserve_wh"]
