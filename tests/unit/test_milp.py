"""OPTACC family against independent references: closed form and brute-force enumeration."""

from __future__ import annotations

import itertools
from dataclasses import replace

import cvxpy as cp
import numpy as np
import pytest

from companion.planning.errors import Infeasible
from companion.planning.geometry import halfspaces, point_distance
from companion.planning.milp import plan_optacc
from companion.planning.registry import scenario_from_dict

pytestmark = pytest.mark.unit


def _scene(**kw):
    d = {"planner": "optacc", "dt_s": 1.0, "horizon_s": 4.0,
         "limits": {"v_max_m_s": 2.0, "a_max_m_s2": 2.0}, "safety_distance_m": 0.1,
         "obstacles": [{"kind": "box", "min": [2.2, -0.3], "max": [2.8, 0.3]}],
         "vehicles": [{"id": "a", "start": [0.0, 0.0], "goal": [5.0, 0.0]}],
         "options": {"optacc_substeps": 1}}
    d.update(kw)
    return scenario_from_dict(d)


def _closed_form_cost(start, goal, n, dt):
    """min Σ‖u‖² of the rest-to-rest discrete double integrator: u = Gᵀ(GGᵀ)⁻¹b per axis."""
    c = dt * dt / 2 + dt * dt * (n - 1 - np.arange(n))
    g = np.vstack([c, dt * np.ones(n)])
    cost = 0.0
    for s, e in zip(start, goal, strict=True):
        b = np.array([e - s, 0.0])
        cost += float(b @ np.linalg.solve(g @ g.T, b))
    return cost


def test_obstacle_free_matches_closed_form():
    sc = _scene(obstacles=[], dt_s=0.5, horizon_s=6.0,
                limits={"v_max_m_s": 50.0, "a_max_m_s2": 50.0},
                vehicles=[{"id": "a", "start": [0.0, 0.0], "goal": [3.0, 4.0]}])
    res = plan_optacc(sc)
    assert res.status == "optimal"
    assert res.cost == pytest.approx(_closed_form_cost([0, 0], [3, 4], 12, 0.5), rel=1e-5)


def _brute_force(sc):
    """Enumerate one face of the box grown face by face per sample (4^(N-1) convex problems):
    eq. 7.8, the ``samples`` clearance."""
    n, dt, dim = sc.n_steps, sc.dt_s, sc.dim
    faces = halfspaces(sc.obstacles[0], sc.safety_distance_m)
    r, v, u = cp.Variable((n + 1, dim)), cp.Variable((n + 1, dim)), cp.Variable((n, dim))
    nrm, h = cp.Parameter((n - 1, dim)), cp.Parameter(n - 1)
    spec = sc.vehicles[0]
    cons = [r[0] == spec.start, v[0] == 0, r[n] == spec.goal, v[n] == 0,
            r[1:] == r[:-1] + dt * v[:-1] + dt * dt / 2 * u, v[1:] == v[:-1] + dt * u,
            cp.norm(v, 2, axis=1) <= sc.limits.v_max_m_s,
            cp.norm(u, 2, axis=1) <= sc.limits.a_max_m_s2]
    cons.append(cp.sum(cp.multiply(nrm, r[1:-1]), axis=1) >= h)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(u)), cons)
    best = np.inf
    for combo in itertools.product(range(len(faces)), repeat=n - 1):
        nrm.value = np.array([faces[f][0] for f in combo])
        h.value = np.array([faces[f][1] for f in combo])
        prob.solve(solver=cp.CLARABEL)
        if prob.status == cp.OPTIMAL:
            best = min(best, prob.value)
    return best


def test_optacc_is_the_global_optimum_of_the_enumeration():
    sc = replace(_scene(), clearance="samples")
    res = plan_optacc(sc)
    assert res.status == "optimal" and res.gap <= 1e-4
    assert res.cost == pytest.approx(_brute_force(sc), rel=1e-3)


def test_trajectory_is_safe_between_samples_and_within_limits():
    sc = _scene(dt_s=0.5, horizon_s=5.0, options={})
    res = plan_optacc(sc)
    tr = res.vehicles[0]
    box = sc.obstacles[0]
    tau = np.linspace(0, sc.dt_s, 50)
    for k in range(len(tr.t_s) - 1):  # exact held-acceleration motion, finely
        r, v, a = tr.position_m[k], tr.velocity_m_s[k], tr.acceleration_m_s2[k]
        for t in tau:
            assert point_distance(box, r + v * t + 0.5 * a * t * t) >= sc.safety_distance_m - 1e-6
        nxt = r + v * sc.dt_s + 0.5 * a * sc.dt_s ** 2
        assert np.allclose(nxt, tr.position_m[k + 1], atol=1e-6)
    assert np.linalg.norm(tr.velocity_m_s, axis=1).max() <= 2.0 + 1e-6
    assert np.linalg.norm(tr.acceleration_m_s2, axis=1).max() <= 2.0 + 1e-6
    assert np.allclose(tr.t_s, np.arange(11) * 0.5)


def test_difference_objectives_each_minimise_their_own_cost():
    def diff_cost(u, order):
        up = np.vstack([np.zeros((1, 2)), u, np.zeros((1, 2))])
        w = np.diff(up, n=order, axis=0)
        return float(np.sum(w * w))

    res = {p: plan_optacc(_scene(planner=p, dt_s=0.5, horizon_s=5.0, options={},
                                 clearance="samples"))
           for p in ("optacc", "optdacc", "optddacc")}
    u = {p: r.vehicles[0].acceleration_m_s2[:-1] for p, r in res.items()}
    assert res["optacc"].cost <= res["optdacc"].cost + 1e-6
    assert diff_cost(u["optdacc"], 1) <= diff_cost(u["optacc"], 1) + 1e-6
    assert diff_cost(u["optddacc"], 2) <= diff_cost(u["optdacc"], 2) + 1e-6


def test_too_short_horizon_is_infeasible():
    with pytest.raises(Infeasible) as exc:
        _scene(horizon_s=3.0)  # 5 m needs more than 3 s at v_max = a_max = 2
    assert exc.value.field == "horizon_s"


def test_obstacle_wall_is_infeasible():
    wall = [{"kind": "box", "min": [2.0, -20.0], "max": [2.5, 20.0]}]
    with pytest.raises(Infeasible):
        plan_optacc(_scene(obstacles=wall, options={"time_limit_s": 10}))


def test_3d_cylinder_is_avoided_continuously():
    sc = _scene(dt_s=1.0, horizon_s=5.0, options={},
                obstacles=[{"kind": "cylinder", "center": [2.5, 0.0], "radius_m": 0.3,
                            "z_min_m": 0.0, "z_max_m": 3.0}],
                vehicles=[{"id": "a", "start": [0.0, 0.0, 1.0], "goal": [5.0, 0.0, 1.0]}])
    res = plan_optacc(sc)
    tr = res.vehicles[0]
    cyl = sc.obstacles[0]
    for k in range(len(tr.t_s) - 1):
        r, v, a = tr.position_m[k], tr.velocity_m_s[k], tr.acceleration_m_s2[k]
        for t in np.linspace(0, 1.0, 60):
            assert point_distance(cyl, r + v * t + 0.5 * a * t * t) >= 0.1 - 1e-6
