"""Routing through the companion (GCS on UDP ↔ SITL on TCP) and the HTTP API contract."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from companion.testing import Companion, Gcs, wait_for, wp4_waypoints

pytestmark = pytest.mark.integration
SPEEDUP = 2.0


@pytest.fixture
def rig(sitl_factory):
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    gcs = Gcs(heartbeat_hz=5.0)
    with Companion(autopilots=[sitl[0].pymavlink_url], gcs=[gcs.uri], speedup=SPEEDUP) as c:
        c.wait_ready([1])
        yield c, gcs
    gcs.close()


def test_gcs_sees_vehicle_and_companion_and_commands_pass(rig) -> None:
    c, gcs = rig
    hb = gcs.wait_message("HEARTBEAT", lambda x: x.get_srcComponent() == 1, 5.0)
    assert hb.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.get_srcSystem() == 1
    own = gcs.wait_message("HEARTBEAT", lambda x: x.get_srcComponent() == 191, 5.0)
    assert own.type == m.MAV_TYPE_ONBOARD_CONTROLLER
    wait_for(lambda: c.service.gcs_state() == "connected", 5.0, "GCS heartbeat seen")
    mark = len(gcs.messages)
    with gcs.lock:
        gcs.conn.mav.command_long_send(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                       m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    ack = gcs.wait_message("COMMAND_ACK", lambda x: x.command == m.MAV_CMD_REQUEST_MESSAGE,
                           5.0, mark)
    assert ack.result == m.MAV_RESULT_ACCEPTED and ack.target_system == 255
    gcs.wait_message("AUTOPILOT_VERSION", after=mark)


def test_no_frame_dropped_or_duplicated(rig) -> None:
    """Every frame reaches the GCS once: 40 parameter reads get exactly 40 answers, and the
    streams the SITL schedules at a fixed interval (ATTITUDE 10 Hz,
    LOCAL_POSITION_NED 25 Hz as the companion asks) arrive with no step missing or repeated.
    (The SITL does not number its frames, so sequence numbers cannot tell.)"""
    import time

    c, gcs = rig
    gcs.wait_message("HEARTBEAT", lambda x: x.get_srcComponent() == 1, 5.0)
    wait_for(lambda: c.service.gcs_state() == "connected", 5.0, "GCS heartbeat seen")
    time.sleep(1.0)  # the companion's own rate requests are done
    mark = len(gcs.messages)
    for i in range(40):
        with gcs.lock:
            gcs.conn.mav.param_request_read_send(1, 1, b"", i)
        time.sleep(0.01)
    time.sleep(2.0)
    got = [x for x in gcs.messages[mark:] if x.get_srcSystem() == 1 and
           x.get_srcComponent() == 1]
    answers = [x.param_index for x in got if x.get_type() == "PARAM_VALUE"]
    assert sorted(answers) == list(range(40))
    for kind, step_ms in (("ATTITUDE", 100), ("LOCAL_POSITION_NED", 40)):
        t = [x.time_boot_ms for x in got if x.get_type() == kind]
        steps = sorted({b - a for a, b in zip(t, t[1:], strict=False)})
        # the SITL emits on 20 ms service ticks: a step is the interval ± one tick; a drop
        # would show as about twice it, a duplicate as 0
        assert len(t) > 20 and 0.5 * step_ms < steps[0] and steps[-1] < 1.5 * step_ms, \
            (kind, len(t), steps)


def test_api_contract(rig) -> None:
    c, _ = rig
    http = c.http
    spec = http.get("/openapi.json").json()
    for path in ("/api/v1/health", "/api/v1/vehicles", "/api/v1/plans", "/api/v1/missions",
                 "/api/v1/missions/{mission_id}/start", "/api/v1/missions/{mission_id}/pause",
                 "/api/v1/missions/{mission_id}/resume", "/api/v1/missions/{mission_id}/abort",
                 "/api/v1/missions/{mission_id}/return-home",
                 "/api/v1/missions/{mission_id}/obstacles"):
        assert path in spec["paths"], path
    health = http.get("/api/v1/health").json()
    assert health["status"] == "ok" and health["vehicles"][0]["sysid"] == 1
    assert health["vehicles"][0]["connected"] and health["gcs_link"] == "connected"
    (veh,) = http.get("/api/v1/vehicles").json()
    assert veh["mode"] == "STABILIZE" and not veh["armed"]
    assert abs(veh["lat"] - 44.418163) < 1e-4 and abs(veh["lon"] - 26.086555) < 1e-4
    good = {"name": "wp4", "planner": "minsnap", "limits": {"v_max_m_s": 3, "a_max_m_s2": 1.5},
            "safety_distance_m": 1.0, "altitude_m": 3, "finish": "land",
            "vehicles": [{"sysid": 1, "waypoints": wp4_waypoints()}]}
    plan = http.post("/api/v1/plans", json=good)
    assert plan.status_code == 200, plan.text
    v = plan.json()["vehicles"][0]
    assert v["duration_s"] > 10 and 150 < v["mean_power_w"] < 260 and len(v["path"]) > 10
    created = http.post("/api/v1/missions", json=good)
    assert created.status_code == 201 and created.json()["state"] == "planned"
    mid = created.json()["id"]
    assert http.get(f"/api/v1/missions/{mid}").json()["state"] == "planned"
    assert http.post(f"/api/v1/missions/{mid}/pause").status_code == 409

    def bad(mutate, field: str) -> None:
        import copy
        import json

        body = copy.deepcopy(good)
        mutate(body)
        r = http.post("/api/v1/missions", content=json.dumps(body),
                      headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        locs = [".".join(str(p) for p in d["loc"]) for d in r.json()["detail"]]
        assert any(field in loc for loc in locs), (field, locs)

    bad(lambda b: b["vehicles"][0]["waypoints"][1].update(lat=math.nan), "waypoints.1.lat")
    bad(lambda b: b["vehicles"][0]["waypoints"][2].update(lon=181.0), "waypoints.2.lon")
    bad(lambda b: b["vehicles"][0].update(waypoints=[]), "vehicles.0.waypoints")
    bad(lambda b: b["vehicles"][0].update(sysid=7), "vehicles.0.sysid")
    bad(lambda b: b["limits"].update(v_max_m_s=math.inf), "limits.v_max_m_s")
    bad(lambda b: b.update(planner="warp"), "planner")


def test_cli_serves_the_api(sitl_factory, tmp_path) -> None:
    import subprocess
    import sys

    import httpx

    from companion.server import free_port

    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "ecoswarm.cli", "companion", "--autopilot",
                             sitl[0].pymavlink_url, "--api", f"127.0.0.1:{port}",
                             "--state-dir", str(tmp_path), "--speedup", str(SPEEDUP)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        def health() -> dict | None:
            try:
                h = httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).json()
            except httpx.HTTPError:
                return None
            return h if h["vehicles"][0]["connected"] else None

        h = wait_for(health, 60.0, "the CLI's API")  # the planners' imports: ~25 s on 2 busy cores
        assert h["vehicles"][0]["sysid"] == 1 and h["gcs_link"] == "none"
        assert "/api/v1/missions" in httpx.get(f"http://127.0.0.1:{port}/openapi.json").json()[
            "paths"]
    finally:
        proc.terminate()
        assert proc.wait(10) == 0
    bad = subprocess.run([sys.executable, "-m", "companion.cli", "--autopilot", "bogus"],
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "bogus" in bad.stderr


def test_autopilot_over_udpin(sitl_factory) -> None:
    """The SITL sends to a UDP port (as ArduPilot SITL does to 14550); the companion listens."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with Companion(autopilots=[f"udpin:127.0.0.1:{port}"], speedup=SPEEDUP) as c:
        sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                     extra_args=["--udp-out", f"127.0.0.1:{port}"])
        c.wait_ready([1])
        ap = c.service.autopilot(1)
        ap.set_mode("GUIDED")  # commands go back over the same UDP path
        assert ap.mode == "GUIDED"
