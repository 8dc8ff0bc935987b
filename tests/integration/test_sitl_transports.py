"""Transports of a SITL process: UDP out to a GCS, UDP in, serial over a pty pair.

Each test plays the other end with a plain socket or file descriptor and a pymavlink parser,
checks the heartbeat identity, and gets a COMMAND_ACK back over the same transport.
"""

from __future__ import annotations

import os
import select
import socket
import time
import tty

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

pytestmark = pytest.mark.integration
M = mavlink2


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parser() -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    return mav


def _read_until(read, mav: mavlink2.MAVLink, kind: str, timeout_s: float = 5.0):
    """The next ``kind`` message; messages parsed but not yet asked for stay queued."""
    pending: list = mav.__dict__.setdefault("_pending", [])
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        while pending:
            msg = pending.pop(0)
            if msg.get_type() == kind:
                return msg
        data = read()
        if data:
            pending.extend(mav.parse_buffer(data) or [])
    raise AssertionError(f"no {kind} within {timeout_s} s")


def _arm_ack_cmd(mav: mavlink2.MAVLink) -> bytes:
    return mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)  # capabilities


def test_udp_out_to_a_gcs(sitl_factory) -> None:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.2)
    port = gcs.getsockname()[1]
    sitl_factory(instances=1, speedup=2.0, extra_args=["--udp-out", f"127.0.0.1:{port}"])
    mav = _parser()
    sender: list[tuple[str, int]] = []

    def read() -> bytes:
        try:
            data, addr = gcs.recvfrom(65536)
        except TimeoutError:
            return b""
        sender[:] = [addr]
        return data

    hb = _read_until(read, mav, "HEARTBEAT")
    assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR)
    gcs.sendto(_arm_ack_cmd(mav), sender[0])
    ack = _read_until(read, mav, "COMMAND_ACK")
    assert ack.command == 520 and ack.result == 0
    assert _read_until(read, mav, "AUTOPILOT_VERSION") is not None
    gcs.close()


def test_udp_in(sitl_factory) -> None:
    port = _free_udp_port()
    sitl_factory(instances=1, speedup=2.0, extra_args=["--udp-in", f"127.0.0.1:{port}"])
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(0.2)
    mav = _parser()
    # the vehicle learns our address from what we send, then streams to us
    client.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0, 3).pack(mav), ("127.0.0.1", port))

    def read() -> bytes:
        try:
            return client.recvfrom(65536)[0]
        except TimeoutError:
            return b""

    assert _read_until(read, mav, "HEARTBEAT").autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    client.sendto(_arm_ack_cmd(mav), ("127.0.0.1", port))
    assert _read_until(read, mav, "COMMAND_ACK").result == 0
    client.close()


def test_serial_over_a_pty_pair(sitl_factory) -> None:
    pytest.importorskip("serial")
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    device = os.ttyname(slave)
    sitl = sitl_factory(instances=1, speedup=2.0, extra_args=["--serial", f"{device}:57600"])
    mav = _parser()

    def read() -> bytes:
        ready, _, _ = select.select([master], [], [], 0.2)
        return os.read(master, 4096) if ready else b""

    try:
        hb = _read_until(read, mav, "HEARTBEAT")
        assert hb.get_srcSystem() == sitl[0].sysid
        os.write(master, _arm_ack_cmd(mav))
        assert _read_until(read, mav, "COMMAND_ACK").result == 0
        assert _read_until(read, mav, "AUTOPILOT_VERSION").capabilities & 8192
    finally:
        os.close(master)
        os.close(slave)
