"""The scenario generator: pure in (parameters, seed), obstacle density C_obst/C_space as asked,
waypoints (and legs) clear of obstacles, formations of N."""

from __future__ import annotations

import numpy as np
import pytest

from companion.geo import MissionFrame
from companion.planner import TRACKING_ALLOWANCE_M, planning_obstacles
from companion.planning.geometry import face_clearance, polyline_clearance
from ecoswarm.campaign.scenarios import (
    HOME_LAT_DEG,
    HOME_LON_DEG,
    WAYPOINT_ROOM_M,
    ScenarioParams,
    achieved_density,
    generate,
)

FRAME = MissionFrame(HOME_LAT_DEG, HOME_LON_DEG)


def _local(spec) -> list[np.ndarray]:
    return [np.array([FRAME.to_local(w.lat_deg, w.lon_deg) for w in v.waypoints])
            for v in spec.vehicles]


@pytest.mark.parametrize("mission", ["line", "polygon", "zigzag", "walk"])
def test_pure_and_length_in_range(mission: str) -> None:
    p = {"mission": mission, "length_m": [40.0, 60.0], "obstacle_density": 0.1}
    a = generate(p, 11, "minacc")
    assert a == generate(p, 11, "minacc")
    assert generate(p, 12, "minacc") != a
    assert generate(p, 11, "minsnap").vehicles == a.vehicles  # the planner draws nothing
    (pts,) = _local(a)
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    assert 40.0 - 1e-6 <= length <= 60.0 + 1e-6
    assert np.allclose(pts[0], 0.0, atol=1e-6)
    if mission == "polygon":
        assert np.allclose(pts[-1], pts[0], atol=1e-6) and len(pts) >= 5


@pytest.mark.parametrize("density", [0.0, 0.05, 0.15, 0.3])
def test_density_and_clearance(density: float) -> None:
    for seed in range(5):
        p = ScenarioParams(mission="line", length_m=(15.0, 20.0), obstacle_density=density,
                           obstacle_size_m=(0.3, 1.0))
        spec = generate(p, seed, "irrtoptacc")
        got = achieved_density(spec, p)
        assert got == pytest.approx(density, abs=0.03) if density else got == 0.0
        (pts,) = _local(spec)
        room = p.safety_distance_m + TRACKING_ALLOWANCE_M + WAYPOINT_ROOM_M
        for o in planning_obstacles(spec.obstacles, FRAME, 2):
            assert float(np.min(face_clearance(o, pts))) >= room - 1e-3


def test_legs_kept_clear_for_waypoint_missions() -> None:
    p = ScenarioParams(mission="zigzag", length_m=(80.0, 120.0), obstacle_density=0.1,
                       n_vehicles=3, formation_spacing_m=6.0)
    spec = generate(p, 4, "minacc")
    assert [v.sysid for v in spec.vehicles] == [1, 2, 3]
    routes = _local(spec)
    gaps = np.linalg.norm(routes[1] - routes[0], axis=1)
    assert np.allclose(gaps, 6.0, atol=1e-3)  # line abreast, the same shape
    assert spec.obstacles
    room = p.safety_distance_m + TRACKING_ALLOWANCE_M + WAYPOINT_ROOM_M + p.leg_room_m
    for o in planning_obstacles(spec.obstacles, FRAME, 2):
        for r in routes:
            assert float(np.min(polyline_clearance((o,), r))) >= room - 1e-3


def test_wind_drawn_per_seed_unless_given() -> None:
    a = generate({"wind_speed_m_s": 4.0}, 1)
    b = generate({"wind_speed_m_s": 4.0}, 2)
    assert a.wind_speed_m_s == 4.0 and a.wind_from_deg != b.wind_from_deg
    assert generate({"wind_speed_m_s": 4.0, "wind_from_deg": 90.0}, 1).wind_from_deg == 90.0
