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
