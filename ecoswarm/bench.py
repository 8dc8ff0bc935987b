"""`ecoswarm bench NAME`: benchmarks that print medians and ratios (never timed tests)."""

from __future__ import annotations

import importlib
import sys

BENCHES: dict[str, tuple[str, str]] = {
    "sitl": ("firmware_sitl.bench", "SITL real-time factor at 4 ms steps, 1 and 10 vehicles"),
    "plan": ("companion.planning.bench", "planner solve times against the issue goals"),
    "gcs": ("gcs.bench", "telemetry latency and WebSocket fan-out"),
    "companion": ("companion.bench", "setpoint period error and routing latency"),
    "reliability": ("ecoswarm.reliability.report",
                    "signing, bad links, fuzzing, crash recovery, web security, soak (markdown)"),
    "energy": ("ecoswarm.energy_bench.report",
               "missions x planners x wind flown in the SITL: energy, polyline distance"),
    "campaign": ("ecoswarm.campaign.bench",
                 "campaign tasks/min on 1 and 2 Dask workers, overhead per task, fly cost"),
    "collection": ("companion.planning.collection.bench",
                   "farm data collection: planner vs nearest-neighbour baseline, flown in SITL"),
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: ecoswarm bench <name> [options]\n\nbenchmarks:")
        for name, (_, text) in BENCHES.items():
            print(f"  {name:<12} {text}")
        return 0
    name = argv[0]
    if name not in BENCHES:
        print(f"ecoswarm bench: unknown benchmark {name!r}", file=sys.stderr)
        return 2
    module = importlib.import_module(BENCHES[name][0])
    return int(module.main(argv[1:]) or 0)
