"""Reliability section "fuzz": hostile input to every MAVLink reader, parser and HTTP API.

Runs the properties of :mod:`ecoswarm.reliability.fuzz_targets` (the same ones the unit tests
run with few examples) with many examples: quick ~2,000 per target, full ~20,000 (bounded
by a wall-time budget per target). A failing input does not stop the run: it is counted and
grouped by kind (exception type and the line that raised, or the invariant broken), and the
first input of each kind is shown. The HTTP APIs (GCS and companion) get schemathesis
(:mod:`ecoswarm.reliability.fuzz_api`). Goal: 0 crashes everywhere.
"""

from __future__ import annotations

import time
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any

from ecoswarm.reliability import Section

QUICK_EXAMPLES, FULL_EXAMPLES = 2_000, 20_000
QUICK_BUDGET_S, FULL_BUDGET_S = 20.0, 40.0  # wall time per target, at most
SEED = 20261213


@dataclass
class TargetResult:
    """Inputs tried and failures (by kind) of one target; ``wall_s`` in wall seconds."""

    name: str
    what: str
    inputs: int = 0
    failures: int = 0
    kinds: dict[str, int] = field(default_factory=dict)
    first: dict[str, str] = field(default_factory=dict)  # kind -> repr of the first input
    wall_s: float = 0.0


def failure_kind(exc: BaseException) -> str:
    """``FuzzFailure`` kind, or the exception type and the deepest ecoswarm line raising it."""
    from ecoswarm.reliability.fuzz_targets import FuzzFailure

    if isinstance(exc, FuzzFailure):
        return exc.kind
    where = ""
    for fr in traceback.extract_tb(exc.__traceback__):
        if "/site-packages/" not in fr.filename and "fuzz_targets" not in fr.filename:
            where = f" at {fr.filename.rsplit('/', 2)[-2]}/{fr.filename.rsplit('/', 1)[-1]}" \
                    f":{fr.lineno}"
    return f"{type(exc).__name__}{where}"


class _Budget(Exception):
    """Raised inside the property when the wall-time budget is spent."""


def run_target(target: Any, max_examples: int, budget_s: float, seed: int = SEED
               ) -> TargetResult:
    """Run one target's property for ``max_examples`` inputs (or ``budget_s``), counting."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hyp_seed

    result = TargetResult(target.name, target.what)
    t0 = time.monotonic()

    @hyp_seed(seed)
    @settings(max_examples=max_examples, deadline=None, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(target.strategy)
    def prop(value: Any) -> None:
        if time.monotonic() - t0 > budget_s:
            raise _Budget
        result.inputs += 1
        try:
            target.check(value)
        except Exception as exc:  # counted and grouped, the run goes on
            kind = failure_kind(exc)
            result.failures += 1
            result.kinds[kind] = result.kinds.get(kind, 0) + 1
            result.first.setdefault(kind, f"{exc!s:.200} <- {value!r:.300}")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy overflow on 1e308 inputs
        try:
            prop()
        except _Budget:
            pass
        except Exception as exc:  # the harness itself (a strategy): reported, others run
            kind = f"harness error {type(exc).__name__}"
            result.failures += 1
            result.kinds[kind] = result.kinds.get(kind, 0) + 1
            result.first.setdefault(kind, f"{exc!s:.300}")
    result.wall_s = time.monotonic() - t0
    return result


def _table(results: list[TargetResult]) -> list[str]:
    lines = ["| target | what | inputs tried | inputs/s | crashes | distinct kinds |",
             "|---|---|---:|---:|---:|---:|"]
    for r in results:
        rate = r.inputs / r.wall_s if r.wall_s > 0 else 0.0
        lines.append(f"| {r.name} | {r.what} | {r.inputs:,} | {rate:,.0f} | {r.failures} | "
                     f"{len(r.kinds)} |")
    return lines


def run(quick: bool) -> Section:
    from ecoswarm.reliability import fuzz_api
    from ecoswarm.reliability.fuzz_targets import ALL_TARGETS

    n = QUICK_EXAMPLES if quick else FULL_EXAMPLES
    budget = QUICK_BUDGET_S if quick else FULL_BUDGET_S
    results = []
    for target in ALL_TARGETS:
        print(f"   fuzz {target.name} ...", flush=True)
        results.append(run_target(target, n, budget))
        print(f"     {results[-1].inputs} inputs, {results[-1].failures} failing", flush=True)
    api = fuzz_api.run_both(quick)
    inputs = sum(r.inputs for r in results)
    crashes = sum(r.failures for r in results)
    api_bad = sum(a.server_errors + a.other_failures for a in api)
    lines = [f"Property-based fuzzing (Hypothesis, seed {SEED}), up to {n:,} inputs per target "
             f"or {budget:.0f} s of wall time, whichever comes first. Invariants after every "
             "input: no exception escapes, vehicle state finite, JSON that leaves the process "
             "is standard (no NaN), internal tables bounded, the reader still answers a "
             "probe; parsers return a valid object or their typed error.", ""]
    lines += _table(results)
    lines += ["", f"Total: {inputs:,} inputs, {crashes} crashes (goal 0)."]
    for r in results:
        for kind, count in sorted(r.kinds.items(), key=lambda kv: -kv[1]):
            lines.append(f"- **{r.name}**: {count} × `{kind}`; first: `{r.first[kind]}`")
    lines += ["", "HTTP APIs (schemathesis, positive and negative generation):", ""]
    lines += fuzz_api.table(api)
    goals = crashes == 0 and api_bad == 0 and all(a.requests > 0 for a in api)
    if not goals:
        lines += ["", f"**Goal missed**: {crashes} crashing parser/MAVLink inputs, {api_bad} "
                      "failing HTTP requests (goal 0)."]
    figures: dict[str, float | int | str] = {"fuzz_inputs": inputs, "fuzz_crashes": crashes,
                                             "api_requests": sum(a.requests for a in api),
                                             "api_failures": api_bad}
    for r in results:
        figures[f"fuzz_inputs_{r.name}"] = r.inputs
        figures[f"fuzz_crashes_{r.name}"] = r.failures
    return Section("Hostile input (fuzzing)", "\n".join(lines) + "\n", goals, figures)
