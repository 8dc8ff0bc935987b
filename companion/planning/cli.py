"""`ecoswarm plan SCENARIO.json [--planner NAME] [--out RESULT.json] [--plot FIG.png]`.

Exit codes: 0 planned (result written), 2 bad input or a typed planning error (cause, field and
message on stderr, never a traceback), 1 an output file could not be written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from companion.planning.errors import PlanningError
from companion.planning.registry import PLANNERS, load_scenario, plan_scenario, with_planner


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm plan",
                                description="Plan a scenario (docs/scenario-schema.md) and "
                                            "write the result JSON.")
    p.add_argument("scenario", help="scenario JSON file")
    p.add_argument("--planner", choices=PLANNERS, help="override the scenario's planner")
    p.add_argument("--out", help="result JSON file (default: print to stdout)")
    p.add_argument("--plot", help="PNG of the paths and of |v|, |a| against time")
    return p


def _error(exc: PlanningError) -> int:
    d = exc.to_dict()
    print(f"ecoswarm plan: {d['cause']}: {d['message']}"
          + (f" (field: {d['field']})" if d["field"] else ""), file=sys.stderr)
    print(json.dumps({"error": d}), file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        if args.planner:
            sc = with_planner(sc, args.planner)
        result = plan_scenario(sc)
    except PlanningError as exc:
        return _error(exc)
    text = json.dumps(result.to_dict(), indent=1)
    try:
        if args.out:
            Path(args.out).write_text(text)
        else:
            print(text)
        if args.plot:
            from companion.planning.plot import plot_result
            plot_result(sc, result, args.plot)
    except OSError as exc:
        print(f"ecoswarm plan: cannot write output: {exc}", file=sys.stderr)
        return 1
    summary = (f"{result.planner}: {result.status}, cost {result.cost:.4f}, "
               f"solve {result.solve_time_s:.3f} s")
    if result.gap is not None:
        summary += f", gap {result.gap:.1e}"
    if result.min_separation_m is not None:
        summary += f", min separation {result.min_separation_m:.2f} m"
    print(summary, file=sys.stderr if not args.out else sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
