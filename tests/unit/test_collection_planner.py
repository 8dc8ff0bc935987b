"""companion.planning.collection: each module on farms small enough to know the answer by hand,
and the typed errors for bad input (they name the sensor or vehicle and the cause)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.geo import MissionFrame
from companion.planning.collection.baseline import plan_baseline, split
from companion.planning.collection.cost import CostModel
from companion.planning.collection.detour import shortest_path
from companion.planning.collection.fly import collect_step
from companion.planning.collection.passes import (
    CREDIT_SPEED_FACTOR,
    SAFETY,
    SAFETY_S,
    pass_candidates,
    slow_credit_s,
    solve_passes,
)
from companion.planning.collection.plan import plan_collection
from companion.planning.collection.problem import (
    CollectionError,
    CollectionProblem,
    CollectionVehicle,
    Reserve,
    validate,
)
from companion.planning.collection.routing import solve_routes
from companion.planning.collection.trajectory import timeline
from companion.planning.geometry import Circle, point_inside_inflated
from ecoswarm_common.farm import Farm, FarmError, Sensor, SensorProgress

pytestmark = pytest.mark.unit
FRAME = MissionFrame(44.418163, 26.086555)


def _sensor(name: str, x: float, y: float, range_m: float = 40.0, data_kb: float = 100.0,
            rate: float = 20.0) -> Sensor:
    lat, lon = FRAME.to_geo(x, y)
    return Sensor(name, lat, lon, range_m, data_kb, rate)


def _problem(sensors, homes=((0.0, 0.0),), battery_wh=30.0, **kw) -> CollectionProblem:
    vehicles = tuple(CollectionVehicle(k + 1, h[0], h[1], battery_wh) for k, h in
                     enumerate(homes))
    kw.setdefault("routing_time_limit_s", 0.3)
    return CollectionProblem(Farm("test", tuple(sensors)), FRAME, vehicles, Reserve(0.2), **kw)


COST = CostModel.of(15.0, 3.0)


def test_cost_model_cruises_at_least_energy_per_metre() -> None:
    assert 8.0 < COST.speed_m_s < 15.0
    assert COST.cruise_w < 1.1 * COST.hover_w
    slower = CostModel.of(COST.speed_m_s - 2.0, 3.0)
    assert slower.wh_per_m > COST.wh_per_m
    assert COST.leg_s(140.0) == pytest.approx(140.0 / COST.speed_m_s + COST.speed_m_s / 3.0)


def _one_sensor(upload: float):
    return solve_passes(np.zeros(2), np.array([[100.0, 0.0]]), np.array([30.0]),
                        np.array([upload]), COST)


def test_passes_one_sensor_out_and_back_by_hand() -> None:
    """Home (0, 0), a disk of 30 m at (100, 0), a big upload: a U-turn, so a stop; with the
    pass point at x = 70 + s, the ramp credit 2 g(s)/1.1 against 2 s of path gives
    g'(s) = 1.1 e_m / e_h, i.e. s = 1 / (2 a (1.1 e_m / e_h)²) on the √ branch."""
    p = _one_sensor(30.0)
    ratio = CREDIT_SPEED_FACTOR * COST.wh_per_m / COST.hover_wh_per_s
    s = 1.0 / (2 * COST.a_max_m_s2 * ratio**2)
    assert s < COST.speed_m_s**2 / (2 * COST.a_max_m_s2)  # the √ branch
    assert p.status == "optimal" and p.stop[0]
    assert p.points_m[0] == pytest.approx([70.0 + s, 0.0], abs=0.05)
    credit = 2 * math.sqrt(2 * s / COST.a_max_m_s2) / CREDIT_SPEED_FACTOR
    assert p.dwell_s[0] == pytest.approx(SAFETY * 30.0 + SAFETY_S - credit, abs=0.02)


def test_passes_small_upload_passes_at_the_near_edge_without_dwelling() -> None:
    """A small upload the disk can give in passing: no dwell (a stop's ramps would cost more
    than the path), the pass point toward home until the ball that holds the upload,
    s = (1.05 T + 0.5) v̄ / 2, touches the far side of the disk: x = 100 - 30 + s."""
    p = _one_sensor(1.0)
    s = (SAFETY * 1.0 + SAFETY_S) * CREDIT_SPEED_FACTOR * COST.speed_m_s / 2.0
    assert p.dwell_s[0] == 0.0 and not p.stop[0]
    assert p.points_m[0] == pytest.approx([100.0 - 30.0 + s, 0.0], abs=0.05)


