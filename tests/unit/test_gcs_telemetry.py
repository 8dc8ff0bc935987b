"""Telemetry pieces without sockets: state folding, fan-out to subscribers, .tlog round trip."""

from __future__ import annotations

import asyncio
import json

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.telemetry.hub import SUBSCRIBER_QUEUE, TelemetryHub
from gcs.telemetry.link import MavLink
from gcs.telemetry.state import VehicleState
from gcs.tlog import iter_tlog, read_track, write_frame

pytestmark = pytest.mark.unit


def vehicle_frames(n: int = 5) -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=3, srcComponent=1)
    out = [mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                | M.MAV_MODE_FLAG_SAFETY_ARMED, 3, M.MAV_STATE_ACTIVE).pack(mav)]
    for k in range(n):
        out.append(mav.global_position_int_encode(1000 * k, int(44.4 * 1e7) + 100 * k,
                                                  int(26.0 * 1e7), 90_000, 10_000 + k, 300,
                                                  400, -100, 9000).pack(mav))
    out.append(mav.sys_status_encode(0, 0, 0, 500, 12_000, 1500, 80, 0, 0, 0, 0, 0, 0)
               .pack(mav))
    return out


def test_state_folds_messages() -> None:
    mav = M.MAVLink(None)
    s = VehicleState(3, "test")
    for raw in vehicle_frames():
        for m in mav.parse_buffer(raw) or []:
            s.apply(m, 1.0)
    assert s.mode == "AUTO" and s.armed and s.system_status == "ACTIVE"
    assert s.lat == pytest.approx(44.40004) and s.relative_alt_m == pytest.approx(10.004)
    assert s.ground_speed_m_s == pytest.approx(5.0) and s.climb_m_s == pytest.approx(1.0)
    assert s.heading_deg == 90 and s.battery_v == 12.0 and s.battery_pct == 80
    assert s.power_w == pytest.approx(180.0)
    snap = s.snapshot(1.5)
    assert snap["connected"] and json.dumps(snap)


def test_fan_out_to_every_subscriber_keeps_the_latest_snapshot_per_vehicle() -> None:
    async def run() -> None:
        hub = TelemetryHub([], request_rate_hz=0)
        link = MavLink("udpin:127.0.0.1:9", 255, 190, hub._on_message)
        subs = [hub.subscribe() for _ in range(3)]
        frames = vehicle_frames(SUBSCRIBER_QUEUE + 10)
        for raw in frames:
            link.feed(raw)
        assert 3 in hub.vehicles
        for sub in subs:  # one slot for the one vehicle: every older snapshot was replaced
            assert len(sub) == 1 and sub.coalesced >= len(frames) - 2
            (last,) = [json.loads(t) for t in sub.drain()]
            assert last["vehicle"]["sysid"] == 3 and last["vehicle"]["armed"]
            n = SUBSCRIBER_QUEUE + 10  # the newest position
            assert last["vehicle"]["lat"] == pytest.approx(44.4 + (n - 1) * 1e-5)
        for k in range(SUBSCRIBER_QUEUE + 5):  # other messages: a bounded FIFO
            subs[0].put(json.dumps({"type": "note", "k": k}))
        assert len(subs[0]) == SUBSCRIBER_QUEUE and subs[0].dropped == 5
    asyncio.run(run())


def test_tlog_round_trip_and_track(tmp_path) -> None:  # noqa: ANN001
    path = tmp_path / "f.tlog"
    with open(path, "wb") as f:
        for k, raw in enumerate(vehicle_frames()):
            write_frame(f, raw, 1_700_000_000.0 + 0.1 * k)
    data = path.read_bytes()
    assert int.from_bytes(data[:8], "big") == 1_700_000_000_000_000
    msgs = list(iter_tlog(data))
    assert [m.get_type() for _, m in msgs][:2] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
    track = read_track(data, 3)
    assert len(track) == 5 and track[0]["mode"] == "AUTO" and track[-1]["t_s"] == 0.4
    from pymavlink import mavutil  # pymavlink itself reads our logs
    log = mavutil.mavlink_connection(str(path))
    m = log.recv_match(type="GLOBAL_POSITION_INT")
    assert m is not None and m.get_srcSystem() == 3
    assert abs(log._timestamp - 1_700_000_000.1) < 1e-3
