"""A stand-in driver for the two example studies while ``ecoswarm campaign`` (i14-core) is not
on this branch: expands examples/campaigns/*.toml as ``ecoswarm.campaign.spec`` does (the
cartesian product of ``[factors]`` × the derived seeds; planner options to ``Task.options``),
runs every task on a Dask LocalCluster and appends the RESULT_COLUMNS rows to
``DIR/results.parquet`` in batches (a re-run skips the keys already there)."""

from __future__ import annotations

import argparse
import hashlib
import itertools
import sys
import time
import tomllib
from pathlib import Path


def derive_seed(base: int, repetition: int) -> int:
    """ecoswarm.campaign.spec.derive_seed (i14-core), the same formula."""
    digest = hashlib.sha256(f"ecoswarm-campaign:{base}:{repetition}".encode()).digest()
    return int.from_bytes(digest[:4], "big") % (2 ** 31 - 1) + 1


def tasks_of(path: Path):
    from ecoswarm.campaign.task import Task

    doc = tomllib.loads(path.read_text())
    spec_hash = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    seeds = doc.get("seeds") or [derive_seed(doc.get("seed", 1), r)
                                 for r in range(doc["repetitions"])]
    factors = doc.get("factors", {})
    option_names = set(doc.get("options", {})) | {"irrt_samples", "irrt_time_s", "mip_gap"}
    names = list(factors)
    out = []
    for values in itertools.product(*(factors[n] for n in names)):
        level = dict(zip(names, values, strict=True))
        planner = level.pop("planner", doc.get("planner"))
        options = {**doc.get("options", {}),
                   **{k: v for k, v in level.items() if k in option_names}}
        scen = {**doc["scenario"], **{k: v for k, v in level.items() if k not in option_names}}
        for rep, seed in enumerate(seeds):
            out.append(Task(spec_hash, doc["kind"], planner, seed, rep, scen, options,
                            float(doc.get("time_limit_s", 120.0))))
    return doc, out


def plan_row(task, spec):
    """A plan task's row (stand-in for i14-core's plan runner)."""
    import time
    from dataclasses import replace

    from companion.planner import plan_mission
    from companion.planning.errors import PlanningError, SolverTimeout
    from companion.planning.scenario import Options
    from ecoswarm.campaign.fly import _empty_row, _fail, _mission_row, _plan_figures

    row = _empty_row(task)
    _mission_row(row, spec)
    t0 = time.perf_counter()
    try:
        opts = Options(time_limit_s=task.time_limit_s,
                       irrt_samples=int(task.options.get("irrt_samples", 0)))
        plan = plan_mission(replace(spec, planning_options=opts))
        _plan_figures(row, plan)
        row["min_clearance_m"], row["min_separation_m"] = plan.min_clearance_m, \
            plan.min_separation_m
        row["solve_time_s"] = plan.info.get("solve_time_s")
    except PlanningError as exc:
        _fail(row, exc)
        if isinstance(exc, SolverTimeout):
            row["status"] = "timeout"
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def run_one(task):
    from ecoswarm.campaign.scenarios import generate

    kind = task.kind
    if kind == "plan":
        runner = plan_row
    else:
        from ecoswarm.campaign.fly import run_task as runner
    from ecoswarm.campaign.fly import _empty_row, _fail

    try:
        spec = generate(dict(task.scenario), task.seed,
                        task.planner if task.planner != "auto" else "minacc")
    except Exception as exc:  # noqa: BLE001 - a bad scenario is a row too
        row = _empty_row(task)
        _fail(row, exc)
        return row
    row = dict(runner(task, spec))
    try:
        from distributed import get_worker

        row["worker"] = get_worker().address
    except (ImportError, ValueError):
        pass
    return row


def main(argv: list[str] | None = None) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq
    from distributed import Client, LocalCluster, as_completed

    from ecoswarm.campaign.task import RESULT_COLUMNS

    p = argparse.ArgumentParser()
    p.add_argument("spec", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--batch", type=int, default=50, help="rows per Parquet part")
    args = p.parse_args(argv)
    doc, tasks = tasks_of(args.spec)
    args.out.mkdir(parents=True, exist_ok=True)
    done: set[str] = set()
    parts = sorted(args.out.glob("part-*.parquet"))
    for f in parts:
        done |= set(pq.read_table(f, columns=["key"]).column("key").to_pylist())
    todo = sorted((t for t in tasks if t.key not in done), key=lambda t: t.repetition)
    print(f"{args.spec.name}: {len(tasks)} tasks, {len(todo)} to run", file=sys.stderr)
    schema = pa.schema([(n, getattr(pa, t)()) for n, (t, _) in RESULT_COLUMNS.items()])
    t0 = time.monotonic()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        futures = client.map(run_one, todo, pure=False)
        batch, n = [], len(parts)
        for k, fut in enumerate(as_completed(futures), 1):
            batch.append(fut.result())
            if len(batch) >= args.batch or k == len(todo):
                pq.write_table(pa.Table.from_pylist(batch, schema=schema),
                               args.out / f"part-{n:05d}.parquet")
                n += 1
                batch = []
                el = time.monotonic() - t0
                print(f"  {k}/{len(todo)} {el:.0f} s, eta {el / k * (len(todo) - k):.0f} s",
                      file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
