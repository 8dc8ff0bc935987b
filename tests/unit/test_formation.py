"""Formations: separation between vehicles held continuously, OPTACC and IRRTOPT*."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.planning.formation import formation_scenario, plan_irrtopt
from companion.planning.milp import plan_optacc
from companion.planning.registry import load_scenario, with_planner

pytestmark = pytest.mark.unit
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _min_distance(res, substeps=40):
    """Closest approach of all pairs, on the exact held-acceleration motion, finely sampled."""
    dt = res.vehicles[0].t_s[1] - res.vehicles[0].t_s[0]
    tau = np.linspace(0, dt, substeps)[None, :, None]
    paths = []
    for tr in res.vehicles:
        r, v, a = (x[:-1, None, :] for x in (tr.position_m, tr.velocity_m_s,
                                              tr.acceleration_m_s2))
        paths.append((r + v * tau + 0.5 * a * tau ** 2).reshape(-1, r.shape[-1]))
    return min(np.min(np.linalg.norm(paths[i] - paths[j], axis=1))
               for i in range(len(paths)) for j in range(i + 1, len(paths)))


def test_two_crossing_vehicles_keep_separation_in_both_families():
    sc = load_scenario(EXAMPLES / "thesis_fig7_4_two_uavs.json")
    sc = replace(sc, dt_s=1.0)
    opt = plan_optacc(sc)
    irrt = plan_irrtopt(with_planner(sc, "irrtoptacc"))
    for res in (opt, irrt):
        assert _min_distance(res) >= sc.separation_m - 1e-4
    assert opt.status == "optimal"
    assert irrt.cost <= 1.10 * opt.cost


def test_four_vehicles_with_obstacles_irrtopt():
    sc = formation_scenario(4, "irrtoptacc", obstacles=True)
    res = plan_irrtopt(sc)
    assert _min_distance(res) >= sc.separation_m - 1e-4
    assert res.min_clearance_m >= sc.safety_distance_m - 1e-3
    for tr, spec in zip(res.vehicles, sc.vehicles, strict=True):
        assert np.allclose(tr.position_m[-1], spec.goal, atol=1e-5)


def test_optacc_formation_respects_its_time_limit():
    """SCIP gets what is left of ``time_limit_s`` and stops there: the result says so (SCIP's
    status, its own solving time within the limit, "feasible" rather than "optimal" when it
    stopped on time) or the timeout names the limit. The wall clock only gets a generous bound
    (4× the limit): the machine is shared, model building and the warm start are not SCIP's."""
    import time

    from companion.planning.errors import SolverTimeout
    from companion.planning.formation import with_options

    limit = 2.0
    sc = with_options(formation_scenario(4, "optacc", obstacles=True), time_limit_s=limit)
    t0 = time.perf_counter()
    try:
        res = plan_optacc(sc)
    except SolverTimeout as exc:
        assert exc.field == "options.time_limit_s"
    else:
        assert res.info["scip_status"] in ("timelimit", "optimal", "gaplimit"), res.info
        assert res.info["scip_solve_time_s"] <= 1.1 * limit, res.info
        if res.info["scip_status"] == "timelimit":
            assert res.status == "feasible"
        assert _min_distance(res) >= sc.separation_m - 1e-4
    assert time.perf_counter() - t0 < 4 * limit
