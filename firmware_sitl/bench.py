"""`ecoswarm bench sitl`: real-time factor of the SITL at 4 ms steps (goal >= 100x, 1 vehicle).

Prints medians over repeats; a figure, never an assertion. The vehicles fly (GUIDED hover with
sensor noise on), so every stage of the step runs: physics, sensors, estimator, PD cascade,
modes, failsafes. A run over a farm of 200 sensors (the vehicle hovering inside three of their
ranges) gives the cost of collecting (firmware_sitl/farm_world.py), and the collector's step
alone in microseconds.
"""

from __future__ import annotations

import argparse
import random
import statistics
import time

from ecoswarm_common.farm import Farm, Sensor
from firmware_sitl.clock import Fleet
from firmware_sitl.farm_world import FarmWorld
from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.vehicle import DEFAULT_HOME, Vehicle, VehicleConfig


def bench_farm(sensors: int = 200, side_m: float = 1000.0, seed: int = 0) -> Farm:
    """``sensors`` on a ``side_m`` square around the default home (ranges 20-80 m, 400 kB,
    20 kB/s), three of them within reach of the home."""
    rng, to_geo = random.Random(seed), NedToGeodetic(DEFAULT_HOME)
    spots = [(5.0, 0.0), (-10.0, 5.0), (0.0, -15.0)] + [
        (rng.uniform(-side_m, side_m) / 2, rng.uniform(-side_m, side_m) / 2)
        for _ in range(sensors - 3)]
    out = []
    for i, (n, e) in enumerate(spots):
        g = to_geo((n, e, 0.0))
        out.append(Sensor(f"S{i}", g.latitude_deg, g.longitude_deg, rng.uniform(20.0, 80.0),
                          1e9 if i < 3 else 400.0, 20.0))
    return Farm("bench", tuple(out))


def _flying_fleet(n: int, farm: Farm | None = None) -> Fleet:
    world = FarmWorld(farm, DEFAULT_HOME.altitude_amsl_m) if farm is not None else None
    fleet = Fleet([Vehicle(VehicleConfig(sysid=i + 1, seed=i, noise=True, farm=farm),
                           farm_world=world) for i in range(n)])
    fleet.step(500)
    for v in fleet.vehicles:
        v.commands.set_mode(4)
        v.commands.arm()
        v.commands.takeoff(10.0)
    fleet.step(2500)
    return fleet


def real_time_factor(vehicles: int, sim_seconds: float, repeats: int,
                     farm: Farm | None = None) -> list[float]:
    """Simulated seconds per wall second for ``vehicles`` in one process, per repeat."""
    fleet = _flying_fleet(vehicles, farm)
    steps = int(sim_seconds / Vehicle.STEP_S)
    factors = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fleet.step(steps)
        factors.append(sim_seconds / (time.perf_counter() - t0))
    return factors


def collector_step_us(farm: Farm, calls: int = 20000) -> float:
    """Microseconds per FarmCollector.step hovering within reach of three sensors."""
    c = FarmWorld(farm, DEFAULT_HOME.altitude_amsl_m).collector(DEFAULT_HOME, 1)
    t0 = time.perf_counter()
    for k in range(calls):
        c.step((0.001 * (k % 100), 0.0, -10.0), 0.1)
    return (time.perf_counter() - t0) / calls * 1e6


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
    farm = bench_farm()
    pairs = [(real_time_factor(1, args.seconds, 1)[0],
              real_time_factor(1, args.seconds, 1, farm)[0]) for _ in range(args.repeats)]
    over = statistics.median(b for _, b in pairs)
    ratio = statistics.median(b / a for a, b in pairs)  # interleaved: the same load on both
    print(f"  1 vehicle over a {len(farm.sensors)}-sensor farm, collecting from 3: {over:7.1f}x "
          f"real time (median; {ratio:.3f} of the run without a farm, median of interleaved "
          f"pairs); the collector's 10 Hz step alone: {collector_step_us(farm):.1f} us")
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
