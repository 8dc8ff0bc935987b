"""minenergy: corridor, waypoint radius and limits on a fine grid; energy against baselines."""

from __future__ import annotations

import time

import numpy as np
import pytest

from companion.planning.errors import Infeasible, InsideObstacle, InvalidInput
from companion.planning.geometry import Box
from companion.planning.minenergy import EnergyLimits, plan_min_energy
from companion.planning.minenergy.path import polyline_distance_m
from companion.planning.minenergy.power import PowerModel
from companion.planning.minenergy.speed import make_stations, ramp_profile, speed_caps_m2_s2
from companion.planning.minenergy.trajectory import sample, time_law

pytestmark = pytest.mark.unit
LIM = EnergyLimits(15.0, 4.0)
MODEL = PowerModel.of()


def square(side: float) -> np.ndarray:
    return np.array([[0, 0], [side, 0], [side, side], [0, side], [0, 0.0]])


def check_plan(plan, lim: EnergyLimits = LIM, corridor: float = 2.0, radius: float = 1.0):
    fine = plan.trajectory  # 50 Hz; the planner itself checked a 200 Hz grid (CHECK_HZ)
    assert np.max(polyline_distance_m(fine.position_m, plan.points_m)) <= corridor + 1e-6
    for p in plan.points_m:
        assert np.min(np.linalg.norm(fine.position_m - p, axis=1)) <= radius + 1e-3
    tol = 1.0 + 2e-3
    assert np.max(np.linalg.norm(fine.velocity_m_s, axis=1)) <= lim.v_max_m_s * tol
    assert np.max(np.linalg.norm(fine.acceleration_m_s2, axis=1)) <= lim.a_max_m_s2 * tol
    assert np.max(np.linalg.norm(fine.jerk_m_s3, axis=1)) <= lim.j_max_m_s3 * tol
    assert np.max(fine.velocity_m_s[:, 2]) <= lim.climb_max_m_s * tol
    assert np.min(fine.velocity_m_s[:, 2]) >= -lim.descent_max_m_s * tol


def energy_wh(t, vel, acc) -> float:
    p = MODEL.power_w(vel, acc)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t))) / 3600.0


def constant_vmax_energy_wh(plan) -> float:
    st = make_stations(plan.path)
    b = ramp_profile(st, speed_caps_m2_s2(st, LIM.speed_limits()), LIM.a_max_m_s2)
    tr = sample(plan.path, time_law(st, b), 50.0)
    return energy_wh(tr.t_s, tr.velocity_m_s, tr.acceleration_m_s2)


def minsnap_energy_wh(w: np.ndarray) -> float:
    from companion.planning.timing import plan_min_derivative

    poly = plan_min_derivative(w, 4, LIM.v_max_m_s, LIM.a_max_m_s2)
    t = np.linspace(0.0, poly.duration_s, int(poly.duration_s * 50) + 1)
    _, vel, acc, _ = poly.sample_all(t)
    pad = np.zeros((len(t), 1))
    return energy_wh(t, np.hstack((vel, pad)), np.hstack((acc, pad)))


@pytest.mark.parametrize("side", [40.0, 250.0])
def test_square_corridor_limits_energy(side):
    w = square(side)
    plan = plan_min_energy(w, LIM)
    check_plan(plan)
    assert plan.max_corridor_deviation_m <= 2.0 and plan.max_waypoint_miss_m <= 1.0


@pytest.mark.parametrize("side", [40.0, 250.0])
def test_square_beats_minsnap(side):
    assert plan_min_energy(square(side), LIM).energy_wh < minsnap_energy_wh(square(side))


@pytest.mark.parametrize("side", [pytest.param(40.0, marks=pytest.mark.xfail(
    reason="open: the jerk-free time-optimal flight of the blended path (bang-bang "
    "acceleration, unbounded jerk) costs 1.24 Wh; the jerk-bounded plans 1.41 Wh",
    strict=True)), 250.0])
def test_square_beats_constant_vmax(side):
    plan = plan_min_energy(square(side), LIM)
    assert plan.energy_wh < constant_vmax_energy_wh(plan)


