"""The farm in the SITL: vehicles collect from the sensors in slant range, the shared world
gives each sensor's data once, the MAVLink reports, the CLI's --farm (issue 13 item 1)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm_common.farm import Farm, Sensor
from ecoswarm_common.sensor_report import SensorReports, parse_name, report_name
from firmware_sitl.clock import Fleet
from firmware_sitl.farm_world import REACH_MARGIN_M, FarmWorld
from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.mavlink import farm_report
from firmware_sitl.types import FlightMode, GeoPoint, StatusText
from firmware_sitl.vehicle import DEFAULT_HOME, Vehicle, VehicleConfig


def sensor_at(name: str, north_m: float, east_m: float, home: GeoPoint = DEFAULT_HOME,
              **kw: float | str) -> Sensor:
    g = NedToGeodetic(home)((north_m, east_m, 0.0))
    fields = {"range_m": 50.0, "data_kb": 100.0, "link_rate_kb_s": 10.0} | kw
    return Sensor(name, g.latitude_deg, g.longitude_deg, **fields)  # type: ignore[arg-type]


def test_slant_range_disk_at_altitude():
    """At 30 m above a sensor of 50 m range the in-range disk has a 40 m radius."""
    world = FarmWorld(Farm("f", (sensor_at("S1", 0.0, 0.0),)), DEFAULT_HOME.altitude_amsl_m)
    c = world.collector(DEFAULT_HOME, 1)
    assert c.slant_m((0.0, 0.0, -30.0))[0] == pytest.approx(30.0, abs=1e-3)
    assert c.step((39.8, 0.0, -30.0), 1.0) == pytest.approx(10.0)
    assert c.step((0.0, 40.2, -30.0), 1.0) == 0.0
    assert c.step((28.0, -28.0, -30.0), 1.0) == pytest.approx(10.0)  # 39.6 m off, inside
    assert c.step((0.0, 0.0, -50.5), 1.0) == 0.0  # above the range: no disk at all
    assert world.progress[0].collected_kb == pytest.approx(20.0)
    assert world.progress[0].by_sysid_kb == {1: pytest.approx(20.0)}


def test_linear_falloff_and_the_candidate_margin():
    s = sensor_at("S1", 300.0, 0.0, falloff="linear", edge_rate_fraction=0.5)
    world = FarmWorld(Farm("f", (s,)), DEFAULT_HOME.altitude_amsl_m)
    c = world.collector(DEFAULT_HOME, 1)
    assert c.step((0.0, 0.0, -10.0), 1.0) == 0.0  # far: not even a candidate
    assert c._near == []
    # fly towards it in steps shorter than the margin: the candidates are re-chosen on the way
    got = [c.step((n, 0.0, 0.0), 1.0) for n in range(0, 301, int(REACH_MARGIN_M // 2))]
    assert got[-1] == pytest.approx(10.0, abs=1e-2)  # at the sensor (the ground curves 7 mm)
    assert c.step((260.0, 0.0, 0.0), 1.0) == pytest.approx(10.0 * (1 - 0.5 * 40 / 50), abs=1e-2)


def test_two_vehicles_share_one_sensor_and_never_exceed_its_data():
    """Both on the ground within range of one sensor: 20 kB/s together, 100 kB in all."""
    farm = Farm("f", (sensor_at("S1", 10.0, 0.0), sensor_at("far", 5000.0, 0.0)))
    homes = (DEFAULT_HOME, NedToGeodetic(DEFAULT_HOME)((0.0, 20.0, 0.0)))
    fleet = Fleet.of([VehicleConfig(sysid=i + 1, home=h, noise=False, farm=farm)
                      for i, h in enumerate(homes)])
    world = fleet.farm_world
    assert all(v.farm_world is world for v in fleet.vehicles)
    fleet.step(int(3.0 / Vehicle.STEP_S))  # 3 s: 60 kB
    p = world.progress[0]
    assert p.collected_kb == pytest.approx(60.0, abs=2.1)
    fleet.step(int(5.0 / Vehicle.STEP_S))
    assert p.complete and p.collected_kb == pytest.approx(100.0, abs=1e-9)
    assert sum(p.by_sysid_kb.values()) == pytest.approx(100.0)
    assert set(p.by_sysid_kb) == {1, 2} and min(p.by_sysid_kb.values()) > 40.0
    assert world.progress[1].collected_kb == 0.0 and not world.complete
    texts = [e.text for v in fleet.vehicles for e in v.drain_events()
             if isinstance(e, StatusText) and e.text.startswith("Sensor")]
    assert texts == ["Sensor S1 collected: 100 kB"]  # said once, by the vehicle that finished


def test_a_vehicle_collects_only_while_inside_the_range():
    """GUIDED take-off to 20 m, 60 m north over a 30 m-range sensor and back; it collects only
    inside the 22.4 m disk, at 5 kB/s."""
    farm = Farm("f", (sensor_at("S1", 60.0, 0.0, range_m=30.0, data_kb=1000.0,
                                link_rate_kb_s=5.0),))
    v = Vehicle(VehicleConfig(noise=False, farm=farm))
    cmd = v.commands
    v.step(500)  # GPS fix, home
    assert cmd.set_mode(FlightMode.GUIDED).accepted and cmd.arm().accepted
    assert cmd.takeoff(20.0).accepted
    v.step(int(10 / v.STEP_S))
    assert v.farm_world.progress[0].collected_kb == 0.0  # 60 m away
    g = v.ned_to_geodetic((60.0, 0.0, 0.0))
    assert cmd.reposition(g.latitude_deg, g.longitude_deg, 20.0, 5.0).accepted
    inside_s = 0.0
    for _ in range(int(40 / 0.1)):
        v.step(25)
        n, e, d = v.true_position_ned_m
        inside_s += 0.1 * (math.dist((n, e, d), (60.0, 0.0, 0.0)) <= 30.0)
    got = v.farm_world.progress[0].collected_kb
    assert inside_s > 20.0  # it hovered over the sensor
    assert got == pytest.approx(5.0 * inside_s, abs=1.0)


def test_a_farm_far_away_leaves_the_flight_unchanged():
    """The same flight with and without a farm (sensors out of reach): the same state, bit for
    bit. tests/unit/test_sitl_kernels.py's digest checks the no-farm flight itself."""
    farm = Farm("f", (sensor_at("S1", 3000.0, 0.0),))

    def fly(cfg: VehicleConfig) -> tuple:
        v = Vehicle(cfg)
        v.step(500)
        assert v.commands.set_mode(FlightMode.GUIDED).accepted and v.commands.arm().accepted
        assert v.commands.takeoff(10.0).accepted
        v.step(2000)
        return v.x, v.est, v.battery.state, v.time_s

    assert fly(VehicleConfig(seed=2)) == fly(VehicleConfig(seed=2, farm=farm))
    assert Vehicle(VehicleConfig()).farm_collector is None


