"""The example studies' own tables (ecoswarm.campaign.studies) from result rows written to
Parquet and read back: AUTO pairing on the same mission, the cost over the best known per
scene, the recommended IRRT* budget."""

from __future__ import annotations

import json

import pytest

from ecoswarm.campaign.results import write_batch
from ecoswarm.campaign.studies import energy_table, irrt_table, main, read_rows
from ecoswarm.campaign.task import RESULT_COLUMNS

pytestmark = pytest.mark.unit


def _row(key: str, planner: str, seed: int, scenario: dict, options: dict | None = None,
         status: str = "ok", **figures: object) -> dict:
    row = dict.fromkeys(RESULT_COLUMNS)
    row.update(key=key, spec_hash="s", kind="fly", planner=planner, seed=seed, repetition=0,
               scenario=json.dumps(scenario), options=json.dumps(options or {}),
               status=status, failure="" if status == "ok" else "planning: no path",
               worker="local", n_vehicles=1, n_obstacles=0, **figures)
    return row


def _write(tmp_path, rows: list[dict]) -> None:
    write_batch(tmp_path, rows)


def test_energy_ratio_pairs_each_flight_with_auto_on_the_same_mission(tmp_path) -> None:
    calm, windy = {"wind_speed_m_s": 0.0, "mission": "walk"}, {"wind_speed_m_s": 5.0,
                                                              "mission": "walk"}
    rows = [_row("a1", "auto", 1, calm, flown_energy_wh=4.0),
            _row("a2", "auto", 2, calm, flown_energy_wh=2.0),
            _row("a3", "auto", 1, windy, flown_energy_wh=5.0),
            _row("m1", "minenergy", 1, calm, flown_energy_wh=3.0, planned_energy_wh=3.0),
            _row("m2", "minenergy", 2, calm, flown_energy_wh=1.0, planned_energy_wh=1.1),
            _row("m3", "minenergy", 1, windy, flown_energy_wh=4.0, planned_energy_wh=4.0),
            _row("m4", "minenergy", 2, windy, status="failed")]
    _write(tmp_path, rows + rows[:2])  # a task twice (a re-run) counts once
    lines, ratios = energy_table(read_rows(tmp_path))
    assert sorted(ratios[("minenergy", 0.0)]) == [0.5, 0.75]
    assert ratios[("minenergy", 5.0)] == [0.8]
    windy_line = next(ln for ln in lines if ln["planner"] == "minenergy" and ln["wind_m_s"] == 5)
    assert windy_line["tasks"] == 2 and windy_line["failed"] == 1
    assert windy_line["failures"] == ["planning: no path"]
    assert main(["energy", str(tmp_path)]) == 0
    assert (tmp_path / "energy_ratio.png").stat().st_size > 0
    md = (tmp_path / "energy.md").read_text()
    assert "| 0 | minenergy | 2 | 0 | 0.625 [0.562, 0.688] |" in md


def test_irrt_cost_over_the_best_known_and_the_recommended_budget() -> None:
    rows = []
    for dens in (0.0, 0.2):
        for seed in (1, 2):
            sc = {"obstacle_density": dens, "mission": "line"}
            for budget, cost in ((25, 1.2), (100, 1.01), (400, 1.0)):
                status = "failed" if (dens, seed, budget) == (0.2, 2, 25) else "ok"
                rows.append(_row(f"{dens}{seed}{budget}", "irrtoptacc", seed, sc,
                                 {"irrt_samples": budget}, status, cost=cost * seed,
                                 solve_time_s=0.1))
    lines, pick = irrt_table(rows)
    by = {(ln["density"], ln["budget"]): ln for ln in lines}
    assert by[(0.2, 25)]["success"] == 0.5 and by[(0.0, 25)]["success"] == 1.0
    assert by[(0.0, 25)]["ratio"].median == pytest.approx(1.2)
    assert by[(0.0, 400)]["ratio"].median == pytest.approx(1.0)
    assert pick == 100  # 25 fails (success and cost), 100 is within 2 % of the best known


def test_no_results_is_an_error_naming_the_directory(tmp_path, capsys) -> None:
    assert main(["irrt", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err
