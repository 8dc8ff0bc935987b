"""The thesis's two-vehicle scenario with obstacles (fig. 7.5, IRRTOPTACC) flown by two SITL
vehicles at once through one companion; then an obstacle added in flight (replan)."""

from __future__ import annotations

import pymap3d
import pytest

from companion.testing import Companion, wait_for
from firmware_sitl.testing import THESIS_HOME
from firmware_sitl.types import GeoPoint

pytestmark = pytest.mark.integration
SPEEDUP = 2.0
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg


def geo(x_east_m: float, y_north_m: float) -> dict:
    lat, lon, _ = pymap3d.enu2geodetic(x_east_m, y_north_m, 0.0, LAT0, LON0, 0.0)
    return {"lat": float(lat), "lon": float(lon)}


def box(x0: float, y0: float, x1: float, y1: float) -> dict:
    return {"kind": "box", "vertices": [geo(x0, y0), geo(x1, y1)]}


def circle(x: float, y: float, r: float) -> dict:
    return {"kind": "circle", **geo(x, y), "radius_m": r}


MISSION = {  # examples/thesis_fig7_5_two_uavs_obstacles.json in GPS, at 3 m
    "name": "thesis fig 7.5", "planner": "irrtoptacc",
    "limits": {"v_max_m_s": 2.0, "a_max_m_s2": 2.0},
    "safety_distance_m": 0.25, "separation_m": 1.0, "altitude_m": 3.0, "finish": "hold",
    "dt_s": 0.5,
    "vehicles": [{"sysid": 1, "waypoints": [{**geo(0, 0)}, {**geo(5, 10)}]},
                 {"sysid": 2, "waypoints": [{**geo(5, 0)}, {**geo(0, 10)}]}],
    "obstacles": [box(2, 5, 3, 6), circle(1, 8, 0.6), circle(4.5, 3, 0.6)],
}


@pytest.fixture
def pair(sitl_factory):
    a = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0})
    east = pymap3d.enu2geodetic(5.0, 0.0, 0.0, LAT0, LON0, 0.0)
    b = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                     home=GeoPoint(float(east[0]), float(east[1]), THESIS_HOME.altitude_amsl_m),
                     extra_args=["--sysid-base", "2", "--seed", "7"])
    with Companion(autopilots=[a[0].pymavlink_url, b[0].pymavlink_url], speedup=SPEEDUP) as c:
        c.wait_ready([1, 2])
        yield c


def _fly(c: Companion, mutate=None, **overrides: object) -> dict:
    r = c.http.post("/api/v1/missions", json={**MISSION, **overrides})
    assert r.status_code == 201, r.text
    planned = r.json()
    mid = planned["id"]
    assert c.http.post(f"/api/v1/missions/{mid}/start").status_code == 200
    if mutate:
        mutate(c, mid, planned)
    done = c.wait_state(mid, ("done", "failed", "aborted"), 120.0)
    print("\n", {k: done[k] for k in ("state", "reason", "tracking_rms_m", "tracking_max_m",
                                      "min_separation_m", "min_clearance_m", "replans")},
          done["events"])
    return done


def test_two_vehicles_keep_separation_and_clear_obstacles(pair) -> None:
    done = _fly(pair, setpoint_rate_hz=50)  # the highest stream rate, two vehicles
    assert done["state"] == "done", done
    assert done["min_separation_m"] >= MISSION["separation_m"], done
    assert done["min_clearance_m"] > 0.0, done  # measured positions never inside an obstacle
    assert done["tracking_rms_m"] < 0.3


def test_obstacle_added_in_flight_replans_and_continues(pair) -> None:
    def add(c: Companion, mid: str, planned: dict) -> None:
        wait_for(lambda: c.mission(mid)["phase"] == "tracking" and
                 c.mission(mid)["progress"] > 0.25, 60.0, "a quarter of the way")
        # an obstacle on vehicle 1's path, ~2.5 s ahead of where the plan has it now
        path = planned["vehicles"][0]["path"]
        now = c.mission(mid)["progress"] * path[-1]["t_s"]
        ahead = min(path, key=lambda p: abs(p["t_s"] - (now + 2.5)))
        obstacle = {"kind": "circle", "lat": ahead["lat"], "lon": ahead["lon"], "radius_m": 0.3}
        r = c.http.post(f"/api/v1/missions/{mid}/obstacles", json=obstacle)
        assert r.status_code == 200, r.text

    done = _fly(pair, add)
    assert done["state"] == "done", done
    assert done["replans"] >= 1 and any("replanned" in e for e in done["events"])
    assert done["min_separation_m"] >= MISSION["separation_m"], done
    assert done["min_clearance_m"] > 0.0, done
