"""`ecoswarm campaign SPEC` runs (or resumes) a campaign; `ecoswarm campaign report DIR`
summarises one. Spec errors are exit 2 with the field named; tasks that gave no row exit 1."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ecoswarm.campaign.spec import SpecError, load_spec

DEFAULT_RESULTS = Path("campaigns")


def _run_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm campaign",
                                description="Run a campaign spec (TOML or JSON) on Dask; "
                                            "`ecoswarm campaign report DIR` summarises one.")
    p.add_argument("spec", type=Path, help="the campaign spec (.toml or .json)")
    p.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:8786")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the CPUs); 0: in-process")
    p.add_argument("--in-process", action="store_true",
                   help="run the tasks serially in this process, without Dask")
    p.add_argument("--results", type=Path, default=DEFAULT_RESULTS,
                   help="root of the results directories (default ./campaigns); the run "
                        "writes to RESULTS/<name>-<spec hash>")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str]) -> int:
    if argv and argv[0] == "report":
        from ecoswarm.campaign.report import main as report_main

        return report_main(argv[1:])
    args = _run_parser().parse_args(argv)
    if args.workers is not None and args.workers < 0:
        print("ecoswarm campaign: error: --workers must be >= 0", file=sys.stderr)
        return 2
    if args.scheduler and (args.in_process or args.workers is not None):
        print("ecoswarm campaign: error: --scheduler runs on that cluster's workers; "
              "drop --workers/--in-process", file=sys.stderr)
        return 2
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        print(f"ecoswarm campaign: error in {args.spec}: {exc}", file=sys.stderr)
        return 2
    from ecoswarm.campaign.execute import run_campaign
    from ecoswarm.campaign.results import ResultsError

    workers = 0 if args.in_process else args.workers
    try:
        run = run_campaign(spec, args.results, scheduler=args.scheduler, workers=workers,
                           progress=None if args.quiet else sys.stderr)
    except ResultsError as exc:
        print(f"ecoswarm campaign: error: {exc}", file=sys.stderr)
        return 2
    print(f"{run.directory}: {run.total} tasks, {run.skipped} already done, {run.ran} ran "
          f"({run.failed} not ok), {run.missing} missing, {run.wall_s:.1f} s")
    return 1 if run.missing else 0
