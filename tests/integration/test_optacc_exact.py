"""OPTACC against independent models written here (issue 12 must-show), on the thesis scene of
fig. 7.1 (box (2,5)-(3,6), start (0,0), goal (5,10), T = 7 s, v_max = a_max = 2).

- ``clearance: "samples"`` is eq. 7.8 itself: a plain big-M MIQP (M = 25, four binaries per
  sample, at least one face holds, exact norms) solved by SCIP must give the same optimum
  within 0.1 % at δt = 1, 0.5 and 0.2 s, with the thesis's margin v_max·δt·sin(π/4)/2.
- ``clearance: "continuous"``: the cost is within 1 % of a lower bound from a relaxation
  written here: 8 points per step (dense clearance checks) outside a polygon inscribed in the
  box's 0.25 m neighbourhood (4 chords per rounded corner), and the trajectory keeps 0.25 m on
  a 60-point-per-step grid.

Integration tier: the δt 0.2 reference and the relaxation take tens of seconds of SCIP.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

from companion.planning.formation import with_options
from companion.planning.geometry import point_distances
from companion.planning.registry import load_scenario, plan_scenario
from companion.planning.scip import quiet_stderr, solve_scip

pytestmark = pytest.mark.integration
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FILES = {1.0: "thesis_fig7_1_dt1.json", 0.5: "thesis_fig7_1_dt0_5.json",
         0.2: "thesis_fig7_1_dt0_2.json"}
LO, HI = np.array([2.0, 5.0]), np.array([3.0, 6.0])
START, GOAL, T = np.zeros(2), np.array([5.0, 10.0]), 7.0


def _dynamics(n: int, dt: float):
    r, v, u = cp.Variable((n + 1, 2)), cp.Variable((n + 1, 2)), cp.Variable((n, 2))
    cons = [r[0] == START, v[0] == 0, r[n] == GOAL, v[n] == 0,
            r[1:] == r[:-1] + dt * v[:-1] + dt * dt / 2 * u, v[1:] == v[:-1] + dt * u,
            cp.norm(v, 2, axis=1) <= 2.0, cp.norm(u, 2, axis=1) <= 2.0]
    return r, v, u, cons


def _solve(prob: cp.Problem, limit_s: float) -> tuple[str, float]:
    with quiet_stderr():
        model = solve_scip(prob, {"limits/gap": 1e-5, "limits/time": limit_s})
    return model.getStatus(), float(model.getObjVal())


def plain_eq_7_8(dt: float, limit_s: float = 300.0) -> float:
    """Eq. 7.8 as printed, with M = 25 instead of 10⁶ (the arena is 12 m across)."""
    n, margin, big_m = int(round(T / dt)), 2.0 * dt * np.sin(np.pi / 4) / 2.0, 25.0
    r, v, u, cons = _dynamics(n, dt)
    b = cp.Variable((n + 1, 4), boolean=True)
    x, y = r[:, 0], r[:, 1]
    cons += [x - LO[0] <= big_m * b[:, 0] - margin, y - LO[1] <= big_m * b[:, 1] - margin,
             HI[0] - x <= big_m * b[:, 2] - margin, HI[1] - y <= big_m * b[:, 3] - margin,
             cp.sum(b, axis=1) <= 3]
    status, value = _solve(cp.Problem(cp.Minimize(cp.sum_squares(u)), cons), limit_s)
    assert status in ("optimal", "gaplimit")
    return value


def dense_check_bound(dt: float, d: float, checks: int = 8, chords: int = 4,
                      limit_s: float = 300.0) -> float:
    """min Σ‖u‖² with only ``checks`` points per step required outside the polygon inscribed in
    the d-neighbourhood of the box (4 faces at d, ``chords`` chords per rounded corner): every
    continuous-safe trajectory satisfies it, so its optimum (SCIP's dual bound) is a lower
    bound on the continuous optimum."""
    n = int(round(T / dt))
    r, v, u, cons = _dynamics(n, dt)
    normals, offsets = [], []
    for k_axis in range(2):  # faces
        for sgn in (-1.0, 1.0):
            e = np.zeros(2)
            e[k_axis] = sgn
            normals.append(e)
            offsets.append((sgn * (HI if sgn > 0 else LO))[k_axis] + d)
    half = np.pi / 4 / chords
    for corner in ((HI[0], HI[1]), (LO[0], HI[1]), (LO[0], LO[1]), (HI[0], LO[1])):
        q = {(HI[0], HI[1]): 0, (LO[0], HI[1]): 1, (LO[0], LO[1]): 2, (HI[0], LO[1]): 3}[corner]
        for j in range(chords):
            a = np.pi / 2 * q + (2 * j + 1) * half
            nv = np.array([np.cos(a), np.sin(a)])
            normals.append(nv)
            offsets.append(float(nv @ np.array(corner)) + d * np.cos(half))
    nrm, off = np.array(normals), np.array(offsets)
    big_m = 40.0
    pts = [r[:-1] + tau * v[:-1] + tau * tau / 2 * u
           for tau in dt * np.arange(checks) / checks]
    for p in pts:
        z = cp.Variable((n, len(off)), boolean=True)
        cons += [p @ nrm.T >= off[None, :] - big_m * (1 - z), cp.sum(z, axis=1) >= 1]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(u)), cons)
    with quiet_stderr():
        model = solve_scip(prob, {"limits/gap": 1e-5, "limits/time": limit_s})
    return float(model.getDualbound())


@pytest.mark.parametrize("dt", [1.0, 0.5, 0.2])
def test_samples_mode_is_the_optimum_of_eq_7_8(dt):
    sc = load_scenario(EXAMPLES / FILES[dt])
    sc = with_options(replace(sc, clearance="samples",
                              safety_distance_m=2.0 * dt * np.sin(np.pi / 4) / 2.0),
                      time_limit_s=300.0)
    res = plan_scenario(sc)
    assert res.status == "optimal" and res.clearance == "samples"
    ref = plain_eq_7_8(dt)
    assert res.cost == pytest.approx(ref, rel=1e-3)
    assert res.bound is not None and res.bound <= ref * (1 + 1e-4)
    assert res.min_sample_clearance_m >= sc.safety_distance_m - 1e-5


def test_continuous_mode_is_within_one_percent_of_a_dense_check_bound():
    """At δt 1 (the bound's MIQP at δt 0.5 takes SCIP minutes; measured there: 10.93 against
    10.8785, 0.5 %); at δt 1: 5.8127 against 5.7855, 0.47 %."""
    sc = with_options(load_scenario(EXAMPLES / FILES[1.0]), time_limit_s=120.0)
    res = plan_scenario(sc)
    bound = dense_check_bound(1.0, sc.safety_distance_m)
    assert bound <= res.cost
    assert res.cost <= 1.01 * bound
    assert res.status in ("optimal", "feasible")
    if res.status == "feasible":  # not proven: the bound and the gap are reported
        assert res.bound is not None and res.bound <= res.cost and res.gap > 0
    tr = res.vehicles[0]
    box = sc.obstacles[0]
    tau = np.linspace(0.0, sc.dt_s, 61)[:, None]
    for k in range(len(tr.t_s) - 1):  # the exact held-acceleration motion, finely
        r, v, a = tr.position_m[k], tr.velocity_m_s[k], tr.acceleration_m_s2[k]
        assert point_distances(box, r + v * tau + 0.5 * a * tau ** 2).min() \
            >= sc.safety_distance_m - 1e-5
    assert res.min_clearance_m >= sc.safety_distance_m - 1e-5
