"""The campaign's ``fly`` runner: plan, then fly every vehicle in the in-process SITL in
lockstep (ecoswarm.campaign.fly, .lockstep). Real planner, real SITL, no sockets: a task is
deterministic for its seed, its figures are those of the flight, a failure is a row."""

from __future__ import annotations

import math

import pytest

from companion.geo import MissionFrame
from companion.planner import MissionSpec, ObstacleSpec, VehicleMissionSpec, WaypointSpec
from ecoswarm.campaign import lockstep
from ecoswarm.campaign.fly import fly_task, run_task
from ecoswarm.campaign.task import RESULT_COLUMNS, WALL_COLUMNS, Task

pytestmark = pytest.mark.unit
FRAME = MissionFrame(44.418163, 26.086555)  # the SITL's default home


def mission(routes: list[list[tuple[float, float]]], planner: str, *, alt_m: float = 10.0,
            obstacles: tuple[ObstacleSpec, ...] = (), wind: tuple[float, float] = (0.0, 0.0),
            finish: str = "land") -> MissionSpec:
    """Routes in local metres (x east, y north) around FRAME's origin."""
    vehicles = tuple(VehicleMissionSpec(k + 1, tuple(WaypointSpec(*FRAME.to_geo(x, y), alt_m)
                                                     for x, y in r))
                     for k, r in enumerate(routes))
    return MissionSpec("test", planner, 8.0, 3.0, 1.0, alt_m, finish, 25.0, vehicles,
                       obstacles, wind_speed_m_s=wind[0], wind_from_deg=wind[1])


def task(planner: str, seed: int = 1, **options: object) -> Task:
    return Task("spec0", "fly", planner, seed, 0, {"test": "square"}, options)


SQUARE = [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0), (0.0, 0.0)]
PAIR = [SQUARE, [(x, y - 6.0) for x, y in SQUARE]]  # two vehicles, 6 m apart
POST = ObstacleSpec("circle", *FRAME.to_geo(20.0, 20.0), radius_m=4.0)


def _same_except_wall(a: dict, b: dict) -> None:
    for name in RESULT_COLUMNS:
        if name not in WALL_COLUMNS:
            assert a[name] == b[name], (name, a[name], b[name])


@pytest.mark.parametrize("planner", ["minacc", "auto"])
def test_fly_task_is_deterministic_for_its_seed(planner: str) -> None:
    spec = mission(PAIR, planner, obstacles=(POST,), wind=(4.0, 70.0))
    t = task(planner, seed=3, turbulence_m_s=1.0)
    a, b = fly_task(t, spec), fly_task(t, spec)
    assert set(a) == set(RESULT_COLUMNS)
    assert a["status"] == "ok", a["failure"]
    _same_except_wall(a, b)
    other = fly_task(task(planner, seed=4, turbulence_m_s=1.0), spec)
    assert other["status"] == "ok", other["failure"]
    assert other["flown_energy_wh"] != a["flown_energy_wh"]  # the seed drives noise and gusts


def test_fly_row_figures_of_a_formation_with_an_obstacle() -> None:
    spec = mission(PAIR, "minenergy", obstacles=(POST,))
    row = fly_task(task("minenergy"), spec)
    assert row["status"] == "ok", row["failure"]
    assert row["kind"] == "fly" and row["planner"] == "minenergy" and row["worker"] == "local"
    assert row["n_vehicles"] == 2 and row["n_obstacles"] == 1
    # the SITL's battery against the plan's whole-flight estimate (arming to disarming)
    assert row["flown_energy_wh"] == pytest.approx(row["planned_energy_wh"], rel=0.05)
    assert row["flown_duration_s"] == pytest.approx(row["planned_duration_s"], rel=0.10)
    # true positions: the post (radius 4 m) stands at (20, 20), the second vehicle's square
    # passes 14 m from its centre
    assert 14.0 - 4.0 - 3.0 < row["min_clearance_m"] < 14.0 - 4.0 + 3.0
    assert 6.0 - 3.0 < row["min_separation_m"] < 6.0 + 3.0
    # tracking: the NEO-M8's GPS error (metres), not a lost vehicle
    assert 0.0 < row["tracking_rms_m"] <= row["tracking_max_m"] < 5.0
    assert row["sim_time_s"] >= row["flown_duration_s"] > 0
    for name in ("solve_time_s", "wall_time_s", "path_length_m"):
        assert row[name] > 0 and math.isfinite(row[name]), name


