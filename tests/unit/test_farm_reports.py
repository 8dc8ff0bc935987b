"""The farm reports' readers without sockets: frames the SITL's encoder packs, parsed by
pymavlink, folded by the GCS's VehicleState and the companion's Autopilot; the progress over
several vehicles; the API schemas accept what the folds give."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.autopilot import Autopilot
from companion.clock import Clock
from companion.farm_schema import FarmProgressOut
from companion.router import Router
from ecoswarm_common.sensor_report import SensorReports, farm_progress
from firmware_sitl.mavlink.farm_report import named_value_float
from firmware_sitl.mavlink.framing import frame
from gcs.schemas.vehicle import VehicleOut
from gcs.telemetry.state import VehicleState

pytestmark = pytest.mark.unit


def frames(sysid: int, values: list[tuple[str, float]]) -> list[M.MAVLink_message]:
    """NAMED_VALUE_FLOAT as the SITL sends them (its packed encoder, its framing)."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
    raw = b""
    for name, v in values:
        p = named_value_float(12.5, name, v)
        raw += frame(mav, p.msg_id, p.crc_extra, p.payload)
        mav.seq = (mav.seq + 1) % 256
    return M.MAVLink(None).parse_buffer(raw) or []


def test_the_gcs_folds_the_reports_into_the_vehicle_snapshot() -> None:
    s = VehicleState(2, "test")
    for m in frames(2, [("SD_0", 400.0), ("SC_0", 120.5), ("SV_0", 100.25), ("SD_7", 50.0),
                        ("SPEED", 3.0)]):
        assert m.time_boot_ms == 12500
        s.apply(m, 1.0)
    snap = s.snapshot(2.0)
    assert snap["sensors"] == [
        {"index": 0, "data_kb": 400.0, "collected_kb": 120.5, "remaining_kb": 279.5,
         "by_vehicle_kb": 100.25},
        {"index": 7, "data_kb": 50.0, "collected_kb": None, "remaining_kb": None,
         "by_vehicle_kb": None}]
    out = VehicleOut.model_validate(snap)  # the REST schema takes it as it is
    assert out.sensors[0].remaining_kb == 279.5


def test_the_companion_folds_only_its_own_vehicles_reports() -> None:
    ap = Autopilot("ap", Router(), Clock())
    for m in frames(3, [("SD_1", 10.0)]):  # before the heartbeat: whose is unknown
        ap.on_message(m)
    hb = M.MAVLink(None, srcSystem=3, srcComponent=1)
    raw = hb.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0
                              ).pack(hb)
    ap.on_message(M.MAVLink(None).parse_buffer(raw)[0])
    for m in frames(3, [("SD_1", 10.0), ("SC_1", 4.0)]) + frames(9, [("SC_1", 9.0)]):
        ap.on_message(m)
    assert [r.as_dict() for r in ap.sensors.reports()] == [
        {"index": 1, "data_kb": 10.0, "collected_kb": 4.0, "remaining_kb": 6.0,
         "by_vehicle_kb": None}]
    assert ap.summary()["sensors"][0]["collected_kb"] == 4.0


def test_progress_over_vehicles_takes_the_largest_total_and_each_share() -> None:
    a, b = SensorReports(), SensorReports()
    for name, v in (("SD_0", 300.0), ("SC_0", 200.0), ("SV_0", 150.0), ("SD_1", 100.0),
                    ("SC_1", 100.0), ("SV_1", 100.0)):
        a.fold(name, v)
    for name, v in (("SD_0", 300.0), ("SC_0", 180.0), ("SV_0", 50.0), ("SC_2", 5.0)):
        b.fold(name, v)  # an older total of sensor 0; sensor 2's data not said yet
    p = farm_progress({1: a, 2: b})
    s0, s1, s2 = p["sensors"]
    assert s0 == {"index": 0, "data_kb": 300.0, "collected_kb": 200.0, "remaining_kb": 100.0,
                  "by_sysid_kb": {"1": 150.0, "2": 50.0}}
    assert s1["remaining_kb"] == 0.0 and s2["remaining_kb"] is None
    assert (p["data_kb"], p["collected_kb"], p["complete"]) == (400.0, 300.0, 1)
    assert p["fraction"] == 0.75
    FarmProgressOut.model_validate(p)
    empty = farm_progress({})
    assert empty == {"sensors": [], "data_kb": 0.0, "collected_kb": 0.0, "complete": 0,
                     "fraction": None}
