"""`ecoswarm bench plan` sections of issue 12: eq. 7.8 against a plain big-M model, and every
planner's cost against the OPTACC optimum on seeded random scenes, both clearance semantics.

- ``bench_eq_7_8``: the thesis scene at δt 0.2 s with ``clearance: "samples"`` and the thesis's
  margin v_max·δt·sin(π/4)/2; OPTACC's solve time (model building included) against a plain
  tight big-M model of eq. 7.8 (M = 25 m, four binaries per sample, exact norms, SCIP), solved
  alternately in the same run (goal ≤ 0.30×).
- ``bench_random``: ``random_scenes.random_scene`` seeds; each planner's cost over the OPTACC
  cost of the same scene and semantics (proven in ``samples``; in ``continuous`` OPTACC reports
  a bound and a gap, printed), and every returned trajectory checked on a fine grid
  (``FINE_POINTS`` per step of the exact held-acceleration motion, or the planner's dense
  samples) against its semantics.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import cvxpy as cp
import numpy as np

from companion.planning.errors import PlanningError
from companion.planning.formation import with_options
from companion.planning.geometry import face_clearance, point_distances
from companion.planning.random_scenes import IRRT_ITERATIONS, random_scene
from companion.planning.registry import load_scenario, plan_scenario
from companion.planning.reproduce_ch7 import thesis_eq_7_8
from companion.planning.scenario import Options, Scenario
from companion.planning.scip import quiet_stderr, solve_scip

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FINE_POINTS = 24  # fine-grid points per δt step of the clearance check


def plain_big_m(sc: Scenario, big_m: float = 25.0) -> cp.Problem:
    """Eq. 7.8 as printed for one vehicle and boxes, with M = ``big_m``: every sample r_0..r_N
    has four binaries per box, at least one face (grown by the safety distance) holds. (SCIP's
    time on it depends on the order of rows and binaries: the printed order took 2.8 s, faces
    interleaved per axis over r_1..r_N-1 80 s, same optimum, in one measurement.)"""
    n, dt, dim = sc.n_steps, sc.dt_s, sc.dim
    spec = sc.vehicles[0]
    r, v, u = cp.Variable((n + 1, dim)), cp.Variable((n + 1, dim)), cp.Variable((n, dim))
    cons = [r[0] == spec.start, v[0] == 0, r[n] == spec.goal, v[n] == 0,
            r[1:] == r[:-1] + dt * v[:-1] + dt * dt / 2 * u, v[1:] == v[:-1] + dt * u,
            cp.norm(v, 2, axis=1) <= sc.limits.v_max_m_s,
            cp.norm(u, 2, axis=1) <= sc.limits.a_max_m_s2]
    d = sc.safety_distance_m
    for o in sc.obstacles:  # as printed: every t, faces in the order x_min, y_min, x_max, y_max
        lo, hi = o.bounds()
        b = cp.Variable((n + 1, 2 * dim), boolean=True)
        cons += [r[:, ax] - lo[ax] <= big_m * b[:, ax] - d for ax in range(dim)]
        cons += [hi[ax] - r[:, ax] <= big_m * b[:, dim + ax] - d for ax in range(dim)]
        cons.append(cp.sum(b, axis=1) <= 2 * dim - 1)
    return cp.Problem(cp.Minimize(cp.sum_squares(u)), cons)


def _time_plain(sc: Scenario) -> tuple[float, float, str]:
    t0 = time.perf_counter()
    prob = plain_big_m(sc)
    with quiet_stderr():
        model = solve_scip(prob, {"limits/gap": float(sc.options.mip_gap),
                                  "limits/time": float(sc.options.time_limit_s)})
    return time.perf_counter() - t0, float(model.getObjVal()), model.getStatus()


def bench_eq_7_8(runs: int) -> None:
    sc = with_options(thesis_eq_7_8(load_scenario(EXAMPLES / "thesis_fig7_1_dt0_2.json")),
                      time_limit_s=300.0)
    print(f"\nEq. 7.8 (clearance: samples, margin {sc.safety_distance_m:.4f} m), thesis scene "
          f"δt = 0.2 s: OPTACC against a plain big-M model (M = 25, exact norms, SCIP), "
          f"alternating, median of {runs}")
    ours, plain, costs = [], [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        res = plan_scenario(sc)
        ours.append(time.perf_counter() - t0)
        t, value, status = _time_plain(sc)
        plain.append(t)
        costs.append((res.cost, res.status, value, status))
    mo, mp = statistics.median(ours), statistics.median(plain)
    c = costs[-1]
    print(f"{'model':<22} {'median s':>9} {'min s':>7} {'cost':>10} status")
    print(f"{'OPTACC samples':<22} {mo:>9.3f} {min(ours):>7.3f} {c[0]:>10.4f} {c[1]}")
    print(f"{'plain big-M M=25':<22} {mp:>9.3f} {min(plain):>7.3f} {c[2]:>10.4f} {c[3]}")
    print(f"ratio {mo / mp:.3f}×  goal ≤ 0.30×: {'met' if mo / mp <= 0.30 else 'MISSED'}; "
          f"costs agree to {abs(c[0] - c[2]) / c[2]:.1e}")


def fine_clearance(res, sc: Scenario) -> tuple[float, float]:
    """(smallest distance of the motion to an obstacle on a fine grid, smallest face clearance
    of the δt samples), m, over every vehicle of ``res``."""
    path_min = sample_min = np.inf
    tau = np.linspace(0.0, sc.dt_s, FINE_POINTS + 1)[:, None]
    for tr in res.vehicles:
        if tr.held_acceleration:
            pts = np.vstack([tr.position_m[k] + tr.velocity_m_s[k] * tau
                             + 0.5 * tr.acceleration_m_s2[k] * tau ** 2
                             for k in range(len(tr.t_s) - 1)])
        else:
            pts = tr.dense_position_m
        for o in sc.obstacles:
            path_min = min(path_min, float(np.min(point_distances(o, pts))))
            sample_min = min(sample_min, float(np.min(face_clearance(o, tr.position_m))))
    return path_min, sample_min


def keeps_clearance(res, sc: Scenario, tol_m: float = 1e-4) -> bool:
    path_min, sample_min = fine_clearance(res, sc)
    got = path_min if sc.clearance == "continuous" else sample_min
    return got >= sc.safety_distance_m - tol_m


RANDOM_PLANNERS = ("irrtoptacc", "irrtoptdacc", "minenergy", "minacc", "minsnap")


def run_random(n_scenes: int, dt_s: float, clearance: str, limit_s: float,
               planners: tuple[str, ...] = RANDOM_PLANNERS) -> dict:
    """Plan every seeded scene with OPTACC and ``planners``; per planner the cost ratios to
    OPTACC (OPTACC-family costs only), failures by cause and fine-grid clearance misses."""
    out: dict = {p: {"ratios": [], "fail": Counter(), "miss": 0, "ok": 0, "ms": []}
                 for p in ("optacc", *planners)}
    for seed in range(n_scenes):
        ref = None
        for p in ("optacc", *planners):
            sc = random_scene(seed, dt_s=dt_s, clearance=clearance, planner=p,
                              options=Options(time_limit_s=limit_s,
                                              irrt_iterations=IRRT_ITERATIONS))
            row = out[p]
            t0 = time.perf_counter()
            try:
                res = plan_scenario(sc)
            except PlanningError as exc:
                row["fail"][exc.cause] += 1
                continue
            row["ms"].append(1e3 * (time.perf_counter() - t0))
            row["ok"] += 1
            row["miss"] += 0 if keeps_clearance(res, sc) else 1
            if p == "optacc":
                ref = res
                row.setdefault("gaps", []).append(res.gap)
            elif ref is not None and p.startswith("irrtopt"):
                row["ratios"].append(res.cost / ref.cost if p == "irrtoptacc" else
                                     res.info["objective"] / _ref_objective(sc, p, ref))
    return out


_REF_CACHE: dict = {}


def _ref_objective(sc: Scenario, planner: str, ref) -> float:
    """The OPT* optimum of the same variant (optdacc for irrtoptdacc, ...) for ``sc``."""
    key = (sc.name, sc.clearance, sc.dt_s, planner)
    if key not in _REF_CACHE:
        _REF_CACHE[key] = plan_scenario(replace(sc, planner=planner.removeprefix("irrt")))
    return float(_REF_CACHE[key].info["objective"])


def bench_random(n_scenes: int, dt_s: float, limit_s: float) -> None:
    print(f"\nRandom scenes (seeds 0..{n_scenes - 1}, 2D, 1–6 boxes and circles, safety 0.35 m, "
          f"δt = {dt_s} s, T = 9 s, SCIP limit {limit_s} s): cost / OPT* cost of the same "
          f"scene, variant and semantics; fine-grid check ({FINE_POINTS} points per step)")
    print(f"{'clearance':<11} {'planner':<12} {'ok':>4} {'failed (cause: n)':<34} "
          f"{'median':>7} {'p90':>7} {'max':>7} {'median ms':>9} {'clear miss':>10}")
    for clearance in ("samples", "continuous"):
        table = run_random(n_scenes, dt_s, clearance, limit_s)
        for p, row in table.items():
            rat = row["ratios"]
            fails = ", ".join(f"{k}: {v}" for k, v in row["fail"].items()) or "-"
            stats = (f"{statistics.median(rat):>7.3f} {np.percentile(rat, 90):>7.3f} "
                     f"{max(rat):>7.3f}") if rat else f"{'-':>7} {'-':>7} {'-':>7}"
            ms = statistics.median(row["ms"]) if row["ms"] else float("nan")
            print(f"{clearance:<11} {p:<12} {row['ok']:>4} {fails:<34} {stats} {ms:>9.1f} "
                  f"{row['miss']:>10}")
            if p == "optacc":
                gaps = [g for g in row.get("gaps", []) if g is not None]
                proven = sum(1 for g in gaps if g <= 1e-4)
                print(f"{'':<11} {'':<12} OPTACC proven optimal on {proven}/{row['ok']}; "
                      f"median gap {statistics.median(gaps) if gaps else float('nan'):.2%}")