def test_a_world_of_another_farm_is_refused():
    a = Farm("a", (sensor_at("S1", 0.0, 0.0),))
    b = Farm("b", (sensor_at("S1", 5.0, 0.0),))
    with pytest.raises(ValueError, match="not the shared world's farm 'a'"):
        Vehicle(VehicleConfig(farm=b), farm_world=FarmWorld(a, 80.0))
    with pytest.raises(ValueError, match="one farm"):
        Fleet.of([VehicleConfig(sysid=1, farm=a), VehicleConfig(sysid=2, farm=b)])
    assert Fleet.of([VehicleConfig(sysid=1), VehicleConfig(sysid=2)]).farm_world is None


def _decode(packed) -> tuple[str, float]:
    t, value, name = M.MAVLink_named_value_float_message.unpacker.unpack(packed.payload)
    return name.rstrip(b"\0").decode(), value


def test_reporter_round_robin_and_changes():
    farm = Farm("f", tuple(sensor_at(f"S{i}", 1000.0 * i, 0.0) for i in range(12)))
    world = FarmWorld(farm, DEFAULT_HOME.altitude_amsl_m)
    c = world.collector(DEFAULT_HOME, 7)
    rep = farm_report.FarmReporter(c)
    seen: dict[str, float] = {}
    t = 0.0
    while t < 3.0 - 1e-9:  # 5 sensors a second: all 12 within 3 s
        seen.update(_decode(p) for p in rep.due(t))
        t += 0.02
    assert {f"SD_{i}" for i in range(12)} <= set(seen) and seen["SD_3"] == 100.0
    assert seen["SC_0"] == 0.0 and seen["SV_0"] == 0.0
    c.step((0.0, 0.0, 0.0), 2.5)  # 25 kB from S0 by sysid 7
    got = []
    while t < 3.5 + 1e-9:  # the change check every 0.5 s reports it
        got += [_decode(p) for p in rep.due(t)]
        t += 0.02
    assert ("SC_0", 25.0) in got and ("SV_0", 25.0) in got
    assert sum(n.startswith("SC_") for n, _ in got) == 1 + farm_report.ROUND_ROBIN_SENSORS


def test_report_names_and_their_fold():
    assert report_name("C", 999) == "SC_999" and len(report_name("D", 999)) <= 10
    with pytest.raises(ValueError):
        report_name("C", 1000)
    assert parse_name(b"SV_12\0\0\0\0\0") == ("V", 12) and parse_name("SPEED") is None
    r = SensorReports()
    assert r.fold("SD_2", 400.0) and r.fold("SC_2", 120.0) and not r.fold("SC_2", math.nan)
    assert not r.fold("BATT", 3.0) and not r.fold("SC_1", -1.0)
    assert r.rows() == [{"index": 2, "data_kb": 400.0, "collected_kb": 120.0,
                         "remaining_kb": 280.0, "by_vehicle_kb": None}]


def test_cli_farm_bad_file_is_exit_2_naming_sensor_and_field(tmp_path: Path, capsys):
    from firmware_sitl.cli import main

    bad = tmp_path / "farm.json"
    bad.write_text(json.dumps({"name": "x", "sensors": [
        {"name": "S1", "lat": 44.4, "lon": 26.1, "range_m": -5, "data_kb": 1,
         "link_rate_kb_s": 1}]}))
    assert main(["--farm", str(bad), "--no-persist", "--tcp-port-base", "0"]) == 2
    err = capsys.readouterr().err
    assert "sensor 'S1'" in err and "field 'range_m'" in err and err.startswith("ecoswarm sitl:")
    assert main(["--farm", str(tmp_path / "none.toml"), "--no-persist"]) == 2
    assert "cannot read" in capsys.readouterr().err
