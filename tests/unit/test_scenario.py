"""Scenario schema: examples load, bad input gets the right typed error, results follow schema."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from companion.planning.errors import Infeasible, InsideObstacle, InvalidInput
from companion.planning.registry import load_scenario, plan_scenario, scenario_from_dict

pytestmark = pytest.mark.unit
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

BASE = {"planner": "optacc", "dt_s": 1.0, "horizon_s": 7.0,
        "limits": {"v_max_m_s": 2.0, "a_max_m_s2": 2.0}, "safety_distance_m": 0.25,
        "obstacles": [{"kind": "box", "min": [2.0, 5.0], "max": [3.0, 6.0]}],
        "vehicles": [{"id": "uav1", "start": [0.0, 0.0], "goal": [5.0, 10.0]}]}


def _with(path: str, value):
    d = copy.deepcopy(BASE)
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is KeyError:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return d


def _scenario_files():
    """Example files in the scenario schema (other example files have their own schema)."""
    return sorted(p.name for p in EXAMPLES.glob("*.json")
                  if json.loads(p.read_text()).get("schema") == "ecoswarm.scenario/1")


@pytest.mark.parametrize("name", _scenario_files())
def test_examples_load(name):
    sc = load_scenario(EXAMPLES / name)
    assert sc.vehicles and sc.dt_s > 0


@pytest.mark.parametrize("path, value, field", [
    ("planner", "fastest", "planner"),
    ("dt_s", KeyError, "dt_s"),
    ("dt_s", float("nan"), "dt_s"),
    ("dt_s", 0.3, "dt_s"),  # does not divide 7 s
    ("limits.v_max_m_s", -1.0, "limits.v_max_m_s"),
    ("limits.a_max_m_s2", "2", "limits.a_max_m_s2"),
    ("vehicles.0.start", [0.0, float("nan")], "vehicles[0].start"),
    ("vehicles.0.goal", [5.0, 10.0, 1.0], "vehicles[0]"),
    ("obstacles.0.kind", "sphere", "obstacles[0].kind"),
    ("obstacles.0.max", [1.0, 6.0], "obstacles[0].max"),
    ("obstacles", [{"kind": "cylinder", "center": [1, 1], "radius_m": 1, "z_min_m": 0,
                    "z_max_m": 2}], "obstacles[0]"),
    ("vehicles", [], "vehicles"),
])
def test_malformed_fields_are_invalid_input_with_their_field(path, value, field):
    with pytest.raises(InvalidInput) as exc:
        scenario_from_dict(_with(path, value))
    assert exc.value.field == field


def test_start_inside_inflated_obstacle():
    with pytest.raises(InsideObstacle) as exc:  # 0.14 m from the box: the safety distance
        scenario_from_dict(_with("vehicles.0.start", [1.9, 4.9]))  # blocks it
    assert exc.value.field == "safety_distance_m"
    assert "vehicles[0].start" in exc.value.message
    with pytest.raises(InsideObstacle) as exc:  # inside the box itself: the point is wrong
        scenario_from_dict(_with("vehicles.0.start", [2.5, 5.5]))
    assert exc.value.field == "vehicles[0].start"
    d = _with("vehicles.0", {"id": "a", "waypoints": [[0, 0], [2.5, 5.5], [5, 10]]})
    d["planner"] = "minsnap"
    with pytest.raises(InsideObstacle) as exc:
        scenario_from_dict(d)
    assert exc.value.field == "vehicles[0].waypoints[1]"


@pytest.mark.parametrize("path, value, field", [
    ("clearance", "sample", "clearance"),
    ("clearance", 1, "clearance"),
    ("clearence", "samples", "clearence"),  # a typo is not silently ignored any more
    ("limits.v_max", 2.0, "limits.v_max"),
    ("obstacles.0.radius_m", 1.0, "obstacles[0].radius_m"),
    ("vehicles.0.waypoint", [[1, 1]], "vehicles[0].waypoint"),
    ("options", {"time_limit": 3.0}, "options.time_limit"),
])
def test_bad_clearance_and_unknown_fields_name_the_field(path, value, field):
    with pytest.raises(InvalidInput) as exc:
        scenario_from_dict(_with(path, value))
    assert exc.value.field == field


def test_clearance_semantics_decide_what_blocks_a_start():
    near_corner = _with("vehicles.0.start", [1.8, 4.8])  # 0.28 m diagonally from (2, 5)
    assert scenario_from_dict(near_corner).clearance == "continuous"
    near_corner["clearance"] = "samples"  # the box grown face by face covers (1.75, 4.75)+
    with pytest.raises(InsideObstacle) as exc:
        scenario_from_dict(near_corner)
    assert exc.value.field == "safety_distance_m"
    assert scenario_from_dict(_with("clearance", "samples")).clearance == "samples"


def test_goal_beyond_reach_and_close_vehicles_are_infeasible():
    with pytest.raises(Infeasible) as exc:
        scenario_from_dict(_with("vehicles.0.goal", [10.0, 12.0]))
    assert exc.value.field == "horizon_s"
    d = _with("vehicles", [{"id": "a", "start": [0, 0], "goal": [5, 10]},
                           {"id": "b", "start": [0.5, 0], "goal": [0, 10]}])
    with pytest.raises(InvalidInput):
        scenario_from_dict(d)  # separation_m is required with two vehicles
    d["separation_m"] = 1.0
    with pytest.raises(Infeasible):
        scenario_from_dict(d)


def test_discrete_result_schema_and_held_acceleration_grid():
    sc = scenario_from_dict(_with("clearance", "samples"))
    res = plan_scenario(sc)
    d = json.loads(json.dumps(res.to_dict()))
    assert d["status"] == "optimal" and d["gap"] <= 1e-4 and d["clearance"] == "samples"
    assert d["bound"] <= d["cost"] * (1 + 1e-9)
    assert d["min_sample_clearance_m"] >= 0.25 - 1e-5
    samples = d["vehicles"][0]["samples"]
    assert [s["t_s"] for s in samples] == pytest.approx(list(np.arange(8.0)))
    u = np.array([s["acceleration"] for s in samples[:-1]])
    assert d["cost"] == pytest.approx(float(np.sum(u * u)))  # Σ‖u_t‖², not ×δt
    for a, b in zip(samples[:-1], samples[1:], strict=True):
        r, v, acc = (np.array(a[k]) for k in ("position", "velocity", "acceleration"))
        assert np.allclose(r + v + 0.5 * acc, b["position"], atol=1e-6)
        assert np.allclose(v + acc, b["velocity"], atol=1e-6)


def test_polynomial_planner_is_sampled_on_the_grid():
    pytest.importorskip("companion.planning.polynomial")
    d = _with("planner", "minsnap")
    d["obstacles"] = []
    d["horizon_s"] = 30.0
    d["vehicles"] = [{"id": "a", "start": [0, 0], "waypoints": [[3, 4]], "goal": [6, 0]}]
    res = plan_scenario(scenario_from_dict(d))
    tr = res.vehicles[0]
    assert np.allclose(np.diff(tr.t_s)[:-1], 1.0)
    assert np.allclose(tr.position_m[-1], [6, 0], atol=1e-6)
    assert np.linalg.norm(tr.velocity_m_s, axis=1).max() <= 2.0 + 1e-6


def test_scenario_dump_round_trips(tmp_path):
    from companion.planning.scenario import dump_scenario

    for name in _scenario_files():
        sc = load_scenario(EXAMPLES / name)
        dump_scenario(sc, tmp_path / name)
        back = load_scenario(tmp_path / name)
        assert back.planner == sc.planner and back.obstacles == sc.obstacles
        assert back.options == sc.options and back.separation_m == sc.separation_m
        assert back.clearance == sc.clearance
        for a, b in zip(back.vehicles, sc.vehicles, strict=True):
            assert a.id == b.id and np.array_equal(a.waypoints, b.waypoints)