def test_250m_square_cruises_fast_and_is_the_least_energy_candidate():
    plan = plan_min_energy(square(250.0), LIM)
    # level-flight best range is 13.2 m/s, a shallow minimum (14.9 J/m; 15.2 J/m at 15 m/s):
    # capped at 13.2 m/s the corridor plan costs 1.2 % more (longer corners and ramps)
    assert 11.0 <= plan.cruise_speed_m_s <= 15.0
    assert len(plan.candidates) >= 2
    assert plan.energy_wh == pytest.approx(min(e for _, e, _ in plan.candidates))


def test_l_and_3d_climb_with_takeoff_and_landing():
    plan = plan_min_energy(np.array([[0, 0, 10.0], [60, 0, 10.0], [60, 60, 10.0]]), LIM)
    check_plan(plan)
    climb = plan_min_energy(np.array([[40, 0, 20.0], [80, 40, 25.0], [120, 40, 25.0]]), LIM,
                            home_enu_m=[0, 0, 0], finish="land")
    check_plan(climb)
    assert climb.trajectory.position_m[0, 2] == pytest.approx(1.5)
    assert climb.trajectory.position_m[-1, 2] == pytest.approx(1.5)
    assert [p.name for p in climb.vertical_parts] == ["takeoff", "land"]
    rtl = plan_min_energy(np.array([[40, 0, 20.0], [80, 40, 25.0]]), LIM,
                          home_enu_m=[0, 0, 0], finish="rtl")
    check_plan(rtl)
    assert np.linalg.norm(rtl.trajectory.position_m[-1] - [0, 0, 1.5]) < 1e-6


def test_a_steep_first_and_last_leg_slow_only_themselves():
    """The bench's climb3d: from 1.5 m over home up 15.5 m along the first 60 m leg, down
    22.5 m along the last (descent ≤ 1.5 m/s). Only those legs are lengthened — the middle
    leg still cruises — and the re-timed pieces stay in the corridor (knots are inserted
    where they would stray): 40 s planned, where stretching the whole flight took 73 s."""
    pts = np.array([(60.0, 0.0, 17.0), (60.0, 60.0, 24.0), (0.0, 60.0, 30.0)])
    plan = plan_min_energy(pts, LIM, home_enu_m=[0, 0, 0], finish="land")
    check_plan(plan)
    assert plan.duration_s < 50.0
    tr = plan.trajectory
    middle = (tr.position_m[:, 0] > 59.0) & (tr.position_m[:, 1] > 10) & \
        (tr.position_m[:, 1] < 50)
    assert np.max(np.linalg.norm(tr.velocity_m_s[middle], axis=1)) > 8.0


def test_zigzag_survey_20_points_solves():
    pts = [[x, 0.0 if k % 2 == 0 else 40.0] for k, x in enumerate(np.arange(20) * 10.0)]
    t0 = time.perf_counter()
    plan = plan_min_energy(np.array(pts), LIM)
    elapsed = time.perf_counter() - t0
    check_plan(plan)
    print(f"20-point zig-zag: {elapsed:.3f} s, {plan.stations} stations, {plan.energy_wh:.2f} Wh")


def test_wind_changes_the_plan_and_is_charged():
    calm = plan_min_energy(square(250.0), LIM)
    windy = plan_min_energy(square(250.0), LIM, wind_enu_m_s=[5.0, 0.0, 0.0])
    check_plan(windy)
    tr = windy.trajectory
    wind_charged = energy_wh(tr.t_s, tr.velocity_m_s - [5.0, 0, 0], tr.acceleration_m_s2)
    assert windy.energy_wh == pytest.approx(wind_charged, rel=1e-9)
    assert windy.energy_wh != pytest.approx(calm.energy_wh, rel=1e-3)


