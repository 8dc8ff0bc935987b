"""Operator control in flight: pause (smooth stop, hold), resume, abort (→ LOITER),
return home (→ RTL); and a restarted companion that finds a mission it was flying."""

from __future__ import annotations

import math

import pymap3d
import pytest

from companion.testing import Companion, wait_for
from firmware_sitl.testing import THESIS_HOME

pytestmark = pytest.mark.integration
SPEEDUP = 2.0
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg


def _mission(length_m: float, v_max: float = 3.0, a_max: float = 1.5) -> dict:
    lat, lon, _ = pymap3d.enu2geodetic(0.0, length_m, 0.0, LAT0, LON0, 0.0)
    return {"name": "north", "planner": "minjerk", "limits": {"v_max_m_s": v_max,
                                                             "a_max_m_s2": a_max},
            "altitude_m": 3.0, "finish": "hold",
            "vehicles": [{"sysid": 1, "waypoints": [{"lat": LAT0, "lon": LON0},
                                                    {"lat": float(lat), "lon": float(lon)}]}]}


def _speed(c: Companion) -> float:
    v = c.service.autopilot(1).summary()["velocity_ned_m_s"]
    return math.hypot(v[0], v[1])


def test_pause_resume_abort_then_return_home(sitl_factory, tmp_path) -> None:
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    with Companion(autopilots=[sitl[0].pymavlink_url], speedup=SPEEDUP,
                   state_dir=tmp_path) as c:
        c.wait_ready([1])
        mid = c.http.post("/api/v1/missions", json=_mission(40.0)).json()["id"]
        c.http.post(f"/api/v1/missions/{mid}/start")
        wait_for(lambda: c.mission(mid)["progress"] > 0.25, 60.0, "a quarter")
        assert _speed(c) > 1.0
        r = c.http.post(f"/api/v1/missions/{mid}/pause")
        assert r.status_code == 200 and r.json()["state"] == "paused"
        wait_for(lambda: _speed(c) < 0.15, 10.0, "stopped while paused")
        p0 = c.mission(mid)["progress"]
        c.service.clock.sleep(2.0)
        assert c.mission(mid)["progress"] == pytest.approx(p0, abs=1e-3)
        assert c.service.autopilot(1).mode == "GUIDED"  # the stream holds it
        assert c.mission(mid)["tracking_max_m"] < 0.5  # the stop followed the path
        assert c.http.post(f"/api/v1/missions/{mid}/resume").json()["state"] == "flying"
        wait_for(lambda: c.mission(mid)["progress"] > p0 + 0.1, 20.0, "moving again")
        r = c.http.post(f"/api/v1/missions/{mid}/abort")
        assert r.status_code == 200
        done = c.wait_state(mid, ("aborted",), 10.0)
        assert "LOITER" in done["reason"]
        wait_for(lambda: c.service.autopilot(1).mode == "LOITER", 5.0, "LOITER")
        assert c.http.post(f"/api/v1/missions/{mid}/resume").status_code == 409

        mid2 = c.http.post("/api/v1/missions", json=_mission(-10.0)).json()["id"]
        c.http.post(f"/api/v1/missions/{mid2}/start")  # from the air: no take-off
        wait_for(lambda: c.mission(mid2)["phase"] == "tracking", 20.0, "tracking")
        assert c.http.post(f"/api/v1/missions/{mid2}/return-home").status_code == 200
        c.wait_state(mid2, ("aborted",), 10.0)
        wait_for(lambda: c.service.autopilot(1).mode == "RTL", 5.0, "RTL")
        # a third mission, caught "flying" by a restart
        mid3 = c.http.post("/api/v1/missions", json=_mission(5.0)).json()["id"]
        c.service.store.update(mid3, state="flying", phase="tracking")
    with Companion(autopilots=[sitl[0].pymavlink_url], speedup=SPEEDUP,
                   state_dir=tmp_path) as again:
        states = {m["id"]: m for m in again.http.get("/api/v1/missions").json()}
        assert states[mid]["state"] == "aborted" and states[mid2]["state"] == "aborted"
        assert states[mid3]["state"] == "failed" and states[mid3]["previous_state"] == "flying"
        assert "restarted" in states[mid3]["reason"]
        assert again.http.post(f"/api/v1/missions/{mid3}/start").status_code == 409


def test_deviation_replans_and_mode_takeover_stops_the_stream(sitl_factory) -> None:
    """A horizontal acceleration limit of 0.5 m/s² (ACC_MAX_XY, set by another GCS link) makes
    the vehicle fall behind a 3 m/s² trajectory: beyond 1.5 m the companion stops, replans
    from where the vehicle is, and goes on. Then that GCS switches the vehicle to LOITER: the
    companion stops streaming instead of fighting it."""
    from pymavlink import mavutil

    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    other = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=250)

    def acc_max(value: float) -> None:
        other.mav.param_set_send(1, 1, b"ACC_MAX_XY", value, 9)

    try:
        with Companion(autopilots=[sitl[0].pymavlink_url], speedup=SPEEDUP) as c:
            c.wait_ready([1])
            mid = c.http.post("/api/v1/missions", json=_mission(60.0, 5.0, 3.0)).json()["id"]
            acc_max(0.5)
            c.http.post(f"/api/v1/missions/{mid}/start")
            wait_for(lambda: c.mission(mid)["replans"] >= 1, 60.0, "a replan")
            acc_max(5.0)
            m = c.mission(mid)
            assert any("deviates" in e for e in m["events"]), m["events"]
            wait_for(lambda: c.mission(mid)["phase"] == "tracking" and
                     c.mission(mid)["progress"] > 0.2, 30.0, "tracking the new plan")
            other.mav.command_long_send(1, 1, 176, 0, 1, 5, 0, 0, 0, 0, 0)  # LOITER
            done = c.wait_state(mid, ("failed", "done", "aborted"), 20.0)
            assert done["state"] == "failed" and "left GUIDED for LOITER" in done["reason"]
            c.service.clock.sleep(1.0)
            assert c.service.autopilot(1).mode == "LOITER"  # nobody switched it back
    finally:
        other.close()
