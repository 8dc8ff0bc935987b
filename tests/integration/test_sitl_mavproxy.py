"""MAVProxy (PyPI) as the GCS: parameters, modes by name, a QGC WPL 110 mission flown in AUTO.

MAVProxy runs as a subprocess fed on stdin, against a SITL process over TCP. A pymavlink
observer on a second TCP connection to the same vehicle (several clients at once) checks
what MAVProxy caused: the parameter value, the modes in HEARTBEAT, the uploaded mission, the
items reached, the landing. The mission is ArduPilot autotest's own copter mission (takeoff,
waypoints at "here"/"keep altitude", CONDITION_YAW, LOITER_TIME, DO_JUMP, RTL) flown from its
home at CMAC, Canberra.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from shared_data import MISSIONS_DIR

from firmware_sitl.testing import MavProxy
from firmware_sitl.types import GeoPoint

pytestmark = pytest.mark.integration

MISSION = MISSIONS_DIR / "ardupilot_autotest_copter_mission.waypoints"
CMAC = GeoPoint(-35.362881, 149.165222, 582.0)  # the mission file's seq 0
SPEEDUP = 20.0


def wait_heartbeat_mode(obs: mavutil.mavfile, mode: str, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        hb = obs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and obs.flightmode == mode:
            return
    raise AssertionError(f"vehicle never reported mode {mode} (last {obs.flightmode})")


def param_value(obs: mavutil.mavfile, name: str) -> float:
    obs.mav.param_request_read_send(obs.target_system, obs.target_component, name.encode(), -1)
    msg = obs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5,
                         condition=f"PARAM_VALUE.param_id=='{name}'")
    assert msg is not None, f"no PARAM_VALUE for {name}"
    return float(msg.param_value)


def test_mavproxy_params_modes_and_auto_mission(sitl_factory, tmp_path: Path) -> None:
    # the mission reaches 317 m from home: beyond the default 300 m fence radius
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, home=CMAC,
                        params={"FS_GCS_ENABLE": 0, "FENCE_RADIUS": 1000})
    obs = mavutil.mavlink_connection(sitl[0].pymavlink_url, source_system=250,
                                     source_component=191)
    mp = MavProxy(sitl[0].mavproxy_master, tmp_path)
    try:
        obs.wait_heartbeat(timeout=10)
        count = int(mp.expect(r"Received (\d+) parameters", 30).group(1))
        assert count == param_count(obs)

        mp.send("param set WPNAV_SPEED 7.5")
        deadline = time.monotonic() + 10
        while param_value(obs, "WPNAV_SPEED") != 7.5:
            assert time.monotonic() < deadline, "param set from MAVProxy never took effect"
            time.sleep(0.2)

        for mode in ("STABILIZE", "ALT_HOLD", "LOITER", "RTL", "GUIDED"):
            mp.send(f"mode {mode}")
            wait_heartbeat_mode(obs, mode)

        mp.send(f"wp load {MISSION}")
        mp.expect(r"Sent all 13 waypoints", 30)
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10)
        uploaded = download_mission(obs)
        assert [it.command for it in uploaded[1:]] == [22, 16, 115, 19, 16, 16, 16, 16, 16,
                                                      177, 16, 20]

        mp.send("arm throttle")
        deadline = time.monotonic() + 15
        while not obs.motors_armed():
            assert time.monotonic() < deadline, "MAVProxy could not arm the vehicle"
            obs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        mp.send("mode AUTO")
        wait_heartbeat_mode(obs, "AUTO")

        reached: list[int] = []
        deadline = time.monotonic() + 240
        landed_disarmed = False
        while time.monotonic() < deadline and not landed_disarmed:
            msg = obs.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT"], blocking=True,
                                 timeout=1)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ITEM_REACHED":
                reached.append(msg.seq)
            elif reached and 12 in reached and not obs.motors_armed():
                landed_disarmed = True
        assert landed_disarmed, f"mission did not end landed and disarmed; reached {reached}"
        assert reached[0] == 1 and 7 in reached and 12 in reached
        assert reached.count(8) >= 2, reached  # DO_JUMP 8 repeated the leg once
        pos = obs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
        assert abs(pos.relative_alt) < 1000
    finally:
        mp.close()
        obs.close()


def param_count(obs: mavutil.mavfile) -> int:
    obs.mav.param_request_read_send(obs.target_system, obs.target_component, b"", 0)
    msg = obs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert msg is not None
    return int(msg.param_count)


def download_mission(obs: mavutil.mavfile) -> list:
    obs.mav.mission_request_list_send(obs.target_system, obs.target_component)
    count = obs.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
    assert count is not None
    items = []
    for seq in range(count.count):
        obs.mav.mission_request_int_send(obs.target_system, obs.target_component, seq)
        item = obs.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=5)
        assert item is not None and item.seq == seq
        items.append(item)
    obs.mav.mission_ack_send(obs.target_system, obs.target_component, 0)
    return items
