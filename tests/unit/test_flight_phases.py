"""The autopilot's own phases priced by the planner (take-off, LAND, RTL) against the SITL's
battery flying them in-process: the whole-flight estimate rests on these."""

from __future__ import annotations

import numpy as np
import pytest

from companion.planning import flight_phases as fp
from firmware_sitl.types import FlightMode
from firmware_sitl.vehicle import Vehicle, VehicleConfig

pytestmark = pytest.mark.unit


def _energy_until(v: Vehicle, done, timeout_s: float) -> tuple[float, float]:
    e0, t0 = v.battery.state.energy_used_wh, v.time_s
    for _ in range(int(timeout_s / 0.1)):
        v.step(25)
        if done():
            break
    else:
        raise AssertionError("phase did not end")
    return v.battery.state.energy_used_wh - e0, v.time_s - t0


@pytest.mark.parametrize("height_m", [1.5, 10.0, 25.0])
def test_take_off_and_land_energy_match_the_sitl(height_m: float) -> None:
    v = Vehicle(VehicleConfig(noise=False))
    v.step(int(2.0 / v.STEP_S))
    assert v.commands.set_mode(FlightMode.GUIDED).accepted and v.commands.arm().accepted
    assert v.commands.takeoff(height_m).accepted
    up_wh, up_s = _energy_until(
        v, lambda: abs(-v.true_position_ned_m[2] - height_m) < 0.05
        and abs(v.x[5]) < 0.05, 60.0)
    planned_up = [p for p in fp.takeoff(height_m) if p.name == "take-off climb"][0]
    # the spin-up transient off the ground is not in the planner's climb law: 0.006 Wh at 1.5 m
    assert planned_up.energy_wh == pytest.approx(up_wh, rel=0.05, abs=0.008), (up_s, up_wh)
    v.step(int(2.0 / v.STEP_S))
    assert v.commands.land().accepted
    down_wh, down_s = _energy_until(v, lambda: not v.armed, 120.0)
    planned_down = fp.total_wh(fp.landing(height_m))
    assert planned_down == pytest.approx(down_wh, rel=0.03, abs=0.005), (down_s, down_wh)


def test_rtl_costs_its_climb_return_and_landing() -> None:
    here, home = np.array([100.0, 50.0, 10.0]), np.zeros(3)
    names = [p.name for p in fp.rtl(here, home)]
    assert names[:2] == ["RTL climb", "RTL return"] and "landing descent" in names
    assert fp.total_wh(fp.rtl(here, home)) > fp.total_wh(fp.landing(10.0))
    assert 0.0 < fp.idle_power_w() < 10.0  # motors at idle on the ground