def test_bad_inputs_raise_typed_errors():
    w = square(40.0)
    with pytest.raises(InvalidInput) as e:
        plan_min_energy(np.array([[0, 0], [np.nan, 1.0]]), LIM)
    assert e.value.field == "waypoints[1]"
    with pytest.raises(InvalidInput) as e:
        plan_min_energy(w, LIM, corridor_m=-1.0)
    assert e.value.field == "corridor_m"
    with pytest.raises(InsideObstacle) as e:
        plan_min_energy(w, LIM, obstacles=(Box((35.0, -5.0), (45.0, 5.0)),))
    assert e.value.field == "waypoints[1]"
    with pytest.raises(Infeasible) as e:
        plan_min_energy(w, LIM, time_budget_s=5.0)
    assert e.value.field == "time_budget_s" and "minimum time" in e.value.message
    with pytest.raises(Infeasible) as e:
        plan_min_energy(w, LIM, obstacles=(Box((10.0, -2.0), (12.0, -0.5)),),
                        safety_distance_m=1.0)
    assert e.value.field == "obstacles[0]" and "leg 0" in e.value.message


def test_scenario_file_plans():
    from pathlib import Path

    from companion.planning.registry import load_scenario, plan_scenario

    sc = load_scenario(Path(__file__).resolve().parents[2] / "examples"
                       / "minenergy_square_250m.json")
    r = plan_scenario(sc)
    assert r.planner == "minenergy" and r.cost > 0


def test_the_path_speed_nlp_plans_narrow_corridors_and_is_a_candidate_on_request():
    narrow = plan_min_energy(square(40.0), LIM, corridor_m=0.8)
    assert narrow.method == "path-speed NLP"
    check_plan(narrow, corridor=0.8)
    both = plan_min_energy(square(40.0), LIM, nlp=True)
    assert "path-speed NLP" in [m for m, _, _ in both.candidates]
    check_plan(both)


def _tilt_deg(plan, wind) -> float:
    tr = plan.trajectory
    f = MODEL.thrust_vector_n(tr.velocity_m_s - wind, tr.acceleration_m_s2)
    return float(np.degrees(np.max(np.arctan2(np.linalg.norm(f[:, :2], axis=1), f[:, 2]))))


def test_the_plan_keeps_the_tilt_limit_in_wind_and_refuses_a_wind_it_cannot_hold():
    """The SITL's PD clips its command at ANGLE_MAX (35°): the plan keeps 30° (default) so the
    tracking loop has room; a tighter bound slows the flight where it would tilt more (drag
    on the airspeed into the wind, accelerations); 20 m/s of wind needs > 30° even hovering."""
    wind = np.array([-5.0, 0.0, 0.0])  # blowing west: the first leg (east) flies into it
    for tilt in (30.0, 20.0):
        plan = plan_min_energy(square(250.0), EnergyLimits(15.0, 4.0, max_tilt_deg=tilt),
                               wind_enu_m_s=wind)
        assert _tilt_deg(plan, wind) <= tilt + 0.3
    # only the pieces that tilt too much are slowed: the leg into the wind (east, y ≈ 0),
    # not the leg with it (west, y ≈ 250), which keeps cruising
    tr = plan.trajectory
    speed = np.linalg.norm(tr.velocity_m_s, axis=1)
    into = (np.abs(tr.position_m[:, 1]) < 1.0) & (tr.position_m[:, 0] > 60) & \
        (tr.position_m[:, 0] < 190)
    with_it = (np.abs(tr.position_m[:, 1] - 250.0) < 1.0) & (tr.position_m[:, 0] > 60) & \
        (tr.position_m[:, 0] < 190)
    assert np.median(speed[with_it]) > np.median(speed[into]) + 2.0
    loose = plan_min_energy(square(250.0), EnergyLimits(15.0, 4.0, max_tilt_deg=60.0),
                            wind_enu_m_s=wind)
    assert _tilt_deg(loose, wind) > 20.3  # the bound is what holds it, not the other limits
    with pytest.raises(Infeasible) as err:
        plan_min_energy(square(40.0), LIM, wind_enu_m_s=[-20.0, 0.0, 0.0])
    assert err.value.field == "wind_speed_m_s" and "tilt" in err.value.message
