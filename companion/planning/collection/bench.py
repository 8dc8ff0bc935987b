"""`ecoswarm bench collection`: the collection planner against the nearest-neighbour baseline.

Random seeded farms (``random_farms``: 20-200 sensors over 0.5-5 km², ranges 20-80 m, 1-5
vehicles), each planned (``plan.plan_collection``) and its baseline (``baseline``), both FLOWN
in the in-process SITL in lockstep (``fly.fly_plan``: data collected along the true
trajectory, energy from the SITL battery). Per farm: all collected (yes/no), flown energy and
makespan of the plan and the baseline and their ratios, the solve time; then the medians, and
the planning time of 100 sensors and 5 vehicles (goal ≤ 5 s; issue 13). Goals (issue 13):
median energy and makespan ratios ≤ 0.80. A benchmark, never a timed test.

    ecoswarm bench collection [--farms 20] [--seed 0] [--jobs 1] [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

GOAL_RATIO = 0.80
GOAL_SOLVE_S = 5.0
QUICK = {"sensors": (10, 20), "area_km2": (0.1, 0.3), "vehicles": (1, 2)}


@dataclass(frozen=True, slots=True)
class FarmRow:
    seed: int
    sensors: int
    area_km2: float
    vehicles: int
    solve_s: float
    plan_collected: bool
    base_collected: bool
    plan_energy_wh: float
    base_energy_wh: float
    plan_makespan_s: float
    base_makespan_s: float
    planned_energy_wh: float  # the plan's own estimate, beside the SITL's
    min_separation_m: float | None
    min_reserve_left_wh: float
    reserve_wh: float
    wall_s: float
    failure: str = ""  # the planner's error when it refused the farm

    @property
    def energy_ratio(self) -> float:
        return self.plan_energy_wh / self.base_energy_wh

    @property
    def makespan_ratio(self) -> float:
        return self.plan_makespan_s / self.base_makespan_s


def run_farm(seed: int, quick: bool = False) -> FarmRow:
    from companion.planning.collection.baseline import plan_baseline
    from companion.planning.collection.fly import fly_plan
    from companion.planning.collection.plan import plan_collection
    from companion.planning.collection.random_farms import random_problem
    from companion.planning.errors import PlanningError

    draw, problem = random_problem(seed, **(QUICK if quick else {}))
    base = plan_baseline(problem)
    fb = fly_plan(base)
    try:
        plan = plan_collection(problem)
    except PlanningError as exc:  # a farm the planner refuses counts, as a failure
        nan = float("nan")
        return FarmRow(seed, draw.sensors, draw.area_km2, draw.vehicles, nan, False,
                       fb.all_collected, nan, fb.energy_wh, nan, fb.makespan_s, nan, None,
                       nan, nan, fb.wall_s, f"{exc.cause}: {exc.message}")
    fp = fly_plan(plan)
    return FarmRow(seed, draw.sensors, draw.area_km2, draw.vehicles, plan.solve_time_s,
                   fp.all_collected, fb.all_collected, fp.energy_wh, fb.energy_wh,
                   fp.makespan_s, fb.makespan_s, plan.energy_wh, fp.min_separation_m,
                   min(v.reserve_left_wh for v in fp.vehicles),
                   min(v.reserve_wh for v in fp.vehicles), fp.wall_s + fb.wall_s)


def solve_time_100x5(seeds: range = range(3)) -> list[float]:
    """Planning time (s) of 100 sensors and 5 vehicles over 0.5-5 km² (no flight); a farm
    the planner refuses is +inf (and says why)."""
    from companion.planning.collection.plan import plan_collection
    from companion.planning.collection.random_farms import random_problem
    from companion.planning.errors import PlanningError

    out = []
    for s in seeds:
        _, problem = random_problem(1000 + s, sensors=(100, 100), vehicles=(5, 5))
        try:
            out.append(plan_collection(problem).solve_time_s)
        except PlanningError as exc:
            print(f"planning 100 x 5, seed {1000 + s}: refused: {exc.message}")
            out.append(math.inf)
    return out


def _row_text(r: FarmRow) -> str:
    if r.failure:
        return (f"{r.seed:4d} {r.sensors:4d} {r.area_km2:5.2f} {r.vehicles:2d}  NOT PLANNED "
                f"(baseline {r.base_energy_wh:.1f} Wh, {r.base_makespan_s:.0f} s): {r.failure}")
    sep = "-" if r.min_separation_m is None else f"{r.min_separation_m:5.1f}"
    return (f"{r.seed:4d} {r.sensors:4d} {r.area_km2:5.2f} {r.vehicles:2d}  "
            f"{'yes' if r.plan_collected else 'NO ':>3}/{'yes' if r.base_collected else 'NO '}  "
            f"{r.plan_energy_wh:6.1f} {r.base_energy_wh:6.1f} {r.energy_ratio:5.2f}  "
            f"{r.plan_makespan_s:6.0f} {r.base_makespan_s:6.0f} {r.makespan_ratio:5.2f}  "
            f"{r.solve_s:5.2f}  {sep}  {r.min_reserve_left_wh:5.1f}/{r.reserve_wh:4.1f}  "
            f"{r.wall_s:5.0f}")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="ecoswarm bench collection", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--farms", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="first farm's seed")
    ap.add_argument("--jobs", type=int, default=1, help="farms flown in parallel processes")
    ap.add_argument("--quick", action="store_true", help="3 small farms (10-20 sensors)")
    ap.add_argument("--json", help="write the rows and medians here")
    args = ap.parse_args(argv)
    farms = 3 if args.quick and args.farms == 20 else args.farms
    seeds = list(range(args.seed, args.seed + farms))
    print("seed    n   km²  k  collected  E plan  E base ratio  T plan T base ratio  "
          "solve   sep  reserve left  wall (s)")
    rows = []
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for r in pool.map(run_farm, seeds, [args.quick] * len(seeds)):
                rows.append(r)
                print(_row_text(r), flush=True)
    else:
        for s in seeds:
            rows.append(run_farm(s, args.quick))
            print(_row_text(rows[-1]), flush=True)
    # a farm the planner refused counts against it: ratio +inf (the median sorts it last)
    e = statistics.median(r.energy_ratio if not r.failure else math.inf for r in rows)
    t = statistics.median(r.makespan_ratio if not r.failure else math.inf for r in rows)
    collected = sum(r.plan_collected for r in rows)
    print(f"\nmedian energy ratio {e:.3f}, makespan ratio {t:.3f} (goal ≤ {GOAL_RATIO}); "
          f"all data collected on {collected}/{len(rows)} farms (baseline "
          f"{sum(r.base_collected for r in rows)}/{len(rows)})")
    solve = [] if args.quick else solve_time_100x5()
    if solve:
        print(f"planning 100 sensors x 5 vehicles: median {statistics.median(solve):.2f} s, "
              f"max {max(solve):.2f} s over {len(solve)} farms (goal ≤ {GOAL_SOLVE_S} s)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": [asdict(r) | {"energy_ratio": r.energy_ratio,
                                             "makespan_ratio": r.makespan_ratio} for r in rows],
                       "median_energy_ratio": e, "median_makespan_ratio": t,
                       "solve_100x5_s": solve}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
