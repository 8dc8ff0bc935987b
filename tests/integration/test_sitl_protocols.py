"""Protocol behaviour over real sockets against a SITL process, driven with pymavlink.

Covers: several TCP clients with their own stream rates, SET_MESSAGE_INTERVAL and legacy
REQUEST_DATA_STREAM, REQUEST_MESSAGE (AUTOPILOT_VERSION capabilities, HOME_POSITION),
COMMAND_ACK results (UNSUPPORTED, TEMPORARILY_REJECTED for a resent take-off in progress,
DENIED for NaN), DO_REPOSITION as COMMAND_INT, fence upload/download, a mission with the
navigation items ArduCopter flies (spline waypoint, loiter turns/unlimited, delay) accepted and
a time-of-day delay refused as unsupported, parameters (list with index and count, refusal
with a reason, persistence across a restart), MAVFTP NAK.
"""

from __future__ import annotations

import math
import struct
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_sitl.testing import command_long, connect, takeoff

pytestmark = pytest.mark.integration
M = mavutil.mavlink


def count_messages(conn: mavutil.mavfile, kind: str, seconds: float) -> int:
    """How many ``kind`` messages arrive in ``seconds`` of wall time (after draining)."""
    while conn.recv_match(blocking=False) is not None:
        pass
    n, deadline = 0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        if conn.recv_match(type=kind, blocking=True, timeout=0.1) is not None:
            n += 1
    return n


def sim_rate_hz(conn: mavutil.mavlink, seconds: float = 1.5) -> float:
    """ATTITUDE rate in simulated time, from time_boot_ms of what arrives in ``seconds``."""
    while conn.recv_match(blocking=False) is not None:
        pass
    stamps, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
        if msg is not None:
            stamps.append(msg.time_boot_ms)
    assert len(stamps) > 2
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


def test_rates_per_client_and_request_message(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    a = connect(sitl[0].pymavlink_url, source_system=201)
    b = connect(sitl[0].pymavlink_url, source_system=202)
    # a: ATTITUDE at 40 Hz (25 ms); b keeps the default 10 Hz
    assert command_long(a, 511, M.MAVLINK_MSG_ID_ATTITUDE, 25_000) == M.MAV_RESULT_ACCEPTED
    rate_a, rate_b = sim_rate_hz(a), sim_rate_hz(b)
    assert 35 < rate_a < 45 and 8 < rate_b < 12, (rate_a, rate_b)
    # GET_MESSAGE_INTERVAL reports it back
    a.mav.command_long_send(1, 1, 510, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    mi = a.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=3)
    assert mi is not None and mi.interval_us == 25_000
    # legacy REQUEST_DATA_STREAM: stop everything on b, then EXTRA1 (ATTITUDE) at 4 Hz
    b.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_ALL, 0, 0)
    time.sleep(0.3)
    b.recv_match(type="ATTITUDE", blocking=False)
    while b.recv_match(blocking=False) is not None:
        pass
    assert count_messages(b, "ATTITUDE", 1.0) == 0
    assert b.recv_match(type="HEARTBEAT", blocking=True, timeout=2) is not None
    b.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 4, 1)
    time.sleep(0.2)
    assert 3.5 < sim_rate_hz(b, 2.0) < 4.5
    # REQUEST_MESSAGE: AUTOPILOT_VERSION with the capability bits, HOME_POSITION
    assert command_long(a, 512, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    ver = a.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
    for bit in (4, 8, 128, 8192, 16384, 131072):
        assert ver.capabilities & bit, bit
    assert command_long(a, 512, M.MAVLINK_MSG_ID_HOME_POSITION) == 0
    home = a.recv_match(type="HOME_POSITION", blocking=True, timeout=3)
    assert abs(home.latitude * 1e-7 - 44.418163) < 1e-4
    assert command_long(a, 512, 9999) == M.MAV_RESULT_DENIED  # no such message
    a.close()
    b.close()


def test_command_results(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    conn = connect(sitl[0].pymavlink_url)
    assert command_long(conn, 31010) == M.MAV_RESULT_UNSUPPORTED
    assert command_long(conn, 400, math.nan) == M.MAV_RESULT_DENIED
    assert command_long(conn, 176, 1, 77) == M.MAV_RESULT_DENIED  # no custom mode 77
    assert command_long(conn, 22, 0, 0, 0, 0, 0, 0, 10) == M.MAV_RESULT_FAILED  # not armed
    text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=3)
    assert text is not None and "refused" in text.text.lower()
    # a resent duplicate (confirmation 1) of a take-off still climbing: TEMPORARILY_REJECTED
    takeoff_params = (0, 0, 0, 0, 0, 0, 30)
    from firmware_sitl.testing import wait_prearm

    wait_prearm(conn)
    assert command_long(conn, 176, 1, 4) == 0
    assert command_long(conn, 400, 1) == 0
    assert command_long(conn, 22, *takeoff_params) == 0
    result = command_long(conn, 22, *takeoff_params, confirmation=1)
    assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
    while (pos := conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=3)) \
            .relative_alt < 5000:
        pass
    # DO_REPOSITION as COMMAND_INT (MAVSDK's goto): relative altitude frame
    lat, lon = 44.418163 + 20 / 111_320, 26.086555
    conn.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 192, 0, 0,
                              -1, 1, 0, math.nan, round(lat * 1e7), round(lon * 1e7), 12.0)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3,
                          condition="COMMAND_ACK.command==192")
    assert ack is not None and ack.result == 0
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        pos = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
        if pos is not None and abs(pos.x - 20) < 1.5 and abs(pos.z + 12) < 1.0:
            break
    else:
        raise AssertionError("DO_REPOSITION did not bring the vehicle 20 m north at 12 m")
    conn.close()


