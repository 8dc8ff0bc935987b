"""Link faults mid-mission, each ending safely as documented, and a full mission over a
57600-baud serial link (a pty pair joined by a baud-limited relay)."""

from __future__ import annotations

import pymap3d
import pytest
from pymavlink import mavutil

from companion.testing import Companion, Gcs, PtyBridge, TcpRelay, wait_for
from firmware_sitl.testing import THESIS_HOME

pytestmark = pytest.mark.integration
SPEEDUP = 2.0  # the serial test: 57600 baud carries 25 Hz setpoints + telemetry up to ~2x
FAST = 3.0  # the fault tests assert outcomes, not tracking accuracy
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg


def line_mission(length_m: float = 20.0, v_max: float = 3.0, finish: str = "land") -> dict:
    lat, lon, _ = pymap3d.enu2geodetic(length_m, 0.0, 0.0, LAT0, LON0, 0.0)
    return {"name": "line", "planner": "minsnap", "limits": {"v_max_m_s": v_max,
                                                            "a_max_m_s2": 1.5},
            "altitude_m": 3.0, "finish": finish,
            "vehicles": [{"sysid": 1, "waypoints": [{"lat": LAT0, "lon": LON0},
                                                    {"lat": float(lat), "lon": float(lon)}]}]}


def _start(c: Companion, body: dict) -> str:
    r = c.http.post("/api/v1/missions", json=body)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    assert c.http.post(f"/api/v1/missions/{mid}/start").status_code == 200
    return mid


def _progress(c: Companion, mid: str, at_least: float) -> None:
    try:
        wait_for(lambda: c.mission(mid)["progress"] >= at_least, 60.0, f"progress {at_least}")
    except TimeoutError as exc:  # say where the mission got stuck
        m = c.mission(mid)
        raise AssertionError(f"{exc}: {m['state']} {m['phase']} {m.get('reason')} "
                             f"{m['events'][-5:]}") from None


def test_full_mission_over_serial_57600(sitl_factory) -> None:
    bridge = PtyBridge(57600)
    try:
        sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                     extra_args=["--serial", f"{bridge.device_a}:57600"])
        with Companion(autopilots=[f"serial:{bridge.device_b}:57600"], speedup=SPEEDUP,
                       position_rate_hz=10.0) as c:
            c.wait_ready([1])
            mid = _start(c, line_mission(12.0))
            done = c.wait_state(mid, ("done", "failed", "aborted"), 90.0)
            assert done["state"] == "done", done
            assert done["tracking_rms_m"] < 0.2, done
            ap = c.service.autopilot(1)
            wait_for(lambda: ap.landed and not ap.armed, 40.0, "landed over serial")
        wall = c.service.clock.wall_s(1.0)
        assert bridge.bytes[0] > 0 and bridge.bytes[1] > 0
        print(f"\nserial: {bridge.bytes[0]} B up, {bridge.bytes[1]} B down, rms "
              f"{done['tracking_rms_m']:.3f} m ({wall:.2f} wall s per vehicle s)")
    finally:
        bridge.close()


def test_autopilot_link_lost_stream_stops_vehicle_loiters(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=FAST, params={"FS_GCS_ENABLE": 0})
    relay = TcpRelay((sitl[0].host, sitl[0].tcp_port))
    watch = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=200)
    try:
        with Companion(autopilots=[relay.uri], speedup=FAST) as c:
            c.wait_ready([1])
            mid = _start(c, line_mission(30.0))
            _progress(c, mid, 0.3)
            relay.cut()
            done = c.wait_state(mid, ("failed", "done", "aborted"), 20.0)
            assert done["state"] == "failed" and "link to sysid 1 lost" in done["reason"]
            health = c.http.get("/api/v1/health").json()
            assert health["vehicles"][0]["connected"] is False
            # the vehicle, on its own: GUIDED stream stale 3 s -> LOITER, and holds there
            texts: list[str] = []

            def loiter() -> object:
                msg = watch.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True,
                                       timeout=1)
                if msg is not None and msg.get_type() == "STATUSTEXT":
                    texts.append(msg.text)
                    return None
                return msg if msg is not None and msg.custom_mode == 5 else None

            hb = wait_for(loiter, 15.0, "LOITER on the vehicle")
            assert hb.base_mode & 128  # still armed, flying, holding

            def stale_said() -> object:  # the text may follow the LOITER heartbeat
                said = [t for t in texts if "stale" in t]
                if not said:
                    msg = watch.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
                    if msg is not None:
                        texts.append(msg.text)
                return said or None

            said = wait_for(stale_said, 5.0, "a STATUSTEXT saying the GUIDED stream went stale")
            print("\nvehicle said:", said)
    finally:
        relay.close()
        watch.close()


@pytest.mark.parametrize("action", ["rtl", "continue"])
def test_gcs_link_lost(sitl_factory, action: str) -> None:
    """FS_GCS_ENABLE=0 on the vehicle, so what happens is the companion's doing."""
    sitl = sitl_factory(instances=1, speedup=FAST, params={"FS_GCS_ENABLE": 0})
    gcs = Gcs(heartbeat_hz=8.0)  # ≥ 2 per vehicle second at 3x
    try:
        with Companion(autopilots=[sitl[0].pymavlink_url], gcs=[gcs.uri], speedup=FAST,
                       gcs_loss_action=action) as c:
            c.wait_ready([1])
            wait_for(lambda: c.service.gcs_state() == "connected", 10.0, "GCS heartbeats")
            mid = _start(c, line_mission(20.0, finish="hold"))
            _progress(c, mid, 0.2)
            gcs.silence()
            if action == "rtl":
                done = c.wait_state(mid, ("aborted", "failed", "done"), 30.0)
                assert done["state"] == "aborted" and "GCS link lost" in done["reason"], done
                ap = c.service.autopilot(1)
                wait_for(lambda: ap.mode == "RTL", 10.0, "RTL")
            else:
                done = c.wait_state(mid, ("done", "failed", "aborted"), 60.0)
                assert done["state"] == "done", done
                assert any("GCS link lost: continuing" in e for e in done["events"]), done
            assert c.http.get("/api/v1/health").json()["gcs_link"] == "lost"
    finally:
        gcs.close()