def test_passes_without_stopping_count_only_the_ball() -> None:
    """Pass-only mode (the first stage): path is worth more than the ball's credit here
    (cruise power > hover power / 1.1), so the point sits on the near edge and dwells."""
    from companion.planning.collection.passes import _socp

    pts, ball, _, status = _socp(np.zeros(2), np.array([[100.0, 0.0]]), np.array([30.0]),
                                 np.array([5.0]), COST, [], np.zeros(1, bool), 2.0)
    assert status == "optimal"
    assert pts[0] == pytest.approx([70.0, 0.0], abs=0.05) and ball[0] < 0.05


def test_passes_a_sensor_on_the_way_is_crossed_without_stopping() -> None:
    p = solve_passes(np.zeros(2), np.array([[100.0, 0.0], [200.0, 0.0]]),
                     np.array([30.0, 30.0]), np.array([0.1, 5.0]), COST)
    assert not p.stop[0] and p.dwell_s[0] == 0.0
    assert p.credit_m[0] >= (SAFETY * 0.1 + SAFETY_S) * CREDIT_SPEED_FACTOR * COST.speed_m_s / 2 \
        - 1e-3


def test_passes_keep_pass_points_out_of_obstacles() -> None:
    obs = (Circle((70.0, 0.0), 10.0),)
    p = solve_passes(np.zeros(2), np.array([[100.0, 0.0]]), np.array([30.0]),
                     np.array([1.0]), COST, obs, 5.0)
    assert not point_inside_inflated(obs[0], p.points_m[0], 5.0 - 1e-6)


def test_routing_one_vehicle_finds_the_shortest_tour() -> None:
    import itertools

    pts = [(100.0, 0.0), (100.0, 100.0), (0.0, 100.0), (50.0, 50.0), (160.0, 40.0)]
    pr = _problem([_sensor(f"S{i}", x, y) for i, (x, y) in enumerate(pts)])
    xy = np.array(pts)

    def length(order) -> float:
        chain = np.vstack([[0.0, 0.0], xy[list(order)], [0.0, 0.0]])
        return float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))

    best = min(length(o) for o in itertools.permutations(range(len(pts))))
    assert length(solve_routes(pr, COST).order[0]) == pytest.approx(best, abs=0.5)


def test_routing_two_vehicles_take_their_own_clusters() -> None:
    west = [_sensor(f"W{i}", -300.0 + 20 * i, 30.0) for i in range(3)]
    east = [_sensor(f"E{i}", 300.0 + 20 * i, 30.0) for i in range(3)]
    pr = _problem(west + east, homes=((-300.0, 0.0), (300.0, 0.0)))
    order = solve_routes(pr, COST).order
    assert sorted(order[0]) == [0, 1, 2] and sorted(order[1]) == [3, 4, 5]


def test_timeline_is_a_rest_to_rest_trapezoid_with_its_dwell() -> None:
    v, a = 10.0, 2.0
    verts = np.array([[0.0, 0.0, 10.0], [200.0, 0.0, 10.0], [200.0, 100.0, 10.0]])
    tl = timeline(verts, np.array([0.0, 4.0, 0.0]), v, a)
    assert tl.duration_s == pytest.approx(200 / v + v / a + 4.0 + 100 / v + v / a, abs=0.03)
    speed = np.linalg.norm(tl.velocity_m_s, axis=1)
    assert speed.max() <= v + 1e-9
    assert np.linalg.norm(tl.acceleration_m_s2, axis=1).max() <= a + 1e-9
    assert np.max(np.linalg.norm(np.diff(tl.position_m, axis=0), axis=1)) <= v / 50 + 1e-6
    assert tl.leave_s[1] - tl.arrive_s[1] == pytest.approx(4.0)
    assert np.allclose(tl.position_m[-1], verts[-1])


def test_timeline_crosses_a_shallow_corner_without_stopping() -> None:
    verts = np.array([[0.0, 0.0, 10.0], [200.0, 0.0, 10.0], [400.0, 20.0, 10.0]])
    tl = timeline(verts, np.zeros(3), 12.0, 3.0)
    k = int(np.argmin(np.abs(tl.t_s - tl.arrive_s[1])))
    assert np.linalg.norm(tl.velocity_m_s[k]) > 6.0


