"""`ecoswarm plan`: results and figures written, typed errors on stderr with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.planning.cli import main

pytestmark = pytest.mark.unit
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_plan_writes_result_and_plot(tmp_path):
    out, fig = tmp_path / "r.json", tmp_path / "f.png"
    rc = main([str(EXAMPLES / "thesis_fig7_1_dt1.json"), "--planner", "irrtoptacc",
               "--out", str(out), "--plot", str(fig)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["planner"] == "irrtoptacc" and d["status"].startswith("optimal")
    assert {"t_s", "position", "velocity", "acceleration"} <= set(d["vehicles"][0]["samples"][0])
    assert fig.stat().st_size > 10_000


@pytest.mark.parametrize("content, cause", [
    ("{not json", "invalid_input"),
    ('{"planner": "optacc"}', "invalid_input"),
    (json.dumps({"planner": "optacc", "dt_s": 1, "horizon_s": 2,
                 "limits": {"v_max_m_s": 2, "a_max_m_s2": 2}, "safety_distance_m": 0,
                 "vehicles": [{"id": "a", "start": [0, 0], "goal": [50, 0]}]}), "infeasible"),
])
def test_bad_input_exits_2_with_typed_error(tmp_path, capsys, content, cause):
    p = tmp_path / "s.json"
    p.write_text(content)
    assert main([str(p)]) == 2
    err = capsys.readouterr().err
    assert cause in err and "Traceback" not in err
    assert json.loads(err.strip().splitlines()[-1])["error"]["cause"] == cause


def test_missing_file_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "none.json")]) == 2
    assert "invalid_input" in capsys.readouterr().err


def test_enclosed_goal_is_unreachable_for_irrtopt(tmp_path, capsys):
    ring = [{"kind": "box", "min": [3.0, 3.0], "max": [7.0, 3.5]},
            {"kind": "box", "min": [3.0, 6.5], "max": [7.0, 7.0]},
            {"kind": "box", "min": [3.0, 3.0], "max": [3.5, 7.0]},
            {"kind": "box", "min": [6.5, 3.0], "max": [7.0, 7.0]}]
    sc = {"planner": "irrtoptacc", "dt_s": 1, "horizon_s": 10,
          "limits": {"v_max_m_s": 2, "a_max_m_s2": 2}, "safety_distance_m": 0.2,
          "obstacles": ring, "options": {"irrt_max_time_s": 0.3},
          "vehicles": [{"id": "a", "start": [0, 0], "goal": [5, 5]}]}
    p = tmp_path / "s.json"
    p.write_text(json.dumps(sc))
    assert main([str(p)]) == 2
    assert "unreachable" in capsys.readouterr().err
