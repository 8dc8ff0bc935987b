"""`ecoswarm bench companion`: setpoint period error at 50 Hz and routing latency.

1. Setpoint period: the executor's streaming path (``Periodic`` on the companion clock +
   ``Autopilot.setpoint`` through the router and a TCP link) at 50 Hz to a TCP peer playing
   the autopilot, which timestamps every SET_POSITION_TARGET_LOCAL_NED on arrival. Reports the
   error of each period against 20 ms, at the sender and at the receiver.
2. Routing latency: ``ecoswarm companion`` as a separate process between a GCS (UDP) and an
   autopilot (TCP) played by this process; one-way latency of frames both ways, measured on
   one monotonic clock.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link import FrameSplitter

M = mavlink2


def _autopilot_server() -> tuple[socket.socket, int]:
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    return srv, srv.getsockname()[1]


def _heartbeat(mav: M.MAVLink) -> bytes:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4, 3).pack(mav)


def _pct(x: np.ndarray) -> str:
    return f"p50 {np.percentile(x, 50):.3f}  p99 {np.percentile(x, 99):.3f}  " \
           f"max {np.max(x):.3f}"


def bench_setpoints(rate_hz: float, seconds: float) -> dict:
    from companion.clock import Clock
    from companion.testing import autopilot_over_tcp

    clock = Clock(1.0)
    with autopilot_over_tcp("bench", clock) as (ap, peer):
        return _stream(ap, peer, clock, rate_hz, seconds)


def _stream(ap, peer: socket.socket, clock, rate_hz: float,  # noqa: ANN001
            seconds: float) -> dict:
    """Stream setpoints through ``ap`` at ``rate_hz`` for ``seconds``; arrival jitter at the
    vehicle's end ``peer``."""
    from companion.clock import Periodic, raise_thread_priority

    vehicle = M.MAVLink(None, srcSystem=1, srcComponent=1)
    peer.sendall(_heartbeat(vehicle))
    deadline = time.monotonic() + 5
    while ap.sysid is None and time.monotonic() < deadline:
        time.sleep(0.01)
    arrivals: list[float] = []
    stop = threading.Event()

    def receive() -> None:
        raise_thread_priority()
        split = FrameSplitter()
        while not stop.is_set():
            r, _, _ = select.select([peer], [], [], 0.1)
            if not r:
                continue
            data = peer.recv(65536)
            t = time.monotonic()
            if not data:
                return
            for f in split.feed(data):
                if f.msg_id == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
                    arrivals.append(t)

    rx = threading.Thread(target=receive, daemon=True)
    rx.start()
    raise_thread_priority()
    loop = Periodic(clock, rate_hz)
    sent: list[float] = []
    for _ in range(int(seconds * rate_hz)):
        loop.wait()
        sent.append(time.monotonic())
        ap.setpoint(int(clock.now_s() * 1000), (1.0, 2.0, -3.0), (0.5, 0.0, 0.0),
                    (0.0, 0.1, 0.0), 0.0)
    time.sleep(0.2)
    stop.set()
    rx.join(1.0)
    period = 1.0 / rate_hz
    e_tx = np.abs(np.diff(sent) - period) * 1e3
    e_rx = np.abs(np.diff(arrivals) - period) * 1e3
    return {"rate_hz": rate_hz, "sent": len(sent), "received": len(arrivals),
            "sender_err_ms": e_tx, "receiver_err_ms": e_rx, "skipped": loop.skipped}


def bench_host(rate_hz: float, seconds: float) -> np.ndarray:
    """The same ``Periodic`` loop doing nothing: what the host's scheduler alone costs."""
    from companion.clock import Clock, Periodic, raise_thread_priority

    raise_thread_priority()
    loop = Periodic(Clock(1.0), rate_hz)
    woke = []
    for _ in range(int(seconds * rate_hz)):
        loop.wait()
        woke.append(time.monotonic())
    return np.abs(np.diff(woke) - 1.0 / rate_hz) * 1e3