def test_timeline_holds_a_capped_stretch_to_its_speed() -> None:
    """A 300 m straight line with a 40 m half-length cap of 8 m/s at its middle vertex: every
    sample within 40 m of it flies at ≤ 8 m/s, the rest reaches the cruise, and the stretch
    takes at least 80 m / 8 m/s."""
    verts = np.array([[0.0, 0.0, 5.0], [150.0, 0.0, 5.0], [300.0, 0.0, 5.0]])
    tl = timeline(verts, np.zeros(3), 15.0, 3.0, caps=((1, 40.0, 8.0),))
    speed = np.linalg.norm(tl.velocity_m_s, axis=1)
    near = np.abs(tl.position_m[:, 0] - 150.0) <= 40.0
    assert speed[near].max() <= 8.0 + 1e-6
    assert speed.max() == pytest.approx(15.0)
    assert np.ptp(tl.t_s[near]) >= 80.0 / 8.0 - 0.05
    assert tl.arrive_s[1] == pytest.approx(tl.leave_s[1])  # passed, not stopped
    assert tl.arrive_s[2] == pytest.approx(tl.duration_s)


def test_passes_a_slow_pass_replaces_a_stop_where_it_is_cheaper() -> None:
    """Sensor A on the straight way out to B: its upload (6 s) a 45 m disk cannot give at
    15 m/s but can at the collection speed. One candidate passes A slowly (no stop, no
    dwell), its credited time covers the upload, and its SOCP price is below stopping at A."""
    cost = CostModel.of(15.0, 3.0, 1.0)
    centres, radii = np.array([[300.0, 0.0], [600.0, 0.0]]), np.array([45.0, 45.0])
    found = pass_candidates(np.zeros(2), centres, radii, np.array([6.0, 0.1]), cost,
                            time_weight=1.0)
    slow = [p for p in found if p.slow_mask[0] and not p.stop[0]]
    stop = [p for p in found if p.stop[0] and not p.slow_mask[0]]
    assert slow and stop
    assert slow_credit_s(slow[0].credit_m, cost)[0] >= SAFETY * 6.0 + SAFETY_S - 1e-3
    assert slow[0].dwell_s[0] == 0.0
    assert min(p.objective_wh for p in slow) < min(p.objective_wh for p in stop)


def test_detour_goes_around_a_circle_with_its_clearance() -> None:
    obs = (Circle((50.0, 0.0), 10.0),)
    path = shortest_path(obs, np.array([0.0, 0.0]), np.array([100.0, 0.0]), 5.0)
    assert len(path) > 2
    fine = np.concatenate([np.linspace(path[i], path[i + 1], 50) for i in range(len(path) - 1)])
    assert np.min(np.linalg.norm(fine - [50.0, 0.0], axis=1)) >= 15.0 - 1e-6
    assert 100.0 < np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)) < 110.0


