"""`ecoswarm bench plan`: planner solve times and costs against the issue goals (medians).

Sections: OPTACC on the thesis scene at δt = 1, 0.5, 0.2 s (goal: proven optimal, ≤ 1 s at
0.2 s); IRRTOPT* for one vehicle and for two with obstacles (goal ≤ 100 ms, cost within 10 % of
the OPTACC optimum of the same scene); planning time against formation size N = 2, 4, 10; the
minimum-snap benchmark of ``bench_polynomial`` (another module, skipped if missing); issue 12
(``bench_clearance``): eq. 7.8 (``clearance: "samples"``) against a plain big-M model at δt 0.2 s
(goal ≤ 0.30×), and every planner's cost against OPTACC on seeded random scenes, both clearance
semantics, each returned trajectory checked on a fine grid.
Wall times include model building; IRRTOPT* times are medians of warm runs (the first, cold
run also compiles the cvxpy problems once per process and is printed separately).
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from companion.planning.errors import PlanningError
from companion.planning.formation import formation_scenario, with_options
from companion.planning.registry import load_scenario, plan_scenario, with_planner
from companion.planning.scenario import Scenario

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
THESIS_FILES = {1.0: "thesis_fig7_1_dt1.json", 0.5: "thesis_fig7_1_dt0_5.json",
                0.2: "thesis_fig7_1_dt0_2.json"}


_CPU: list[float] = []  # CPU seconds of the runs of the last _runs call


def _runs(sc: Scenario, n: int):
    """Plan ``n`` times; returns (results, wall times) or raises the planner's error. The CPU
    times (process, all threads) go to ``_CPU``: unlike wall time they barely change when
    other jobs share the machine."""
    out, times = [], []
    _CPU.clear()
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        out.append(plan_scenario(sc))
        times.append(time.perf_counter() - t0)
        _CPU.append(time.process_time() - c0)
    return out, times


def _fmt_gap(g) -> str:
    return "-" if g is None else f"{g:.1e}"


def bench_optacc(runs: int) -> dict[float, float]:
    """OPTACC on the thesis scene; returns the optimal cost per δt."""
    print("OPTACC, thesis fig. 7.1 scene (box (2,5)-(3,6), T = 7 s, v_max = a_max = 2), "
          f"median of {runs} runs")
    print(f"{'dt s':>5} {'status':>8} {'gap':>8} {'median s':>9} {'max s':>7} {'cpu s':>6} "
          f"{'cost':>9} {'binaries':>8}  goal")
    costs = {}
    for dt, name in THESIS_FILES.items():
        sc = load_scenario(EXAMPLES / name)
        res, times = _runs(sc, runs)
        r = res[-1]
        costs[dt] = r.cost
        goal = ("≤ 1 s " + ("met" if statistics.median(times) <= 1.0 else "MISSED")
                if dt == 0.2 else "")
        print(f"{dt:>5} {r.status:>8} {_fmt_gap(r.gap):>8} {statistics.median(times):>9.3f} "
              f"{max(times):>7.3f} {statistics.median(_CPU):>6.3f} {r.cost:>9.4f} "
              f"{r.info['binaries']:>8}  {goal}")
    print("thesis: prints no numeric cost or solve time for fig. 7.1 (only the trajectories), "
          "so the cost column cannot be compared with a printed figure. These files use "
          "clearance: continuous (the whole motion keeps 0.25 m; status 'feasible' with the "
          "proven bound's gap unless proven); eq. 7.8 itself is the next section.")
    return costs


def _irrt_row(label: str, sc: Scenario, runs: int, ref_cost: float | None,
              proven: bool = True) -> None:
    try:
        cold, cold_t = _runs(sc, 1)
        res, times = _runs(sc, runs)
    except PlanningError as exc:
        print(f"{label:<34} failed: {exc.cause}: {exc.message}")
        return
    costs = [r.cost for r in res]
    med = statistics.median(times)
    ratio = "" if ref_cost is None else f"{statistics.median(costs) / ref_cost:>6.3f}"
    worst = "" if ref_cost is None else f"{max(costs) / ref_cost:>6.3f}"
    print(f"{label:<34} {cold_t[0]:>7.3f} {med:>8.3f} {max(times):>7.3f} "
          f"{statistics.median(_CPU):>6.3f} {statistics.median(costs):>9.4f} {ratio:>7} "
          f"{worst:>7}  "
          f"{'met' if med <= 0.1 else 'MISSED'} (≤ 100 ms)"
          + ("" if proven else "  [ratio vs an unproven OPTACC incumbent]"))


def bench_irrtopt(runs: int, optacc_costs: dict[float, float], reference_limit_s: float) -> None:
    print(f"\nIRRTOPT*, median of {runs} warm runs (OMPL reseeded once per process, so every "
          "run samples differently); ratio = cost / OPTACC optimum of the same scene")
    print(f"{'case':<34} {'cold s':>7} {'median s':>8} {'max s':>7} {'cpu s':>6} {'cost':>9} "
          f"{'ratio':>7} {'worst':>7}  goal")
    for dt in (1.0, 0.5):
        sc = load_scenario(EXAMPLES / THESIS_FILES[dt])
        for planner in ("irrtoptacc", "irrtoptdacc", "irrtoptddacc"):
            ref = optacc_costs.get(dt) if planner == "irrtoptacc" else None
            _irrt_row(f"1 UAV thesis dt={dt} {planner}", with_planner(sc, planner), runs, ref)
    for label, sc in (("2 UAV formation+obstacles dt=0.5",
                       formation_scenario(2, "optacc", obstacles=True)),
                      ("2 UAV fig7.5 file dt=0.5",
                       with_planner(load_scenario(
                           EXAMPLES / "thesis_fig7_5_two_uavs_obstacles.json"), "optacc"))):
        ref, proven = _optacc_reference(sc, reference_limit_s)
        _irrt_row(label, with_planner(sc, "irrtoptacc"), runs, ref, proven)


def _optacc_reference(sc: Scenario, limit_s: float) -> tuple[float | None, bool]:
    try:
        r = plan_scenario(with_options(replace(sc, planner="optacc"), time_limit_s=limit_s))
    except PlanningError as exc:
        print(f"  (OPTACC reference failed: {exc.cause})")
        return None, False
    print(f"  (OPTACC reference of {sc.name or 'scene'}: {r.status}, gap {_fmt_gap(r.gap)}, "
          f"{r.solve_time_s:.2f} s, cost {r.cost:.4f})")
    return r.cost, r.status == "optimal"


def bench_formation(runs: int, optacc_limit_s: float, sizes: list[int]) -> None:
    print(f"\nPlanning time against formation size (2D, line of N 2 m apart to y = 12 m, box + "
          f"circle, δt = 0.5 s, T = 10 s, separation 1 m); OPTACC limited to {optacc_limit_s} s")
    print(f"{'N':>3} {'IRRTOPTACC cold s':>17} {'median s':>8} {'cpu s':>6} {'cost':>9} "
          f"{'min sep m':>9}  "
          f"{'OPTACC status':>13} {'gap':>8} {'time s':>7} {'cost':>9} {'binaries':>8}")
    for n in sizes:
        sc = formation_scenario(n, "irrtoptacc", obstacles=True)
        try:
            cold, cold_t = _runs(sc, 1)
            res, times = _runs(sc, runs)
            irrt = (f"{cold_t[0]:>17.3f} {statistics.median(times):>8.3f} "
                    f"{statistics.median(_CPU):>6.3f} "
                    f"{statistics.median(r.cost for r in res):>9.3f} "
                    f"{min(r.min_separation_m for r in res):>9.3f}")
        except PlanningError as exc:
            irrt = f"{'failed: ' + exc.cause:>54}"
        try:
            t0 = time.perf_counter()
            o = plan_scenario(with_options(replace(sc, planner="optacc"),
                                           time_limit_s=optacc_limit_s))
            opt = (f"{o.status:>13} {_fmt_gap(o.gap):>8} {time.perf_counter() - t0:>7.2f} "
                   f"{o.cost:>9.3f} {o.info['binaries']:>8}"
                   + ("  (warm start returned)" if o.info.get("from_warm_start") else ""))
        except PlanningError as exc:
            opt = f"{exc.cause:>13}"
        print(f"{n:>3} {irrt}  {opt}")


def survey_waypoints(count: int, length_m: float = 80.0, spacing_m: float = 15.0) -> np.ndarray:
    """A zig-zag survey of ``count`` waypoints (rows of ``length_m``, ``spacing_m`` apart), ENU
    at 10 m."""
    rows = []
    for r in range(count // 2):
        xs = (0.0, length_m) if r % 2 == 0 else (length_m, 0.0)
        rows += [(xs[0], r * spacing_m, 10.0), (xs[1], r * spacing_m, 10.0)]
    return np.array(rows)


def bench_minenergy(runs: int) -> None:
    """minenergy solve time (median, wall and CPU) for surveys of 10 and 50 waypoints, from
    the ground and landing (goal: <= 1 s and <= 5 s)."""
    from companion.planning.minenergy import EnergyLimits, plan_min_energy

    print(f"\nminenergy, zig-zag surveys from the ground to a landing, v_max 15, a_max 4, median "
          f"of {runs}")
    print(f"{'waypoints':>9} {'median s':>8} {'cpu s':>6} {'goal s':>6} {'energy Wh':>9} "
          f"{'flight s':>8}  method")
    for count, goal in ((10, 1.0), (50, 5.0)):
        w = survey_waypoints(count)
        walls, cpus = [], []
        for _ in range(runs):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = plan_min_energy(w, EnergyLimits(15.0, 4.0), home_enu_m=np.zeros(3),
                                   finish="land")
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        print(f"{count:>9} {statistics.median(walls):>8.3f} {statistics.median(cpus):>6.3f} "
              f"{goal:>6.1f} {plan.total_energy_wh:>9.3f} {plan.duration_s:>8.1f}  "
              f"{plan.method}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ecoswarm bench plan", description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5, help="runs per median (default 5)")
    p.add_argument("--optacc-limit", type=float, default=30.0,
                   help="SCIP time limit of the OPTACC formation runs, s (default 30)")
    p.add_argument("--reference-limit", type=float, default=120.0,
                   help="SCIP time limit of the OPTACC references of the IRRTOPT* cost ratios")
    p.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 10])
    p.add_argument("--skip", nargs="*", default=[],
                   choices=["optacc", "irrtopt", "formation", "minsnap", "minenergy", "eq78",
                            "random"])
    p.add_argument("--random-scenes", type=int, default=50, help="seeded random scenes (50)")
    p.add_argument("--random-dt", type=float, default=1.0, help="δt of the random scenes, s")
    p.add_argument("--random-limit", type=float, default=10.0,
                   help="SCIP time limit per OPTACC solve on the random scenes, s (default 10)")
    args = p.parse_args(argv)
    from companion.planning.bench_clearance import bench_eq_7_8, bench_random

    costs = bench_optacc(args.runs) if "optacc" not in args.skip else {}
    if "eq78" not in args.skip:
        bench_eq_7_8(args.runs)
    if "irrtopt" not in args.skip:
        bench_irrtopt(args.runs, costs, args.reference_limit)
    if "random" not in args.skip:
        bench_random(args.random_scenes, args.random_dt, args.random_limit)
    if "formation" not in args.skip:
        bench_formation(args.runs, args.optacc_limit, args.sizes)
    if "minenergy" not in args.skip:
        bench_minenergy(args.runs)
    if "minsnap" not in args.skip:
        print()
        try:
            from companion.planning.bench_polynomial import bench_min_snap
        except ImportError as exc:
            print(f"minimum-snap benchmark skipped: {exc}")
        else:
            bench_min_snap()
    return 0
