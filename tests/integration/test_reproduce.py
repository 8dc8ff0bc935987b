"""`ecoswarm reproduce --quick` as a real subprocess: files written, numbers sane."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("reproduce")
    proc = subprocess.run(
        [sys.executable, "-m", "ecoswarm.cli", "reproduce", "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False)
    return out, proc


def test_quick_run_writes_report_results_and_figures(quick_run):
    out, proc = quick_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("report.md", "results.json", "table6_1_power_energy.png",
                 "table6_1_missions.png", "fig7_1.png", "fig7_2_3.png"):
        path = out / name
        assert path.is_file() and path.stat().st_size > 500, name
    assert "/" in proc.stderr and "[" in proc.stderr  # the progress bar went to stderr
    report = (out / "report.md").read_text()
    assert "Table 6.1" in report and "Chapter 7" in report
    assert "Trends, ours against the thesis" in report and "Algorithm 3" in report
    assert "our own" in report  # the missions are ours, and the report says so
    assert "examples/thesis_table6_1_missions.json" in report


def test_quick_table_6_1_numbers_are_sane(quick_run):
    out, _ = quick_run
    results = json.loads((out / "results.json").read_text())
    hover = results["hover_power_w"]
    assert 185.0 < hover < 200.0
    rows = results["table_6_1"]
    assert {r["objective"] for r in rows} == {"minvel", "minacc", "minjerk", "minsnap"}
    for r in rows:
        assert r["fast"] is not None, r["note"]
        assert r["faithful"] is not None, r["note"]
        for est in (r["fast"], r["faithful"]):
            # forward flight draws less than hover (down to ~0.83 hover near 8 m/s)
            assert hover * 0.8 < est["mean_power_w"] < hover * 1.3
            # Wh = mean W × duration; a flight of tens of seconds is about 1-3 Wh, far from
            # the thesis's "195 Wh" (a 3S 3000 mAh pack holds ~33 Wh)
            assert est["energy_wh"] == pytest.approx(
                est["mean_power_w"] * est["duration_s"] / 3600.0, rel=1e-6)
            assert 0.1 < est["energy_wh"] < 33.0
        if r["objective"] != "minvel":
            assert r["fast"]["mean_power_w"] == pytest.approx(r["faithful"]["mean_power_w"],
                                                              rel=0.03)
            assert r["faithful"]["rms_error_m"] < 0.5
        assert r["thesis_w"] is not None  # only the cells the thesis fills are flown
        if r["thesis_w"] is not None:
            assert abs(r["faithful"]["mean_power_w"] - r["thesis_w"]) < 40.0
    by = {(r["objective"], r["a_max_m_s2"]): r for r in rows}
    for objective in ("minacc", "minjerk", "minsnap"):
        slow, fast = by[(objective, 0.1)], by[(objective, 2.0)]
        # Algorithm 3 at a larger a_max flies the same path faster: less energy per flight;
        # with forward-flight power the faster flight also draws less mean power (WP3's legs
        # are long enough), where the thesis's hover-only model drew more
        assert fast["faithful"]["energy_wh"] < slow["faithful"]["energy_wh"]
        assert fast["faithful"]["mean_power_w"] < slow["faithful"]["mean_power_w"]


def test_quick_chapter_7_rows_are_sane(quick_run):
    out, _ = quick_run
    rows = json.loads((out / "results.json").read_text())["chapter_7"]
    assert [r["planner"] for r in rows] == ["optacc", "irrtoptacc"]
    for r in rows:
        assert r["dt_s"] == 1.0
        if not r["status"].startswith(("optimal", "feasible")):
            assert r["note"], "a failed planner row must say why"
            continue
        (length,) = r["path_lengths_m"]
        assert 11.18 < length < 14.0  # straight line (0,0)-(5,10) is 11.18 m; box in the way
        assert r["cost"] > 0.0 and r["solve_time_s"] >= 0.0
        (fast,), (flown,) = r["fast"], r["faithful"]
        assert fast["duration_s"] == pytest.approx(7.0, abs=0.01)
        assert fast["mean_power_w"] == pytest.approx(flown["mean_power_w"], rel=0.03)
        assert flown["rms_error_m"] < 0.5


def test_a_failing_planner_becomes_a_row_not_a_crash():
    from companion.planning.reproduce_ch7 import Ch7Case, ch7_markdown, run_case

    missing = run_case(Ch7Case("7.x", "one", "no_such_scenario.json", "optacc", 1.0), False)
    assert missing.status == "failed: invalid_input" and "cannot read" in missing.note
    bad_dt = run_case(Ch7Case("7.x", "one", "thesis_fig7_1_dt1.json", "optacc", 0.3), False)
    assert bad_dt.status.startswith("failed") and bad_dt.note
    text = ch7_markdown([missing, bad_dt])
    assert text.count("| failed") == 2


def test_fast_only_without_figures(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ecoswarm.cli", "reproduce", "--quick", "--fast-only",
         "--no-figures", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["figures"] == [] and not list(tmp_path.glob("*.png"))
    assert all(r["faithful"] is None and r["fast"] for r in results["table_6_1"])
