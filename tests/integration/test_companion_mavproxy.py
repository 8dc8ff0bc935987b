"""MAVProxy (PyPI) as the GCS on UDP, seeing the vehicle through the companion: its
parameter download, a mode change and an arm command pass through; its stream-rate requests
(REQUEST_DATA_STREAM at 4 Hz) do not starve the companion's own 25 Hz position stream."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from companion.testing import Companion, wait_for
from firmware_sitl.testing import MavProxy

pytestmark = pytest.mark.integration
SPEEDUP = 2.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_mavproxy_through_the_companion(sitl_factory, tmp_path: Path) -> None:
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    port = _free_udp_port()
    mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path, ("--source-system", "255"))
    try:
        with Companion(autopilots=[sitl[0].pymavlink_url], gcs=[f"udp:127.0.0.1:{port}"],
                       speedup=SPEEDUP) as c:
            c.wait_ready([1])
            count = int(mp.expect(r"Received (\d+) parameters", 40).group(1))
            assert count > 40
            wait_for(lambda: c.service.gcs_state() == "connected", 10.0, "MAVProxy heartbeat")
            mp.send("mode GUIDED")
            ap = c.service.autopilot(1)
            wait_for(lambda: ap.mode == "GUIDED", 10.0, "GUIDED set by MAVProxy")
            mp.send("arm throttle")
            wait_for(lambda: ap.armed, 10.0, "armed by MAVProxy")
            mp.send("disarm")
            wait_for(lambda: not ap.armed, 10.0, "disarmed by MAVProxy")
            # MAVProxy asked for POSITION at 4 Hz on the shared link; the companion re-asserted
            n0, t0 = ap.latest.get("LOCAL_POSITION_NED"), c.service.clock.now_s()
            assert n0 is not None
            counted: list[float] = []
            ap.position_listeners.append(lambda s: counted.append(s.boot_s))
            c.service.clock.sleep(2.0)
            rate = len(counted) / (c.service.clock.now_s() - t0)
            assert rate > 20.0, f"LOCAL_POSITION_NED at {rate:.1f} Hz"
    finally:
        mp.close()