def test_auto_against_a_planner_on_the_same_mission() -> None:
    spec = mission([SQUARE], "auto")
    auto = fly_task(task("auto"), spec)
    plan = fly_task(task("minenergy"), spec)
    assert auto["status"] == plan["status"] == "ok", (auto["failure"], plan["failure"])
    assert auto["planned_energy_wh"] is None and auto["tracking_rms_m"] is None
    assert auto["path_length_m"] == pytest.approx(160.0, rel=1e-3)  # the square's sides
    # what issue 11 measured on the bench: minenergy saves energy against AUTO
    assert plan["flown_energy_wh"] < auto["flown_energy_wh"]


def test_a_planning_error_is_a_failed_row() -> None:
    spec = mission([[(0.0, 0.0), (30.0, 0.0), (30.0, 0.0)]], "minacc")  # a repeated waypoint
    row = fly_task(task("minacc"), spec)
    assert set(row) == set(RESULT_COLUMNS)
    assert row["status"] == "failed"
    assert "planning (vehicles[0].waypoints)" in row["failure"]
    assert "coincide" in row["failure"]
    assert row["flown_energy_wh"] is None and row["wall_time_s"] > 0


def test_an_unknown_planner_is_a_failed_row_naming_the_field() -> None:
    row = fly_task(task("no-such-planner"), mission([SQUARE], "no-such-planner"))
    assert row["status"] == "failed" and "planning (planner)" in row["failure"]


def test_a_flight_over_its_cap_is_a_timeout_row(monkeypatch) -> None:
    monkeypatch.setattr(lockstep, "TAKEOFF_TIMEOUT_S", 0.5)  # a climb to 10 m takes ~5 s
    row = fly_task(task("minacc"), mission([SQUARE], "minacc"))
    assert row["status"] == "timeout"
    assert "take-off: not at altitude after 0 s" in row["failure"] or \
        "take-off: not at altitude" in row["failure"]
    assert row["planned_energy_wh"] is not None  # what was had before the flight stays


def test_run_task_refuses_a_kind_it_does_not_run() -> None:
    with pytest.raises(ValueError, match="kind 'plan'"):
        run_task(Task("s", "plan", "minacc", 0, 0, {}), mission([SQUARE], "minacc"))


@pytest.mark.parametrize("planner", ["auto", "minacc"])
def test_the_8_ms_step_keeps_the_energy_of_the_4_ms_loop(planner: str) -> None:
    """Ideal sensors (with noise the two steps draw different noise: ~0.7 % apart between
    seeds, the same spread at either step): within 0.05 %."""
    from companion.planner import plan_mission

    spec = mission([[(0.0, 0.0), (120.0, 0.0), (120.0, 80.0), (0.0, 80.0)]], planner,
                   wind=(5.0, 30.0))
    energy = {}
    for step_s in (0.004, 0.008):
        if planner == "auto":
            f = lockstep.fly_auto_mission(spec, 0, noise=False, step_s=step_s)
        else:
            f = lockstep.fly_plan(spec, plan_mission(spec), 0, noise=False, step_s=step_s)
        energy[step_s] = f.vehicles[0].energy_wh
    assert energy[0.008] == pytest.approx(energy[0.004], rel=5e-4)


def test_a_campaign_spec_of_fly_tasks_runs_through_the_campaign_runner() -> None:
    from ecoswarm.campaign.runners import run_task as campaign_task
    from ecoswarm.campaign.spec import expand, validate_spec

    spec = validate_spec({"name": "fly-smoke", "kind": "fly", "repetitions": 1,
                          "scenario": {"mission": "polygon", "length_m": [40.0, 60.0],
                                       "finish": "land", "wind_speed_m_s": 3.0},
                          "factors": {"planner": ["auto", "minenergy"]}})
    rows = {t.planner: campaign_task(t) for t in expand(spec)}
    for planner, row in rows.items():
        assert row["status"] == "ok", (planner, row["failure"])
        assert row["kind"] == "fly" and row["worker"] == "local"
        assert row["flown_energy_wh"] > 0 and row["sim_time_s"] > 0
    assert rows["minenergy"]["cost"] == rows["minenergy"]["planned_energy_wh"]
    assert rows["minenergy"]["flown_energy_wh"] < rows["auto"]["flown_energy_wh"]
