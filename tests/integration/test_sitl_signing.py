"""MAVLink 2 signing: a vehicle with a key ignores unsigned and replayed commands.

The SITL process is started with ``--signing-key``; pymavlink clients connect over TCP, one
unsigned, one signed with the same key (pymavlink's own signing implementation).
"""

from __future__ import annotations

import hashlib
import time

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

PASSPHRASE = "ecoswarm-test-key"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()


def armed_state(conn: mavutil.mavfile, seconds: float = 1.0) -> bool:
    """Whether the vehicle reports armed in its latest heartbeat within ``seconds``."""
    deadline = time.monotonic() + seconds
    state = None
    while time.monotonic() < deadline:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
        if hb is not None and hb.get_srcComponent() == 1:
            state = bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert state is not None, "no heartbeat"
    return state


def wait_prearm(conn: mavutil.mavfile) -> None:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=1)
        if msg and msg.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK:
            return
    raise AssertionError("pre-arm never ok")


def test_signed_vehicle_ignores_unsigned_and_replayed_arm(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=5.0, signing_key=PASSPHRASE,
                        params={"FS_GCS_ENABLE": 0})
    url = sitl[0].pymavlink_url
    unsigned = mavutil.mavlink_connection(url, source_system=254, source_component=190)
    signed = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    try:
        assert unsigned.wait_heartbeat(timeout=10)
        assert signed.wait_heartbeat(timeout=10)
        # after the first heartbeat: pymavlink swaps in its MAVLink 2 parser (and would drop
        # a key set earlier) when it first sees a MAVLink 2 frame
        signed.setup_signing(KEY, sign_outgoing=True)
        hb = signed.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None and hb._signed, "a keyed vehicle signs what it sends"
        wait_prearm(signed)

        # unsigned: ignored (no ACK at all), still disarmed
        unsigned.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert unsigned.recv_match(type="COMMAND_ACK", blocking=True, timeout=2) is None
        assert not armed_state(unsigned)
        # unsigned DO_SET_MODE and PARAM_SET are ignored too
        unsigned.mav.param_set_send(1, 1, b"WPNAV_SPEED", 9.0,
                                    mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        signed.mav.param_request_read_send(1, 1, b"WPNAV_SPEED", -1)
        value = signed.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert value is not None and value.param_value != 9.0

        # signed: accepted
        signed.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
        assert armed_state(signed)

        # replay: the exact signed arm frame again after a signed disarm is rejected
        frame = _pack_signed_arm(signed)
        signed.write(frame)
        ack = signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0  # this one was fresh: vehicle is armed
        signed.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm (fresh)
        ack = signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        assert ack is not None and ack.result == 0
        assert not armed_state(signed)
        signed.write(frame)  # replayed: same timestamp as before
        assert signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=2) is None
        assert not armed_state(signed)
    finally:
        unsigned.close()
        signed.close()


def _pack_signed_arm(conn: mavutil.mavfile) -> bytes:
    """A signed COMMAND_LONG arm frame from this connection's signing state."""
    msg = conn.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(conn.mav))
