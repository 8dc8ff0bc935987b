"""Plan preview in process: a GPS mission → companion.planning scenario (local ENU around the
first point) → planned path back in GPS with speed, plus energy from the SITL's power model.

Obstacles become vertical solids (circles → cylinders, polygons → their bounding box in the
local frame, a conservative stand-in as the planners know only boxes and cylinders). The
polynomial planners pass through the waypoints and refuse a path that meets an obstacle;
OPT*/IRRTOPT* plan around them from start to goal.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from companion.planning.energy import estimate_energy_fast
from companion.planning.errors import PlanningError
from companion.planning.scenario import DISCRETE_PLANNERS, plan_scenario, scenario_from_dict
from gcs.core.errors import PlanFailed

Z_LOW, Z_HIGH = -1000.0, 20000.0  # obstacle solids span every altitude we can fly
MAX_PATH_POINTS = 600


def _enu(lat, lon, alt, ref):  # noqa: ANN001, ANN202
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *ref)
    return [float(e), float(n), float(u)]


def _min_time(d: float, v: float, a: float) -> float:
    return 2.0 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a


def build_scenario(body: dict, starts: dict[int, tuple[float, float]] | None = None) -> tuple:
    """Scenario dict and reference point; ``starts`` are vehicle positions to take off from."""
    first = body["vehicles"][0]["waypoints"][0]
    ref = (first["lat"], first["lon"], 0.0)
    vehicles = []
    for v in body["vehicles"]:
        pts = [_enu(w["lat"], w["lon"], w["alt_m"], ref) for w in v["waypoints"]]
        start = (starts or {}).get(v["sysid"])
        if start is not None:
            s = _enu(start[0], start[1], body["altitude_m"], ref)
            if np.linalg.norm(np.subtract(s, pts[0])) > 1.0:
                pts.insert(0, s)
        if len(pts) < 2:
            raise PlanFailed("a vehicle needs two waypoints (or a known position and one "
                             "waypoint) to plan a path", field=f"vehicles[{len(vehicles)}]")
        vehicles.append({"id": str(v["sysid"]), "waypoints": pts})
    obstacles = []
    for o in body.get("obstacles", []):
        if o["kind"] == "circle":
            c = _enu(o["lat"], o["lon"], 0.0, ref)
            obstacles.append({"kind": "cylinder", "center": c[:2], "radius_m": o["radius_m"],
                              "z_min_m": Z_LOW, "z_max_m": Z_HIGH})
        else:
            xy = np.array([_enu(p["lat"], p["lon"], 0.0, ref)[:2] for p in o["vertices"]])
            obstacles.append({"kind": "box", "min": [*xy.min(axis=0).tolist(), Z_LOW],
                              "max": [*xy.max(axis=0).tolist(), Z_HIGH]})
    lim = body["limits"]
    v_max, a_max = lim["v_max_m_s"], lim["a_max_m_s2"]
    lengths = [float(np.sum(np.linalg.norm(np.diff(np.array(v["waypoints"]), axis=0), axis=1)))
               for v in vehicles]
    if body["planner"] in DISCRETE_PLANNERS:
        dt = 0.5
        t_min = max(_min_time(np.linalg.norm(np.subtract(v["waypoints"][-1], v["waypoints"][0])),
                              v_max, a_max) for v in vehicles)
        horizon = max(2 * dt, math.ceil((1.4 * t_min + 2.0) / dt) * dt)
        if horizon / dt > 2000:
            dt = math.ceil(horizon / 2000)
            horizon = math.ceil(horizon / dt) * dt
        for v in vehicles:
            v["waypoints"] = [v["waypoints"][0], v["waypoints"][-1]]
    else:
        dt = 0.1
        bound = sum(_min_time(max(d, 1e-3), v_max, a_max) for d in lengths) * 6 + 60
        horizon = math.ceil(bound / dt) * dt
    sc = {"planner": body["planner"], "dt_s": dt, "horizon_s": round(horizon, 6),
          "limits": {"v_max_m_s": v_max, "a_max_m_s2": a_max},
          "safety_distance_m": body["safety_distance_m"], "obstacles": obstacles,
          "vehicles": vehicles, "options": {"time_limit_s": 10.0}}
    if len(vehicles) > 1:
        sc["separation_m"] = max(1.0, 2 * body["safety_distance_m"])
    return sc, ref


def preview(body: dict, starts: dict[int, tuple[float, float]] | None = None) -> dict:
    """Blocking (run it in a thread): plan and return a ``PlanOut`` dict."""
    sc_dict, ref = build_scenario(body, starts)
    try:
        result = plan_scenario(scenario_from_dict(sc_dict))
    except PlanningError as exc:
        raise PlanFailed(f"{exc.cause}: {exc.message}", field=exc.field) from None
    out = []
    for tr in result.vehicles:
        t, pos, vel, acc = tr.t_s, tr.position_m, tr.velocity_m_s, tr.acceleration_m_s2
        try:
            est = estimate_energy_fast(t, pos, vel, acc)
            energy, mean_power = est.energy_wh, est.mean_power_w
        except PlanningError as exc:
            raise PlanFailed(f"energy estimate: {exc.message}", field=exc.field) from None
        step = max(1, len(t) // MAX_PATH_POINTS)
        idx = np.unique(np.append(np.arange(0, len(t), step), len(t) - 1))
        lat, lon, alt = pymap3d.enu2geodetic(pos[idx, 0], pos[idx, 1], pos[idx, 2], *ref)
        speed = np.linalg.norm(vel[idx], axis=1)
        path = [{"t_s": round(float(t[i]), 3), "lat": float(a), "lon": float(b),
                 "alt_m": round(float(c), 2), "speed_m_s": round(float(s), 3)}
                for i, a, b, c, s in zip(idx, lat, lon, alt, speed, strict=True)]
        out.append({"sysid": int(tr.id), "duration_s": float(t[-1] - t[0]),
                    "length_m": tr.path_length_m, "energy_wh": float(energy),
                    "mean_power_w": float(mean_power), "path": path})
    return {"planner": result.planner, "status": result.status,
            "solve_time_s": result.solve_time_s, "vehicles": out}
