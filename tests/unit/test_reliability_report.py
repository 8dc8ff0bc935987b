"""The reliability report: sections rendered in order, a broken section reported, not fatal."""

from __future__ import annotations

import sys
import types

from ecoswarm.reliability import Section, report


def test_render_lists_every_section_and_verdict() -> None:
    text = report.render([Section("Signing", "| a | b |\n", True),
                          Section("Soak", "RSS grew 80 %\n", False)], quick=True)
    assert text.startswith("# ecoswarm reliability report")
    assert "| Signing | met |" in text and "| Soak | **NOT met** |" in text
    assert text.index("## Signing") < text.index("## Soak")
    assert "quick run" in text


def test_broken_section_is_reported_and_others_still_run(tmp_path, monkeypatch) -> None:
    broken = types.ModuleType("ecoswarm.reliability.signing")

    def run(quick: bool) -> Section:
        raise RuntimeError("no SITL here")

    broken.run = run  # type: ignore[attr-defined]
    fine = types.ModuleType("ecoswarm.reliability.soak")
    fine.run = lambda quick: Section("Soak", f"quick={quick}\n", True)  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ecoswarm.reliability.signing", broken)
    monkeypatch.setitem(sys.modules, "ecoswarm.reliability.soak", fine)
    out = tmp_path / "r.md"
    code = report.main(["--quick", "--only", "signing", "soak", "--out", str(out)])
    text = out.read_text()
    assert code == 1  # a section that broke is a goal not met
    assert "RuntimeError: no SITL here" in text
    assert "quick=True" in text and "| Soak | met |" in text


def test_links_section_has_the_mixed_fault_rows_and_their_goal() -> None:
    """The bad-links section renders the mixed profile's GCS row and flight with their figures;
    a mixed flight that failed, or an uncommanded change under mixed faults, misses the goal."""
    from ecoswarm.reliability.links import MIXED, FlightRun, PathRun, Trial, loss_profile, render
    from ecoswarm.reliability.vehicle_audit import Audit

    clean = Audit(6, 6, 0, (), 0, 500, 0.0)
    ok = [Trial(True, 1.2), Trial(True, 1.8)]
    paths = [PathRun("gcs-sitl", loss_profile(0.10), {"upload": ok, "mode": ok}, clean, {}),
             PathRun("gcs-sitl", MIXED, {"upload": ok, "mode": ok}, clean, {})]

    def flight(state: str, audit: Audit = clean) -> FlightRun:
        return FlightRun(MIXED, state, "" if state == "done" else "link lost", 0.21, 0.6,
                         900, 95, audit, 40.0)

    s = render(paths, [flight("done")])
    assert s.goals_met, s.markdown
    assert f"| gcs-sitl | {MIXED.name} | upload | 100 % (2/2) | 1.50 |" in s.markdown
    assert f"| {MIXED.name} | done  | 0.210 | 0.600 | 900 | 95 | 40 |" in s.markdown
    assert s.figures["gcs-sitl_upload_success_pct_mixed"] == 100.0
    assert s.figures["gcs-sitl_upload_success_pct_10"] == 100.0
    assert s.figures["flights_done_pct_mixed"] == 100.0 and s.figures["uncommanded_mixed"] == 0
    assert not render(paths, [flight("failed")]).goals_met
    moved = Audit(7, 6, 0, ("LOITER at 12.0 s",), 0, 500, 0.0)
    bad = render(paths, [flight("done", moved)])
    assert not bad.goals_met and bad.figures["uncommanded_mixed"] == 1
