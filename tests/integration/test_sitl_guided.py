"""A pymavlink GUIDED flight: position + velocity + acceleration setpoints streamed at 50 Hz.

The SITL runs at 1x so that 50 Hz on the wall clock is 50 Hz in simulated time. The client
flies a 10 m-radius circle at 8 m with SET_POSITION_TARGET_LOCAL_NED (type_mask 0x0C00:
position, velocity and acceleration used, yaw and yaw rate ignored) and checks the tracking
error in LOCAL_POSITION_NED; then a velocity-only stream (0x0DC7) and a NaN setpoint that
must be refused with a STATUSTEXT while the vehicle keeps flying.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

RATE_HZ = 50.0
RADIUS_M = 10.0
OMEGA_RAD_S = 0.4  # 4 m/s around the circle, 1.6 m/s^2 centripetal
ALT_M = 8.0  # low: the take-off at 1x is wall time; the circle is what is measured
STREAM_S = 10.0
MASK_PVA = 0x0C00
MASK_VEL = 0x0DC7


def connect(url: str) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    assert conn.wait_heartbeat(timeout=10) is not None
    return conn


def command(conn: mavutil.mavfile, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, 1, cmd, 0, *p)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5,
                          condition=f"COMMAND_ACK.command=={cmd}")
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return int(ack.result)


def wait_prearm(conn: mavutil.mavfile, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=1)
        if msg and msg.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK:
            return
    raise AssertionError("pre-arm checks never passed")


def take_off(conn: mavutil.mavfile, alt_m: float) -> None:
    wait_prearm(conn)
    assert command(conn, 176, 1, 4) == 0  # DO_SET_MODE GUIDED
    assert command(conn, 400, 1) == 0  # arm
    assert command(conn, 22, 0, 0, 0, 0, 0, 0, alt_m) == 0  # NAV_TAKEOFF
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1)
        if pos is not None and pos.relative_alt > (alt_m - 0.5) * 1000:
            return
    raise AssertionError("take-off did not reach its altitude")


def circle(t: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Position, velocity, acceleration NED of the circle centred 10 m north of home."""
    a = OMEGA_RAD_S * t
    c, s = math.cos(a), math.sin(a)
    pos = (RADIUS_M - RADIUS_M * c, RADIUS_M * s, -ALT_M)
    vel = (RADIUS_M * OMEGA_RAD_S * s, RADIUS_M * OMEGA_RAD_S * c, 0.0)
    acc = (RADIUS_M * OMEGA_RAD_S**2 * c, -RADIUS_M * OMEGA_RAD_S**2 * s, 0.0)
    return pos, vel, acc


def latest(conn: mavutil.mavfile, kind: str):
    """The newest message of a kind: drain what is queued, else wait for the next."""
    last = None
    while (msg := conn.recv_match(type=kind, blocking=False)) is not None:
        last = msg
    return last or conn.recv_match(type=kind, blocking=True, timeout=2)


def send_target(conn: mavutil.mavfile, mask: int, pos, vel, acc) -> None:
    conn.mav.set_position_target_local_ned_send(
        0, conn.target_system, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask,
        *pos, *vel, *acc, 0.0, 0.0)


def test_guided_50hz_position_velocity_acceleration(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=1.0, params={"FS_GCS_ENABLE": 0})
    conn = connect(sitl[0].pymavlink_url)
    take_off(conn, ALT_M)
    # the circle starts where the climb ended; stream 10 s of it (2/3 of a lap)
    t0 = time.monotonic()
    errors: list[float] = []
    sent = 0
    while (now := time.monotonic() - t0) < STREAM_S:
        pos, vel, acc = circle(now)
        send_target(conn, MASK_PVA, pos, vel, acc)
        sent += 1
        while (msg := conn.recv_match(type="LOCAL_POSITION_NED", blocking=False)) is not None:
            if now > 3.0:  # after the initial velocity step (hover -> 4 m/s) has settled
                ref, _, _ = circle(now)
                errors.append(math.dist((msg.x, msg.y, msg.z), ref))
        time.sleep(max(0.0, t0 + sent / RATE_HZ - time.monotonic()))
    assert sent >= 0.95 * STREAM_S * RATE_HZ
    assert errors, "no LOCAL_POSITION_NED while streaming"
    assert max(errors) < 2.0, f"tracking error up to {max(errors):.2f} m"
    assert sum(errors) / len(errors) < 1.0

    # velocity only (0x0DC7): 2 m/s east for 4 s; after 2 s the vehicle must be at that speed
    t1, start = time.monotonic(), None
    while (elapsed := time.monotonic() - t1) < 4.0:
        send_target(conn, MASK_VEL, (0, 0, 0), (0.0, 2.0, 0.0), (0, 0, 0))
        if start is None and elapsed > 2.0:
            start = latest(conn, "LOCAL_POSITION_NED")
        time.sleep(1 / RATE_HZ)
    end = latest(conn, "LOCAL_POSITION_NED")
    assert 2.5 < end.y - start.y < 6.0, (start.y, end.y)
    assert abs(end.vy - 2.0) < 0.5 and abs(end.vx) < 0.5

    # a NaN setpoint is refused with a reason and the vehicle keeps its altitude
    send_target(conn, MASK_PVA, (math.nan, 0.0, -ALT_M), (0, 0, 0), (0, 0, 0))
    text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=3,
                           condition="'refused' in STATUSTEXT.text")
    assert text is not None and "finite" in text.text
    pos = latest(conn, "GLOBAL_POSITION_INT")
    assert abs(pos.relative_alt / 1000.0 - ALT_M) < 1.5
    conn.close()