def test_plan_visits_every_sensor_once_and_keeps_the_reserve() -> None:
    sensors = [_sensor(f"S{i}", 60.0 * (i % 3) + 30, 60.0 * (i // 3) + 30) for i in range(6)]
    pr = _problem(sensors, homes=((0.0, 0.0), (10.0, 0.0)))
    plan = plan_collection(pr)
    seen = sorted(v.sensor for vp in plan.vehicles for v in vp.visits)
    assert seen == sorted(s.name for s in sensors)
    for vp in plan.vehicles:
        assert vp.reserve_left_wh >= vp.reserve_wh
        tl = vp.timeline
        assert np.allclose(tl.position_m[0, :2], pr.vehicles[vp.sysid - 1].home_m)
        assert np.allclose(tl.position_m[-1, :2], pr.vehicles[vp.sysid - 1].home_m)
        for v in vp.visits:  # the pass point is in the usable disk
            c = pr.sensor_xy_m()[v.sensor_index]
            r = pr.disk_radius_m(pr.sensors[v.sensor_index], vp.sysid - 1)
            assert math.hypot(v.pass_east_m - c[0], v.pass_north_m - c[1]) <= r + 1e-3
    if len(plan.vehicles) == 2:
        assert plan.min_separation_m >= pr.separation_m - 1e-9
    assert plan.vehicles[0].reference().duration_s == pytest.approx(
        plan.vehicles[0].timeline.duration_s)


def test_baseline_gives_every_sensor_to_one_vehicle() -> None:
    sensors = [_sensor(f"S{i}", 40.0 * i, 20.0, range_m=12.0 if i == 4 else 40.0)
               for i in range(7)]
    pr = _problem(sensors, homes=((0.0, 0.0), (10.0, 0.0)))
    pieces = split(pr, pr.sensor_xy_m())
    assert sorted(j for p in pieces for j in p) == list(range(7))
    assert 4 in pieces[0]  # 12 m does not reach the second layer (15 m)
    plan = plan_baseline(pr)
    assert all(v.dwell_s > 0 for vp in plan.vehicles for v in vp.visits)


def test_collect_step_collects_at_the_link_rate_in_range_only() -> None:
    s = [_sensor("A", 0.0, 0.0, rate=20.0), _sensor("B", 500.0, 0.0)]
    prog = [SensorProgress(x) for x in s]
    xyz = np.array([[0.0, 0.0, 0.0], [500.0, 0.0, 0.0]])
    got = collect_step(prog, xyz, np.array([40.0, 40.0]), np.array([3.0, 4.0, 10.0]), 0.5, 1)
    assert got == pytest.approx(10.0)
    assert prog[0].collected_kb == pytest.approx(10.0) and prog[1].collected_kb == 0.0


# -- bad input: typed errors naming the sensor (or vehicle) and the cause --

def test_a_sensor_inside_an_obstacle_is_named() -> None:
    pr = _problem([_sensor("S1", 50.0, 0.0), _sensor("well", 100.0, 100.0)],
                  obstacles=(Circle((100.0, 95.0), 10.0),))
    with pytest.raises(CollectionError, match="inside an obstacle") as err:
        validate(pr)
    assert err.value.sensor == "well" and "'well'" in str(err.value)
    assert err.value.field == "sensors[1]"


def test_a_range_at_or_below_zero_is_refused_by_the_farm() -> None:
    with pytest.raises(FarmError, match="range_m") as err:
        _sensor("dead", 0.0, 0.0, range_m=0.0)
    assert err.value.sensor == "dead"


def test_a_sensor_out_of_every_layers_reach_is_named() -> None:
    pr = _problem([_sensor("low", 50.0, 0.0, range_m=9.0)])
    with pytest.raises(CollectionError, match="does not reach") as err:
        plan_collection(pr)
    assert err.value.sensor == "low"


def test_a_sensor_no_battery_can_reach_is_named() -> None:
    pr = _problem([_sensor("near", 50.0, 0.0), _sensor("far", 9000.0, 0.0)], battery_wh=20.0)
    with pytest.raises(CollectionError, match="no vehicle can reach it") as err:
        plan_collection(pr)
    assert err.value.sensor == "far"


def test_a_farm_too_big_for_the_batteries_is_refused() -> None:
    """Each sensor alone fits (600 m out, 30 s of upload, back), all eight do not."""
    sensors = [_sensor(f"S{i}", 600.0 + 10 * i, 0.0, data_kb=600.0) for i in range(8)]
    pr = _problem(sensors, battery_wh=15.0)
    with pytest.raises(CollectionError, match="batteries"):
        plan_collection(pr)


def test_homes_closer_than_the_separation_are_refused() -> None:
    pr = _problem([_sensor("S1", 50.0, 0.0)], homes=((0.0, 0.0), (2.0, 0.0)))
    with pytest.raises(CollectionError, match="separation") as err:
        validate(pr)
    assert err.value.vehicle == 2


def test_collection_problem_from_gps_and_obstacle_specs() -> None:
    from companion.collection import collection_problem
    from companion.planner import ObstacleSpec

    well = _sensor("well", 100.0, 100.0)
    farm = Farm("f", (_sensor("S1", 50.0, 0.0), well))
    home = FRAME.to_geo(0.0, 0.0)
    obstacle = ObstacleSpec("circle", well.lat_deg, well.lon_deg, radius_m=4.0)
    pr = collection_problem(farm, {1: home}, {1: 30.0}, Reserve(wh=5.0), (obstacle,),
                            frame=FRAME)
    assert isinstance(pr.obstacles[0], Circle)
    assert pr.vehicles[0].home_m == pytest.approx([0.0, 0.0], abs=1e-6)
    assert pr.reserve.of(30.0) == 5.0
    with pytest.raises(CollectionError, match="inside an obstacle") as err:
        plan_collection(pr)
    assert err.value.sensor == "well"


def test_a_farm_the_upper_bound_refuses_is_planned_on_the_estimates() -> None:
    """Seed 2 of the benchmark (38 sensors over 2.8 km², 5 vehicles): the centre-to-centre
    upper bound fits no assignment in the batteries; the estimate tier does, and the priced
    plan still leaves every reserve (``check_reserves`` would raise otherwise)."""
    from companion.planning.collection.random_farms import random_problem

    _, pr = random_problem(2)
    plan = plan_collection(pr)
    assert plan.routing.capacity == "estimate"
    assert sorted(j for order in plan.routing.order for j in order) == list(range(38))
    assert all(v.reserve_left_wh >= v.reserve_wh for v in plan.vehicles)
