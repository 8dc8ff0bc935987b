"""Benchmark: minimum-snap planning time per segment (assembly + banded solve).

Prints medians; it never asserts on time (machines differ). Run alone with
``python -m companion.planning.bench_polynomial [--segments 10 100 1000] [--repeats 50]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np

from companion.planning.polynomial import PLANNER_ORDERS, min_derivative_trajectory
from companion.planning.timing import allocate_times_algorithm3, plan_min_derivative

GOAL_US_PER_SEGMENT = 20.0  # at 1000 segments (issue 4, item 1)
BENCH_A_MAX_M_S2 = 1.0
BENCH_V_MAX_M_S = 3.0


def _random_walk_waypoints(segments: int, seed: int) -> np.ndarray:
    """segments + 1 waypoints (x, y, z in m, local frame), steps of a few metres."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(scale=5.0, size=(segments + 1, 3)), axis=0)


def _median_seconds(function, repeats: int) -> float:
    function()  # warm-up: caches, lazy imports
    durations = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        durations.append(time.perf_counter() - start)
    return float(np.median(durations))


def bench_min_snap(
    segments: Sequence[int] = (10, 100, 1000), repeats: int = 50, *, seed: int = 0
) -> list[dict]:
    """Time min-snap planning for each segment count; print a table; return one dict per row.

    ``median_us_per_segment`` times ``min_derivative_trajectory`` (validation, vectorised
    assembly, banded Cholesky, coefficients) with Algorithm-3 times given; it is the figure
    compared with the goal. ``checked_plan_median_us_per_segment`` is informational: the full
    ``plan_min_derivative`` (allocation, solve, limit check on a 0.01 s grid, rescale), whose cost
    grows with flight duration rather than segment count.
    """
    order = PLANNER_ORDERS["minsnap"]
    rows = []
    for count in segments:
        waypoints = _random_walk_waypoints(count, seed)
        times = allocate_times_algorithm3(waypoints, BENCH_A_MAX_M_S2)
        solve = _median_seconds(
            lambda w=waypoints, t=times: min_derivative_trajectory(w, t, order), repeats
        )
        checked = _median_seconds(
            lambda w=waypoints: plan_min_derivative(w, order, BENCH_V_MAX_M_S, BENCH_A_MAX_M_S2),
            max(3, repeats // 10),
        )
        per_segment_us = solve / count * 1e6
        rows.append(
            {
                "segments": count,
                "median_total_ms": solve * 1e3,
                "median_us_per_segment": per_segment_us,
                "goal_us_per_segment": GOAL_US_PER_SEGMENT,
                "passed": per_segment_us <= GOAL_US_PER_SEGMENT,
                "checked_plan_median_us_per_segment": checked / count * 1e6,
            }
        )
    _print_table(rows, repeats)
    return rows


def _print_table(rows: list[dict], repeats: int) -> None:
    print(f"minimum snap (order 4), x/y/z, median of {repeats} runs")
    print(
        f"{'segments':>8}  {'total ms':>9}  {'µs/seg':>8}  {'goal':>6}  {'result':>6}  "
        f"{'plan+check µs/seg':>17}"
    )
    for row in rows:
        print(
            f"{row['segments']:>8}  {row['median_total_ms']:>9.3f}  "
            f"{row['median_us_per_segment']:>8.2f}  {row['goal_us_per_segment']:>6.1f}  "
            f"{'pass' if row['passed'] else 'miss':>6}  "
            f"{row['checked_plan_median_us_per_segment']:>17.1f}"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: run the benchmark and print the table. Returns 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args(argv)
    bench_min_snap(arguments.segments, arguments.repeats, seed=arguments.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
