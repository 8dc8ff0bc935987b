"""`ecoswarm bench campaign`: campaign throughput on 1 and 2 workers, scheduler overhead per
task, and the cost of a ``fly`` task (SITL-seconds per wall-second).

Every figure goes through ``run_campaign`` (submit with the task key, ``as_completed``,
Parquet batches) on a LocalCluster started first and warmed (each worker has imported the
planners), so cluster start-up is not counted:

- throughput: ``--tasks`` plan tasks (MINACC and MINJERK on random polygons, no obstacles),
  tasks/min with 1 worker and with 2; goal: 2 workers ≥ 1.8× one (the machine's other load
  counts against it: this box is shared);
- overhead: trivial tasks (``runners.noop_task``, same path) on one worker: the wall time per
  extra task (runs of ``--noop`` and 5 × ``--noop`` tasks, the slope: the client's connection
  and the directory's set-up are paid once per campaign, not per task), minus the same slope
  in-process; goal ≤ 5 ms; the fixed cost per campaign is printed beside it;
- fly: one ``fly`` task in-process (``ecoswarm.campaign.fly``), simulated over wall seconds;
  "not available" while that runner is not installed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from ecoswarm.campaign.execute import local_cluster, run_campaign
from ecoswarm.campaign.runners import noop_task, run_task
from ecoswarm.campaign.spec import CampaignSpec, expand, validate_spec

GOAL_SPEEDUP, GOAL_OVERHEAD_MS = 1.8, 5.0


def plan_spec(name: str, repetitions: int) -> CampaignSpec:
    return validate_spec({"name": name, "kind": "plan", "repetitions": repetitions,
                          "seed": 11, "scenario": {"mission": "polygon",
                                                   "length_m": [60.0, 120.0]},
                          "factors": {"planner": ["minacc", "minjerk"]}})


def _throughput(workers: int, tasks: int, root: Path) -> float:
    with local_cluster(workers) as cluster:
        run_campaign(plan_spec(f"warm{workers}", workers), root, scheduler=cluster.
                     scheduler_address, progress=None)
        spec = plan_spec(f"bench{workers}", max(1, tasks // 2))
        t0 = time.perf_counter()
        run = run_campaign(spec, root, scheduler=cluster.scheduler_address, progress=None)
        wall = time.perf_counter() - t0
    return run.ran / wall * 60.0


def _noop_wall_s(n: int, root: Path, scheduler: str | None) -> float:
    spec = validate_spec({"name": f"noop{n}{'d' if scheduler else 'l'}", "kind": "plan",
                          "repetitions": n, "planner": "minacc"})
    t0 = time.perf_counter()
    run_campaign(spec, root, scheduler=scheduler, workers=None if scheduler else 0,
                 runner=noop_task, progress=None)
    return time.perf_counter() - t0


def _overhead_ms(n: int, root: Path) -> tuple[float, float, float]:
    """(Dask ms per extra task over in-process, in-process ms per task, Dask fixed s)."""
    small, large = max(n, 10), 5 * max(n, 10)
    local = (_noop_wall_s(large, root / "l5", None) - _noop_wall_s(small, root / "l1", None))
    with local_cluster(1) as cluster:
        address = cluster.scheduler_address
        _noop_wall_s(5, root / "warm", address)
        t_small = _noop_wall_s(small, root / "d1", address)
        t_large = _noop_wall_s(large, root / "d5", address)
    per_task = (t_large - t_small) / (large - small)
    local_per_task = local / (large - small)
    return ((per_task - local_per_task) * 1e3, local_per_task * 1e3,
            t_small - small * per_task)


def _fly_rate() -> str:
    try:
        from ecoswarm.campaign import fly  # noqa: F401
    except ImportError:
        return "not available (ecoswarm.campaign.fly, the fly runner, is not installed)"
    spec = validate_spec({"name": "flybench", "kind": "fly", "repetitions": 1,
                          "planner": "minacc", "scenario": {"mission": "polygon",
                                                            "length_m": [60.0, 80.0]}})
    row = run_task(expand(spec)[0])
    if row["status"] != "ok" or not row["sim_time_s"]:
        return f"not available (the fly task: {row['status']} {row['failure']})"
    return (f"{row['sim_time_s'] / row['wall_time_s']:.1f} SITL-s per wall-s "
            f"({row['sim_time_s']:.0f} s simulated in {row['wall_time_s']:.1f} s)")


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="ecoswarm bench campaign", description=__doc__.split(
        "\n\n")[0])
    p.add_argument("--tasks", type=int, default=40, help="plan tasks per throughput run")
    p.add_argument("--noop", type=int, default=200,
                   help="trivial tasks of the overhead's smaller run (the larger: 5x)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        root = Path(tmp)
        one = _throughput(1, args.tasks, root)
        two = _throughput(2, args.tasks, root)
        overhead, local, fixed = _overhead_ms(args.noop, root)
    ratio = two / one
    print("campaign bench (plan tasks: MINACC/MINJERK, random polygons 60-120 m)")
    print(f"  throughput 1 worker : {one:7.1f} tasks/min")
    print(f"  throughput 2 workers: {two:7.1f} tasks/min  ratio {ratio:.2f} "
          f"(goal >= {GOAL_SPEEDUP}: {'met' if ratio >= GOAL_SPEEDUP else 'NOT met'})")
    print(f"  scheduler overhead  : {overhead:7.2f} ms per extra task over in-process "
          f"({local:.2f} ms/task) (goal <= {GOAL_OVERHEAD_MS} ms: "
          f"{'met' if overhead <= GOAL_OVERHEAD_MS else 'NOT met'}); "
          f"{fixed:.2f} s once per campaign")
    print(f"  fly task            : {_fly_rate()}")
    print(f"  load average (1 min) during the bench: {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} CPUs (other processes' load counts against every figure)")
    return 0
