"""Campaign specs: strict validation naming the field before any task runs, expansion, seeds,
the spec hash (results directory)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ecoswarm.campaign.cli import main
from ecoswarm.campaign.spec import SpecError, derive_seed, expand, load_spec, validate_spec

BASE = {"name": "t", "kind": "plan", "repetitions": 3, "seed": 7,
        "scenario": {"mission": "line", "length_m": [5.0, 7.0]},
        "options": {"irrt_samples": 20},
        "factors": {"planner": ["irrtoptacc", "minacc"], "obstacle_density": [0.0, 0.1]}}


def test_expansion_is_the_product_times_the_seeds() -> None:
    spec = validate_spec(BASE)
    tasks = expand(spec)
    assert len(tasks) == 2 * 2 * 3
    assert len({t.key for t in tasks}) == 12
    seeds = sorted({t.seed for t in tasks})
    assert seeds == sorted(derive_seed(7, r) for r in range(3))
    # the same missions for every planner and level (common random numbers)
    by_level = {}
    for t in tasks:
        by_level.setdefault((t.planner, t.scenario["obstacle_density"]), []).append(t.seed)
    assert len({tuple(v) for v in by_level.values()}) == 1
    assert all(t.options == {"irrt_samples": 20} and t.spec_hash == spec.spec_hash
               for t in tasks)
    assert [t.key for t in expand(validate_spec(BASE))] == [t.key for t in tasks]


def test_explicit_seeds_and_hash_follows_the_spec() -> None:
    a = validate_spec({**BASE, "repetitions": None, "seeds": [3, 4]})
    assert sorted({t.seed for t in expand(a)}) == [3, 4]
    b = validate_spec({**BASE, "time_limit_s": 30})
    assert b.spec_hash != validate_spec(BASE).spec_hash
    assert validate_spec(json.loads(json.dumps(BASE))).spec_hash == validate_spec(BASE).spec_hash
    assert b.directory_name == f"t-{b.spec_hash}"


BAD = [
    ({"factors": {"planner": ["irrtoptacc", "rrt-connect"]}}, "factors.planner[1]", "unknown"),
    ({"factors": {"planner": ["minacc"], "obstacle_density": [0.1, -0.2]}},
     "factors.obstacle_density[1]", "greater than or equal to 0"),
    ({"scenario": {"mission": "line", "obstacle_density": -1},
      "factors": {"planner": ["minacc"]}}, "scenario.obstacle_density",
     "greater than"),
    ({"factors": {"planner": ["minacc"], "v_max_m_s": []}}, "factors.v_max_m_s",
     "at least one level"),
    ({"factors": {"planner": ["minacc"], "colour": [1]}}, "factors.colour", "unknown factor"),
    ({"colour": "red"}, "colour", "Extra inputs"),
    ({"scenario": {"mission": "line", "wind": 3}}, "scenario.wind", "Extra inputs"),
    ({"options": {"irrt_samples": 0}}, "options.irrt_samples", "greater than"),
    ({"kind": "simulate"}, "kind", "Input should be"),
    ({"repetitions": None}, "spec", "exactly one of repetitions and seeds"),
    ({"scenario": {"mission": "polygon"}}, "scenario.mission", "start to goal"),
    ({"factors": {"planner": ["minacc", "minacc"]}}, "factors.planner", "distinct"),
    ({"factors": {"planner": ["auto"]}}, "factors.planner[0]", "flown not planned"),
    ({"scenario": {"mission": "line", "length_m": [9, 3]}}, "scenario.length_m", "range"),
    ({"planner": "minacc"}, "factors.planner", "fixed and as a factor"),
    ({"name": "../x"}, "name", "pattern"),
]


@pytest.mark.parametrize(("change", "field", "words"), BAD, ids=[b[1] for b in BAD])
def test_bad_spec_names_the_field(change: dict, field: str, words: str) -> None:
    with pytest.raises(SpecError) as exc:
        validate_spec({**BASE, **change})
    assert exc.value.field == field
    assert words in exc.value.message


def test_cli_refuses_a_bad_spec_before_any_task(tmp_path: Path,
                                                capsys: pytest.CaptureFixture) -> None:
    for i, (change, field, _) in enumerate(BAD[:4]):
        path = tmp_path / f"bad{i}.json"
        path.write_text(json.dumps({**BASE, **change}))
        results = tmp_path / "results"
        assert main([str(path), "--results", str(results), "--in-process"]) == 2
        err = capsys.readouterr().err
        assert field in err
        assert not results.exists()  # nothing written, nothing run


def test_toml_and_json_give_the_same_spec(tmp_path: Path) -> None:
    toml = tmp_path / "s.toml"
    toml.write_text('name = "t"\nkind = "plan"\nrepetitions = 3\nseed = 7\n'
                    '[scenario]\nmission = "line"\nlength_m = [5.0, 7.0]\n'
                    '[options]\nirrt_samples = 20\n'
                    '[factors]\nplanner = ["irrtoptacc", "minacc"]\n'
                    'obstacle_density = [0.0, 0.1]\n')
    assert load_spec(toml) == validate_spec(BASE)
    broken = tmp_path / "b.toml"
    broken.write_text("name = \n")
    with pytest.raises(SpecError) as exc:
        load_spec(broken)
    assert exc.value.field == "spec" and "TOML" in exc.value.message
