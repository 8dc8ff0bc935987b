"""Corridor problem of IRRTOPT* (eq. 7.9): closed form, corridor bounds, parameter re-use."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from companion.planning import corridor
from companion.planning.corridor import get_problem, solve_corridor
from companion.planning.formation import plan_irrtopt
from companion.planning.milp import plan_optacc
from companion.planning.registry import load_scenario, with_planner

pytestmark = pytest.mark.unit
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _closed_form_cost(start, goal, n, dt):
    """min Σ‖u‖² of the rest-to-rest discrete double integrator: u = Gᵀ(GGᵀ)⁻¹b per axis."""
    c = dt * dt / 2 + dt * dt * (n - 1 - np.arange(n))
    g = np.vstack([c, dt * np.ones(n)])
    return sum(float(np.array([e - s, 0.0]) @ np.linalg.solve(g @ g.T, np.array([e - s, 0.0])))
               for s, e in zip(start, goal, strict=True))


def _line_ref(start, goal, n):
    """Rest-to-rest reference along the line (smoothstep arc length: uniform spacing is not
    compatible with starting at rest)."""
    tau = np.linspace(0, 1, n + 1)[:, None]
    s = 3 * tau ** 2 - 2 * tau ** 3
    return np.asarray(start) + s * (np.asarray(goal) - np.asarray(start))


def test_wide_corridor_without_obstacles_gives_the_closed_form():
    n, dt = 10, 0.5
    ref = _line_ref([0, 0], [3, 4], n)
    rad = np.full(n, 100.0)
    r, v, u, status, obj = solve_corridor([ref], [np.full(n + 1, 100.0)], [rad], dt, 50, 50,
                                          "optacc")
    assert status == "optimal"
    assert np.sum(u[0] ** 2) == pytest.approx(_closed_form_cost([0, 0], [3, 4], n, dt), rel=1e-5)


def test_corridor_bounds_hold_and_parameters_are_reused():
    n, dt = 14, 0.5
    line = _line_ref([0, 0], [6, 2], n)
    bump = np.zeros_like(line)
    bump[:, 1] = 0.8 * np.sin(np.linspace(0, np.pi, n + 1))
    ref = line + bump
    rad = np.full(n, 0.3)
    pts = np.minimum(np.append(rad, np.inf), np.insert(rad, 0, np.inf))
    before = dict(corridor._CACHE)
    r, v, u, status, _ = solve_corridor([ref], [pts], [rad], dt, 2.0, 2.0, "optacc")
    assert np.all(np.linalg.norm(r[0] - ref, axis=1) <= 0.3 + 1e-6)
    mid = 0.5 * (ref[:-1] + ref[1:])
    assert np.all(np.linalg.norm(r[0][:-1] + dt / 2 * v[0][:-1] - mid, axis=1) <= 0.3 + 1e-6)
    prob = get_problem(n, 2, dt, "optacc")
    assert len(corridor._CACHE) <= len(before) + 1
    t0 = time.perf_counter()
    ref2 = line - bump
    r2, *_ = solve_corridor([ref2], [pts], [rad], dt, 2.0, 2.0, "optacc")
    assert get_problem(n, 2, dt, "optacc") is prob  # same assembled conic data
    assert time.perf_counter() - t0 < 0.5
    assert r2[0][n // 2, 1] < line[n // 2, 1] < r[0][n // 2, 1]


def test_irrtoptacc_cost_within_ten_percent_of_optacc_on_the_thesis_scene():
    sc = load_scenario(EXAMPLES / "thesis_fig7_1_dt0_5.json")
    opt = plan_optacc(sc)
    irrt = plan_irrtopt(with_planner(sc, "irrtoptacc"))
    assert irrt.cost <= 1.10 * opt.cost
    assert irrt.min_clearance_m >= sc.safety_distance_m - 1e-6


def test_irrtopt_3d_scene_keeps_the_safety_distance_between_samples():
    from companion.planning.geometry import point_distance

    sc = with_planner(load_scenario(EXAMPLES / "scene3d_box_cylinder.json"), "irrtoptacc")
    res = plan_irrtopt(sc)
    tr = res.vehicles[0]
    for k in range(len(tr.t_s) - 1):
        r, v, a = tr.position_m[k], tr.velocity_m_s[k], tr.acceleration_m_s2[k]
        for t in np.linspace(0, sc.dt_s, 30):
            p = r + v * t + 0.5 * a * t * t
            assert min(point_distance(o, p) for o in sc.obstacles) >= sc.safety_distance_m - 1e-6


def test_samples_mode_halfspaces_keep_eq_7_8_and_let_the_motion_cross_a_thin_wall():
    """A thin wall across the straight line, δt 1 s: under ``clearance: "samples"`` eq. 7.8
    lets the motion jump it between samples, and IRRTOPTACC (one face of eq. 7.8 per sample
    and nearby obstacle, the straight line as a candidate) does, as OPTACC does, within 10 %
    of its cost; every sample stays outside the wall grown face by face."""
    from companion.planning.geometry import Box, face_clearance
    from companion.planning.halfspaces import sample_halfspaces
    from companion.planning.sampling import path_free
    from companion.planning.scenario import Limits, Options, Scenario, VehicleSpec

    wall = Box((4.0, -3.0), (4.1, 3.0))
    sc = Scenario("irrtoptacc", 1.0, 9.0, Limits(2.0, 2.0), 0.35, (wall,),
                  (VehicleSpec("uav1", np.array([[0.0, 0.0], [9.0, 0.0]])),), None,
                  Options(irrt_iterations=20), "wall", clearance="samples")
    irrt, opt = plan_irrtopt(sc), plan_optacc(with_planner(sc, "optacc"))
    for res in (irrt, opt):
        tr = res.vehicles[0]
        assert np.all(face_clearance(wall, tr.position_m) >= 0.35 - 1e-5)
        assert not path_free((wall,), tr.dense_position_m, 0.0)  # through the wall, between
    assert irrt.cost <= 1.10 * opt.cost, (irrt.cost, opt.cost)
    # the rows: one per interior sample within reach, the face it lies farthest outside of
    ref = np.column_stack([np.linspace(0.0, 9.0, 10), np.zeros(10)])
    hs = sample_halfspaces((Box((3.65, -3.35), (4.45, 3.35)),), ref, 1.0)
    assert hs.steps.tolist() == [3, 4, 5]
    assert hs.normals_m.tolist() == [[-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]]
    assert hs.offsets_m.tolist() == [-3.65, -3.65, 4.45]
