"""Campaign rows and results: run_task gives exactly the result columns and never raises, plan
tasks repeat exactly in one process, Parquet batches de-duplicate by key, the report writes
its tables and figures."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest

from ecoswarm.campaign.execute import run_campaign
from ecoswarm.campaign.report import main as report_main
from ecoswarm.campaign.results import (
    ResultsError,
    done_keys,
    open_directory,
    read_rows,
    write_batch,
)
from ecoswarm.campaign.runners import run_task
from ecoswarm.campaign.spec import expand, validate_spec
from ecoswarm.campaign.task import RESULT_COLUMNS, WALL_COLUMNS, empty_row

SPEC = {"name": "unit", "kind": "plan", "repetitions": 2, "seed": 2, "time_limit_s": 30,
        "scenario": {"mission": "line", "length_m": [5.0, 6.0], "obstacle_density": 0.05,
                     "obstacle_size_m": [0.3, 0.5], "obstacle_kind": "circle"},
        "options": {"irrt_samples": 20},
        "factors": {"planner": ["irrtoptacc", "minvel"]}}


def _same(a: dict, b: dict) -> bool:
    return {k: v for k, v in a.items() if k not in WALL_COLUMNS} == \
        {k: v for k, v in b.items() if k not in WALL_COLUMNS}


def test_plan_rows_repeat_exactly_and_have_the_columns() -> None:
    tasks = expand(validate_spec(SPEC))
    irrt = next(t for t in tasks if t.planner == "irrtoptacc" and t.repetition == 0)
    first = run_task(irrt)
    assert list(first) == list(RESULT_COLUMNS)
    assert first["status"] == "ok", first["failure"]
    assert first["n_obstacles"] > 0 and first["cost"] > 0 and first["planned_energy_wh"] > 0
    for other in tasks:  # whatever ran before in this process (OMPL's RNG included)
        run_task(other)
    assert _same(run_task(irrt), first)


def test_a_failure_is_a_row() -> None:
    task = expand(validate_spec(SPEC))[0]
    bad = dataclasses.replace(task, scenario={**task.scenario, "length_m": [3.0, 1.0]})
    row = run_task(bad)
    assert list(row) == list(RESULT_COLUMNS)
    assert row["status"] == "failed" and "length_m" in row["failure"]
    odd = run_task(dataclasses.replace(task, kind="swim"))
    assert odd["status"] == "failed" and "swim" in odd["failure"]


def test_batches_union_and_deduplicate(tmp_path: Path) -> None:
    d = open_directory(tmp_path / "c", {"name": "x"})
    (d / "rows-1.parquet.abc.tmp").write_bytes(b"cut short")
    d = open_directory(tmp_path / "c", {"name": "x"})
    assert not list(d.glob("*.tmp"))  # a cut-short write is cleared
    with pytest.raises(ResultsError):
        open_directory(tmp_path / "c", {"name": "y"})
    tasks = expand(validate_spec(SPEC))
    rows = [empty_row(t) for t in tasks]
    write_batch(d, rows[:3])
    dup = {**rows[1], "status": "failed"}
    write_batch(d, [dup, rows[3]])
    got = read_rows(d)
    assert [r["key"] for r in got] == [r["key"] for r in rows[:4]]
    assert got[1]["status"] == "ok"  # the first written wins
    assert done_keys(d) == {t.key for t in tasks[:4]}


def test_in_process_run_resumes_and_reports(tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    spec = validate_spec(SPEC)
    run = run_campaign(spec, tmp_path, workers=0, progress=None)
    assert (run.total, run.ran, run.skipped) == (4, 4, 0)
    again = run_campaign(spec, tmp_path, workers=0, progress=None)
    assert (again.ran, again.skipped) == (0, 4)
    assert report_main([str(run.directory)]) == 0
    out = capsys.readouterr().out
    assert "## by planner" in out and "| irrtoptacc | 2 |" in out
    for name in ("summary.md", "summary.csv", "planner.png", "planner.svg"):
        assert (run.directory / name).stat().st_size > 100
    with (run.directory / "summary.csv").open() as f:
        lines = list(csv.DictReader(f))
    rate = {x["level"]: float(x["success_rate"]) for x in lines if x["group"] == "planner"}
    rows = read_rows(run.directory)
    for planner, value in rate.items():
        mine = [r for r in rows if r["planner"] == planner]
        assert value == sum(r["status"] == "ok" for r in mine) / len(mine)
    assert report_main([str(tmp_path)]) == 2  # not a results directory


def test_progress_line_has_counts_rate_and_eta() -> None:
    import io

    from ecoswarm.campaign.execute import Progress

    buf = io.StringIO()
    bar = Progress(4, buf, every_s=0.0)
    bar.step()
    bar.step(3)
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("[") and "1/4" in lines[0] and "tasks/min" in lines[0]
    assert "ETA" in lines[0] and lines[-1].endswith("ETA 0 s") and "4/4" in lines[-1]
