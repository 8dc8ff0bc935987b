"""MAVProxy (a third-party client) and a SITL vehicle keyed from the shared key store.

The store holds SHA-256 of a passphrase for sysid 1 (`ecoswarm keys passphrase`), which is
what MAVProxy's ``signing key PASSPHRASE`` uses. Before MAVProxy has the key, its commands are
ignored; with it, they work. A passive pymavlink observer checks the vehicle's heartbeats.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from ecoswarm_common.keys import KeyStore
from firmware_sitl.testing import MavProxy

pytestmark = pytest.mark.integration
PASSPHRASE = "mavproxy-signing-test"


def heartbeats(obs: mavutil.mavfile, n: int) -> list[str]:
    """The vehicle's mode in its next ``n`` heartbeats."""
    modes = []
    deadline = time.monotonic() + 30
    while len(modes) < n and time.monotonic() < deadline:
        hb = obs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.get_srcComponent() == 1 and hb.type == 2:
            modes.append(obs.flightmode)
    return modes


def test_mavproxy_needs_the_stored_key(sitl_factory, tmp_path: Path) -> None:
    store = KeyStore(tmp_path / "keys")
    store.set_passphrase(1, PASSPHRASE)
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--signing-keys", str(store.root)])
    obs = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=250,
                                     source_component=191)
    mp = MavProxy(sitl[0].mavproxy_master, tmp_path)
    try:
        assert obs.wait_heartbeat(timeout=10)
        start = heartbeats(obs, 1)[0]
        assert start != "GUIDED"
        mp.expect(r"online system 1|Detected vehicle 1", 30)
        mp.send("mode GUIDED")  # unsigned: the vehicle ignores it
        assert set(heartbeats(obs, 6)) == {start}
        mp.send(f"signing key {PASSPHRASE}")
        mp.send("mode GUIDED")
        deadline = time.monotonic() + 20
        while obs.flightmode != "GUIDED" and time.monotonic() < deadline:
            heartbeats(obs, 1)
            if obs.flightmode != "GUIDED":
                mp.send("mode GUIDED")
        assert obs.flightmode == "GUIDED"
    finally:
        mp.close()
        obs.close()
