"""The plan's comparison figure: the same waypoints flown as the autopilot's AUTO in the
in-process SITL (companion.mission.auto_estimate), checked against an independent flight of
the same mission written here at the SITL's native 4 ms step, and wired into the preview."""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import pytest

from companion.mission.auto_estimate import (
    AutoEstimate,
    auto_estimate,
    auto_mission,
    fly_auto,
)
from companion.mission.plan import preview
from companion.mission.schema import MissionIn
from companion.planner import MissionSpec
from firmware_sitl.types import FlightMode, GeoPoint, MissionItem
from firmware_sitl.vehicle import Vehicle, VehicleConfig

pytestmark = pytest.mark.unit
LAT, LON = 44.418163, 26.086555
SIDE_M, ALT_M, V_MAX, A_MAX = 120.0, 10.0, 15.0, 4.0
CORNERS = [(0, 0), (1, 0), (1, 1), (0, 1)]  # (north, east) in sides


def _square(finish: str, side_m: float = SIDE_M, **extra: object) -> MissionIn:
    dlat = side_m / 111_132.0
    dlon = side_m / (111_320.0 * math.cos(math.radians(LAT)))
    return MissionIn.model_validate({
        "planner": "minsnap", "limits": {"v_max_m_s": V_MAX, "a_max_m_s2": A_MAX},
        "altitude_m": ALT_M, "finish": finish, **extra,
        "vehicles": [{"sysid": 1, "waypoints": [{"lat": LAT + n * dlat, "lon": LON + e * dlon}
                                                for n, e in CORNERS]}]})


@pytest.fixture(scope="module")
def flights() -> dict[str, AutoEstimate]:
    return {f: fly_auto(_square(f).to_spec(), 1) for f in ("land", "rtl", "hold")}


def _independent_flight(spec: MissionSpec) -> tuple[float, float]:
    """The square's AUTO mission as a GCS uploads it, flown at the SITL's own 4 ms step;
    (energy Wh, duration s) from arming to disarming."""
    wps = spec.vehicles[0].waypoints
    home = GeoPoint(wps[0].lat_deg, wps[0].lon_deg, 80.0)
    v = Vehicle(VehicleConfig(home=home, noise=False))
    for name, value in {"WPNAV_SPEED": V_MAX, "WPNAV_ACCEL": A_MAX, "FENCE_RADIUS": 500.0,
                        "FS_GCS_ENABLE": 0}.items():
        v.params.set(name, value, persist=False)
    items = [MissionItem(0, 16, 0, (0, 0, 0, 0), home.latitude_deg, home.longitude_deg, 80.0),
             MissionItem(1, 22, 3, (0, 0, 0, 0), 0.0, 0.0, ALT_M)]
    items += [MissionItem(2 + k, 16, 3, (0, 0, 0, 0), w.lat_deg, w.lon_deg, w.alt_m)
              for k, w in enumerate(wps)]
    items.append(MissionItem(len(items), 21, 3, (0, 0, 0, 0), wps[-1].lat_deg,
                             wps[-1].lon_deg, 0.0))
    assert v.commands.set_mission(items).accepted
    v.step(int(2.0 / v.STEP_S))
    assert v.commands.set_mode(FlightMode.GUIDED).accepted and v.commands.arm().accepted
    assert v.commands.set_mode(FlightMode.AUTO).accepted
    t0, e0 = v.time_s, v.battery.state.energy_used_wh
    while v.armed and v.time_s - t0 < 300.0:
        v.step(25)
    assert not v.armed and v.modes.mode == FlightMode.AUTO
    return v.battery.state.energy_used_wh - e0, v.time_s - t0


def test_square_as_auto_is_a_whole_flight(flights: dict[str, AutoEstimate]) -> None:
    land = flights["land"]
    assert math.isfinite(land.energy_wh) and land.energy_wh > 0
    # straight lines at the autopilot's speeds: 3 legs at v_max, climb at WPNAV_SPEED_UP,
    # descent at LAND_SPEED (0.5 m/s below 10 m)
    straight_s = 3 * SIDE_M / V_MAX + ALT_M / 2.5 + ALT_M / 0.5
    assert straight_s < land.duration_s < 3 * straight_s
    # ~190-250 W over the flight (hover to 15 m/s cruise, F450 digital twin)
    assert 150.0 < land.energy_wh * 3600.0 / land.duration_s < 260.0


def test_estimate_matches_an_independent_flight_at_the_native_step(
        flights: dict[str, AutoEstimate]) -> None:
    energy_wh, duration_s = _independent_flight(_square("land").to_spec())
    assert flights["land"].energy_wh == pytest.approx(energy_wh, rel=0.01)
    assert flights["land"].duration_s == pytest.approx(duration_s, abs=1.0)


def test_finishes_differ_sensibly(flights: dict[str, AutoEstimate]) -> None:
    hold, land, rtl = flights["hold"], flights["land"], flights["rtl"]
    assert hold.energy_wh < land.energy_wh < rtl.energy_wh
    assert hold.duration_s < land.duration_s < rtl.duration_s
    # RTL flies ~120 m home (after a 20 m climb) before it lands: > 0.5 Wh more than LAND
    assert rtl.energy_wh - land.energy_wh > 0.5


def test_mission_items_wind_and_fence() -> None:
    spec = dataclasses.replace(_square("rtl", side_m=2000.0).to_spec(), wind_speed_m_s=6.0,
                               wind_from_deg=270.0)
    m = auto_mission(spec, 1)
    assert [it.command for it in m.items] == [16, 22, 16, 16, 16, 16, 20]
    assert m.items[1].altitude_m == ALT_M
    assert (m.home.latitude_deg, m.home.longitude_deg) == (m.items[2].latitude_deg,
                                                           m.items[2].longitude_deg)
    assert m.params["SIM_WIND_SPD"] == 6.0 and m.params["SIM_WIND_DIR"] == 270.0
    assert m.params["FENCE_RADIUS"] > 2000.0 * math.sqrt(2)
    assert m.params["WPNAV_SPEED"] == V_MAX and m.params["WPNAV_ACCEL"] == A_MAX
    hold = auto_mission(dataclasses.replace(spec, finish="hold"), 1)
    assert [it.command for it in hold.items][-1] == 16 and len(hold.items) == 6


def test_a_failure_is_none_with_a_reason(caplog: pytest.LogCaptureFixture) -> None:
    spec = _square("land").to_spec()
    with caplog.at_level(logging.WARNING, logger="companion.mission.auto_estimate"):
        assert auto_estimate(spec, 7) is None  # not in the mission
        assert auto_estimate(spec, 1, deadline=time.perf_counter()) is None
    assert "vehicle 7" in caplog.text and "wall time" in caplog.text


def test_preview_shows_the_auto_figures() -> None:
    body = _square("land", side_m=30.0).model_dump()
    body["limits"] = {"v_max_m_s": 5.0, "a_max_m_s2": 2.0}
    out = preview(MissionIn.model_validate(body))
    (v,) = out.vehicles
    assert v.auto_energy_wh is not None and v.auto_energy_wh > 0
    assert v.auto_duration_s is not None and v.auto_duration_s > v.duration_s
    off = preview(MissionIn.model_validate({**body, "auto_estimate": False}))
    assert off.vehicles[0].auto_energy_wh is None and off.vehicles[0].auto_duration_s is None
    assert off.vehicles[0].energy_wh == v.energy_wh
