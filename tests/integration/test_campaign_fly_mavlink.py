"""The campaign's ``fly-mavlink`` runner against ``fly``: the same one-vehicle mission flown
through the full stack on loopback (the energy bench's in-process SITL behind its TCP MAVLink
server; AUTO uploaded with pymavlink, or a real ``ecoswarm companion`` process streaming the
plan) and in the in-process lockstep SITL. Different sensor-noise draws, a MAVLink-timed start
and (companion) a setpoint stream on the wall clock of a shared machine, so the figures agree
within a tolerance, not exactly: measured 0.3 % (AUTO) and 2-4 % (minacc at 8x) apart. The
companion's setpoint stream runs on the wall clock: at 4-8x on this machine under a load of
15 (other sessions' tests) it stalled and the SITL left GUIDED, so the companion flight runs at
2x (AUTO, which needs no stream, at 4x)."""

from __future__ import annotations

import pytest

from companion.geo import MissionFrame
from companion.planner import MissionSpec, VehicleMissionSpec, WaypointSpec
from ecoswarm.campaign.fly import fly_mavlink_task, fly_task
from ecoswarm.campaign.task import RESULT_COLUMNS, Task

pytestmark = pytest.mark.integration
FRAME = MissionFrame(44.418163, 26.086555)  # THESIS_HOME, where the bench's vehicle stands
SQUARE40 = [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0), (0.0, 0.0)]  # bench square40


def _spec(planner: str) -> MissionSpec:
    wps = tuple(WaypointSpec(*FRAME.to_geo(x, y), 10.0) for x, y in SQUARE40)
    # the energy bench's limits and setpoint rate (ecoswarm.energy_bench.run / fly)
    return MissionSpec("square40", planner, 15.0, 4.0, 1.0, 10.0, "land", 25.0,
                       (VehicleMissionSpec(1, wps),))


def test_fly_mavlink_auto_agrees_with_fly_on_the_bench_square() -> None:
    spec = _spec("auto")
    loop = fly_mavlink_task(Task("s", "fly-mavlink", "auto", 2, 0, {"m": "square40"},
                                 {"speedup": 4.0}), spec)
    assert set(loop) == set(RESULT_COLUMNS)
    assert loop["status"] == "ok", loop["failure"]
    step = fly_task(Task("s", "fly", "auto", 2, 0, {"m": "square40"}), spec)
    assert step["status"] == "ok", step["failure"]
    # arming to disarming in both; noise draws differ (~0.7 % between seeds on the bench)
    assert loop["flown_energy_wh"] == pytest.approx(step["flown_energy_wh"], rel=0.02), \
        (loop, step)
    assert loop["flown_duration_s"] == pytest.approx(step["flown_duration_s"], rel=0.03), \
        (loop, step)
    assert loop["planned_energy_wh"] is None


def test_fly_mavlink_companion_flies_the_same_plan() -> None:
    """Through the companion the plan is the in-process one; the flight costs at least as
    much (its stream and take-off run on the wall clock: measured +2-4 % at 8x on a quiet
    machine, up to +50 % under a load of 15, where the SITL also left GUIDED once)."""
    spec = _spec("minacc")
    loop = fly_mavlink_task(Task("s", "fly-mavlink", "minacc", 2, 0, {"m": "square40"},
                                 {"speedup": 2.0}), spec)
    assert loop["status"] == "ok", loop["failure"]
    step = fly_task(Task("s", "fly", "minacc", 2, 0, {"m": "square40"}), spec)
    assert step["status"] == "ok", step["failure"]
    assert loop["planned_energy_wh"] == pytest.approx(step["planned_energy_wh"], rel=0.01)
    assert loop["flown_energy_wh"] >= 0.97 * step["flown_energy_wh"], (loop, step)
    assert loop["tracking_rms_m"] is not None and step["tracking_rms_m"] < 5.0


def test_fly_mavlink_refuses_what_the_bench_cannot_fly() -> None:
    spec = _spec("auto")
    two = MissionSpec(**{**spec.__dict__, "vehicles": spec.vehicles + (
        VehicleMissionSpec(2, spec.vehicles[0].waypoints),)})
    row = fly_mavlink_task(Task("s", "fly-mavlink", "auto", 0, 0, {}), two)
    assert row["status"] == "failed" and "flies one vehicle" in row["failure"]
