"""MAVSDK (PyPI mavsdk 4.x, the C++ core through ctypes) flies a SITL vehicle end to end.

The SITL runs in its own process; MAVSDK connects over TCP as a companion computer, waits for
health (global position, home, armable), arms, takes off to 10 m, uploads a 4-waypoint
mission with MissionRaw, runs it to the end, returns to launch and ends landed and disarmed
within 2 m of home.
"""

from __future__ import annotations

import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.integration

SPEEDUP = 10.0  # MAVSDK's own timeouts are wall-clock; 10x keeps them comfortable
M_PER_DEG = 111_320.0


def wait_for(predicate, timeout_s: float, what: str, poll_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    dn = (lat2 - lat1) * M_PER_DEG
    de = (lon2 - lon1) * M_PER_DEG * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


def test_mavsdk_takeoff_mission_rtl(sitl_factory) -> None:
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    try:
        sdk.add_any_connection(sitl[0].mavsdk_url)
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the autopilot"
        telemetry, action, mission = Telemetry(system), Action(system), MissionRaw(system)

        health = wait_for(
            lambda: (h := telemetry.health()).is_global_position_ok
            and h.is_home_position_ok and h.is_armable and h,
            20.0, "MAVSDK health: global position, home, armable")
        assert health.is_local_position_ok
        home = telemetry.home()

        action.set_takeoff_altitude(10.0)
        action.arm()
        action.takeoff()
        wait_for(lambda: telemetry.position().relative_altitude_m > 9.5, 20.0, "10 m")
        assert telemetry.in_air()

        lat0, lon0 = home.latitude_deg, home.longitude_deg
        dlat = 30.0 / M_PER_DEG
        dlon = 30.0 / (M_PER_DEG * math.cos(math.radians(lat0)))
        items = [MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, round(lat0 * 1e7), round(lon0 * 1e7),
                             home.absolute_altitude_m, 0)]  # seq 0 = home (ArduPilot)
        for i, (a, b) in enumerate([(1, 0), (1, 1), (0, 1), (0, 0)]):
            items.append(MissionItem(i + 1, 6, 16, int(i == 0), 1, 0, 0, 0, 0,
                                     round((lat0 + a * dlat) * 1e7),
                                     round((lon0 + b * dlon) * 1e7), 15.0, 0))
        mission.upload_mission(items)
        downloaded = mission.download_mission()
        assert [(it.command, it.x, it.y) for it in downloaded[1:]] == [
            (it.command, it.x, it.y) for it in items[1:]]

        progress: list[tuple[int, int]] = []
        mission.subscribe_mission_progress(
            lambda p, ud=None: progress.append((p.current, p.total)))
        mission.start_mission()
        wait_for(lambda: progress and progress[-1] == (5, 5), 90.0, "mission progress 5/5")
        assert [c for c, _ in progress] == sorted(c for c, _ in progress)

        action.return_to_launch()
        wait_for(lambda: not telemetry.armed(), 90.0, "landed and disarmed after RTL")
        assert telemetry.landed_state() == LandedState.ON_GROUND
        pos = telemetry.position()
        assert distance_m(pos.latitude_deg, pos.longitude_deg, lat0, lon0) < 2.0
        assert abs(pos.relative_altitude_m) < 1.0
    finally:
        sdk.destroy()
