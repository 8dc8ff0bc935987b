"""`ecoswarm bench sitl`: real-time factor of the SITL at 4 ms steps (goal >= 100x, 1 vehicle).

Prints medians over repeats; a figure, never an assertion. The vehicles fly (GUIDED hover with
sensor noise on), so every stage of the step runs: physics, sensors, estimator, PD cascade,
modes, failsafes.
"""

from __future__ import annotations

import argparse
import statistics
import time

from firmware_sitl.clock import Fleet
from firmware_sitl.vehicle import Vehicle, VehicleConfig


def _flying_fleet(n: int) -> Fleet:
    fleet = Fleet([Vehicle(VehicleConfig(sysid=i + 1, seed=i, noise=True)) for i in range(n)])
    fleet.step(500)
    for v in fleet.vehicles:
        v.commands.set_mode(4)
        v.commands.arm()
        v.commands.takeoff(10.0)
    fleet.step(2500)
    return fleet


def real_time_factor(vehicles: int, sim_seconds: float, repeats: int) -> list[float]:
    """Simulated seconds per wall second for ``vehicles`` in one process, per repeat."""
    fleet = _flying_fleet(vehicles)
    steps = int(sim_seconds / Vehicle.STEP_S)
    factors = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fleet.step(steps)
        factors.append(sim_seconds / (time.perf_counter() - t0))
    return factors


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ecoswarm bench sitl", description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-telemetry", action="store_true",
                    help="skip the run with MAVLink telemetry streaming to a TCP client")
    args = ap.parse_args(argv)
    print(f"SITL real-time factor, 4 ms steps, {args.seconds:g} s simulated x {args.repeats}")
    one = statistics.median(real_time_factor(1, args.seconds, args.repeats))
    ten = statistics.median(real_time_factor(10, args.seconds / 5, args.repeats))
    print(f"  1 vehicle : {one:7.1f}x real time (median)   goal >= 100x: "
          f"{'met' if one >= 100 else 'MISSED'}")
    print(f"  10 vehicles: {ten:7.1f}x real time (median, all ten in one process; "
          f"{ten * 10:.0f} vehicle-seconds per second)")
    if not args.no_telemetry:
        try:
            from firmware_sitl.mavlink.bench import bench_with_telemetry
        except ImportError as exc:
            print(f"  with telemetry: not available ({exc})")
        else:
            runs = [bench_with_telemetry(args.seconds) for _ in range(args.repeats)]
            wall = statistics.median(r["real_time_factor"] for r in runs)
            cpu = statistics.median(r["cpu_real_time_factor"] for r in runs)
            print(f"  1 vehicle streaming default-rate telemetry to a TCP client: {wall:7.1f}x "
                  f"real time (median; CPU-time based {cpu:.1f}x)   goal >= 100x: "
                  f"{'met' if wall >= 100 else 'MISSED'}")
            for r in runs:
                print(f"    {r}")
    return 0