def _upload(conn: mavutil.mavfile, items: list, mission_type: int) -> int:
    conn.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=5)
        assert msg is not None, "mission upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return int(msg.type)
        conn.mav.send(items[msg.seq])


def _download(conn: mavutil.mavfile, mission_type: int) -> list:
    conn.mav.mission_request_list_send(1, 1, mission_type)
    count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
    out = []
    for seq in range(count.count):
        conn.mav.mission_request_int_send(1, 1, seq, mission_type)
        out.append(conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=5))
    conn.mav.mission_ack_send(1, 1, 0, mission_type)
    return out


def test_fence_upload_download_and_clear(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    conn = connect(sitl[0].pymavlink_url)
    lat0, lon0 = 44.418163, 26.086555
    square = [(lat0 + a * 2e-4, lon0 + b * 2e-4) for a, b in ((1, 1), (1, 2), (2, 2), (2, 1))]
    items = [M.MAVLink_mission_item_int_message(1, 1, i, 5, 5002, 0, 1, 4, 0, 0, 0,
                                                round(la * 1e7), round(lo * 1e7), 0, 1)
             for i, (la, lo) in enumerate(square)]
    items.append(M.MAVLink_mission_item_int_message(1, 1, 4, 5, 5004, 0, 1, 15.0, 0, 0, 0,
                                                    round((lat0 - 3e-4) * 1e7),
                                                    round(lon0 * 1e7), 0, 1))
    assert _upload(conn, items, M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_ACCEPTED
    back = _download(conn, M.MAV_MISSION_TYPE_FENCE)
    assert [(it.command, it.x, it.y) for it in back] == [(it.command, it.x, it.y)
                                                         for it in items]
    assert back[4].param1 == 15.0
    # a polygon with a wrong vertex count is refused with a reason
    bad = items[:3]
    assert _upload(conn, bad, M.MAV_MISSION_TYPE_FENCE) != M.MAV_MISSION_ACCEPTED
    conn.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert _download(conn, M.MAV_MISSION_TYPE_FENCE) == []
    conn.close()


def test_mission_upload_with_arducopter_navigation_items(sitl_factory) -> None:
    """QGC/MAVProxy missions with NAV_SPLINE_WAYPOINT, LOITER_TURNS, LOITER_UNLIM and DELAY
    are accepted and read back; NAV_DELAY until a time of day is MAV_MISSION_UNSUPPORTED."""
    sitl = sitl_factory(instances=1, speedup=2.0, params={"FS_GCS_ENABLE": 0})
    conn = connect(sitl[0].pymavlink_url)
    lat0, lon0 = 44.418163, 26.086555

    def item(seq: int, cmd: int, p: tuple, north_m: float = 0.0, frame: int = 6):
        lat = 0 if frame == 2 else round((lat0 + north_m / 111_320) * 1e7)
        lon = 0 if frame == 2 else round(lon0 * 1e7)
        return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, *p, lat, lon,
                                                  0 if frame == 2 else 15.0, 0)

    items = [item(0, 16, (0, 0, 0, 0), frame=0), item(1, 22, (0, 0, 0, 0)),
             item(2, 82, (0, 0, 0, 0), 40.0), item(3, 18, (2, 0, -12.0, 0), 80.0),
             item(4, 93, (3, -1, -1, -1), frame=2), item(5, 17, (0, 0, 0, 0), 20.0)]
    assert _upload(conn, items, M.MAV_MISSION_TYPE_MISSION) == M.MAV_MISSION_ACCEPTED
    back = _download(conn, M.MAV_MISSION_TYPE_MISSION)
    assert [(it.command, it.param1, it.param3) for it in back] == \
        [(it.command, it.param1, it.param3) for it in items]
    bad = items[:2] + [item(2, 93, (-1, 12, 30, 0), frame=2)]
    assert _upload(conn, bad, M.MAV_MISSION_TYPE_MISSION) == M.MAV_MISSION_UNSUPPORTED
    conn.close()


def _all_params(conn: mavutil.mavfile) -> dict[str, tuple[float, int, int]]:
    conn.mav.param_request_list_send(1, 1)
    got: dict[str, tuple[float, int, int]] = {}
    while True:
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
        if msg is None:
            return got
        got[msg.param_id] = (msg.param_value, msg.param_index, msg.param_count)
        if len(got) == msg.param_count:
            return got


def test_params_list_set_refuse_persist_and_ftp_nak(sitl_factory, tmp_path: Path) -> None:
    state = tmp_path / "state"
    sitl = sitl_factory(instances=1, speedup=2.0, state_dir=state)
    conn = connect(sitl[0].pymavlink_url)
    params = _all_params(conn)
    count = next(iter(params.values()))[2]
    assert len(params) == count > 30
    assert sorted(v[1] for v in params.values()) == list(range(count))
    assert all(len(name) <= 16 for name in params)
    conn.mav.param_set_send(1, 1, b"WPNAV_SPEED", 6.5, M.MAV_PARAM_TYPE_REAL32)
    value = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert value.param_id == "WPNAV_SPEED" and value.param_value == 6.5
    conn.mav.param_set_send(1, 1, b"WPNAV_SPEED", 500.0, M.MAV_PARAM_TYPE_REAL32)
    text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=3)
    assert text is not None and "WPNAV_SPEED" in text.text
    value = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert value.param_value == 6.5
    # MAVFTP: a quick NAK (opcode 129) so GCSes fall back to the parameter protocol
    payload = struct.pack("<HBBBBBBI", 7, 0, 4, 0, 0, 0, 0, 0) + b"@PARAM/param.pck"
    conn.mav.file_transfer_protocol_send(0, 1, 1, list(payload.ljust(251, b"\0")))
    ftp = conn.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=3)
    seq, _, opcode, size, req = struct.unpack_from("<HBBBB", bytes(ftp.payload))
    assert (seq, opcode, size, req) == (8, 129, 1, 4)
    conn.close()
    sitl.stop()
    # the same sysid in the same state directory starts with the value it had
    again = sitl_factory(instances=1, speedup=2.0, state_dir=state)
    conn = connect(again[0].pymavlink_url)
    conn.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
    value = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert value.param_value == 6.5
    assert (state / "params_sysid1.json").exists()
    conn.close()


def test_two_instances_ports_and_sysids(sitl_factory) -> None:
    sitl = sitl_factory(instances=2, speedup=2.0)
    assert [s.sysid for s in sitl.instances] == [1, 2]
    for inst in sitl.instances:
        conn = connect(inst.pymavlink_url)
        assert conn.target_system == inst.sysid
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        conn.close()


def test_guided_takeoff_helper(sitl_vehicle) -> None:
    conn = connect(sitl_vehicle.pymavlink_url)
    takeoff(conn, 5.0)
    hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & 8  # GUIDED_ENABLED
    assert hb.system_status == M.MAV_STATE_ACTIVE
    ext = conn.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=3)
    # the last half metre of the climb may still report TAKEOFF
    assert ext.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_TAKEOFF)
    conn.close()