def bench_routing(frames: int, rate_hz: float) -> dict:
    from companion.server import free_port

    srv, ap_port = _autopilot_server()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs_port = gcs.getsockname()[1]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion.cli", "--autopilot", f"tcp:127.0.0.1:{ap_port}",
         "--gcs", f"udp:127.0.0.1:{gcs_port}", "--api", f"127.0.0.1:{free_port()}",
         "--state-dir", "/tmp/ecoswarm-bench-companion"], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        srv.settimeout(20)
        peer, _ = srv.accept()
        vehicle = M.MAVLink(None, srcSystem=1, srcComponent=1)
        ground = M.MAVLink(None, srcSystem=255, srcComponent=190)
        peer.sendall(_heartbeat(vehicle))
        gcs.settimeout(10)
        _, companion_addr = gcs.recvfrom(65536)  # the vehicle's heartbeat, routed
        up, down = _one_way(frames, rate_hz, peer, gcs, companion_addr, vehicle, ground)
    finally:
        proc.terminate()
        proc.wait(5)
        srv.close()
        gcs.close()
    return {"frames": frames, "up_us": up, "down_us": down}


def _one_way(frames: int, rate_hz: float, peer: socket.socket, gcs: socket.socket,
             companion_addr: tuple, vehicle: M.MAVLink, ground: M.MAVLink,
             ) -> tuple[np.ndarray, np.ndarray]:
    """GCS → autopilot (COMMAND_LONG, param1 = index) and autopilot → GCS (ATTITUDE,
    time_boot_ms = index); latency = arrival − send on this process's monotonic clock."""
    sent_up: dict[int, float] = {}
    sent_down: dict[int, float] = {}
    got_up: dict[int, float] = {}
    got_down: dict[int, float] = {}
    split = FrameSplitter()
    dec = M.MAVLink(None)
    peer.setblocking(False)
    gcs.setblocking(False)
    period = 1.0 / rate_hz
    t_next = time.monotonic()
    i = 0
    end = None
    while True:
        now = time.monotonic()
        if i < frames and now >= t_next:
            sent_up[i] = time.monotonic()
            gcs.sendto(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                      float(i), 0, 0, 0, 0, 0, 0).pack(ground),
                       companion_addr)
            sent_down[i] = time.monotonic()
            peer.sendall(M.MAVLink_attitude_message(i, 0, 0, 0, 0, 0, 0).pack(vehicle))
            i += 1
            t_next += period
            if i == frames:
                end = now + 1.0
        if end is not None and now > end:
            break
        r, _, _ = select.select([peer, gcs], [], [], 0.0005)
        t = time.monotonic()
        if peer in r:
            for f in split.feed(peer.recv(65536)):
                if f.msg_id == M.MAVLINK_MSG_ID_COMMAND_LONG and f.src_system == 255:
                    got_up.setdefault(int(f.msg.param1), t)
        if gcs in r:
            data, _ = gcs.recvfrom(65536)
            msg = dec.parse_char(data)
            if msg is not None and msg.get_type() == "ATTITUDE":
                got_down.setdefault(int(msg.time_boot_ms), t)
    up = np.array([got_up[k] - sent_up[k] for k in got_up]) * 1e6
    down = np.array([got_down[k] - sent_down[k] for k in got_down]) * 1e6
    return up, down


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ecoswarm bench companion", description=__doc__.split(
        "\n")[0])
    p.add_argument("--rate", type=float, default=50.0, help="setpoint rate, Hz (50)")
    p.add_argument("--seconds", type=float, default=10.0, help="setpoint run length, s (10)")
    p.add_argument("--frames", type=int, default=1000, help="routed frames each way (1000)")
    args = p.parse_args(argv)
    host = bench_host(args.rate, args.seconds)
    print(f"host baseline: an empty {args.rate:g} Hz loop, period error (ms): {_pct(host)}")
    sp = bench_setpoints(args.rate, args.seconds)
    print(f"setpoint stream at {sp['rate_hz']:g} Hz: {sp['sent']} sent, {sp['received']} "
          f"received, {sp['skipped']} ticks skipped")
    print(f"  period error at sender   (ms): {_pct(sp['sender_err_ms'])}")
    print(f"  period error at receiver (ms): {_pct(sp['receiver_err_ms'])}  "
          f"(goal p99 <= 5 ms)")
    rt = bench_routing(args.frames, 200.0)
    print(f"routing through `ecoswarm companion` ({rt['frames']} frames each way at 200 Hz):")
    print(f"  GCS -> autopilot (us): {_pct(rt['up_us'])}  ({len(rt['up_us'])} arrived)")
    print(f"  autopilot -> GCS (us): {_pct(rt['down_us'])}  ({len(rt['down_us'])} arrived)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
