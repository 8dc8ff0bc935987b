"""Figures of one flight from its recording (true state, every 20 ms of simulated time).

- flight: from the first armed tick to touchdown (the tick the true ground contact returns
  for good); energy is the battery's integrated energy over that span, exactly;
- ``max_off_polyline_m``: largest 3-D distance of the true position from the mission
  polyline, which here includes the vertical take-off at the first waypoint and the vertical
  descent at the last (what AUTO and the companion both fly); ``max_off_polyline_xy_m`` is
  the horizontal distance from the waypoints' 2-D polyline (blind to where a planner climbs);
  ``max_off_polyline_est_xy_m`` the same for the vehicle's own (GPS-fused) estimate, and
  ``gps_error_max_m`` the largest horizontal distance of that estimate from the truth: a
  vehicle that follows its estimate exactly is off the true polyline by up to that much;
- ``wp_miss_m``: per waypoint, the closest the true position came to it (3-D); for the first
  (the take-off point: every mission starts at home) and the last (the landing point, finish
  land) horizontally, since AUTO climbs and descends vertically there and minenergy climbs
  along the first leg and descends along the last, as the issue asks;
- ``track_rms_m``: true position against the reference the SITL is tracking (the streamed
  GUIDED setpoint, extrapolated between frames as the SITL does), while it streams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecoswarm.energy_bench.missions import Mission
from ecoswarm.energy_bench.sitl import Sample


class MetricsError(ValueError):
    """The recording has no complete flight (never armed, never airborne)."""


@dataclass(frozen=True)
class FlightMetrics:
    energy_wh: float
    duration_s: float
    mean_power_w: float
    max_off_polyline_m: float
    max_off_polyline_xy_m: float
    max_off_polyline_est_xy_m: float
    gps_error_max_m: float
    wp_miss_m: tuple[float, ...]
    wp_miss_est_m: tuple[float, ...]  # the same for the vehicle's estimate
    track_rms_m: float | None
    max_speed_m_s: float
    landed: bool  # touchdown seen (true contact, then the land detector)
    disarmed: bool  # disarmed after the touchdown

    @property
    def max_wp_miss_m(self) -> float:
        return max(self.wp_miss_m)


def _flight_span(samples: list[Sample]) -> tuple[int, int, bool]:
    """(index of the arming tick, index of touchdown, landed?)."""
    arm = next((i for i, s in enumerate(samples) if s.armed), None)
    if arm is None:
        raise MetricsError("the vehicle never armed")
    airborne = [i for i in range(arm, len(samples)) if not samples[i].contact]
    if not airborne:
        raise MetricsError("the vehicle never left the ground")
    last_air = airborne[-1]
    if last_air + 1 < len(samples):
        return arm, last_air + 1, True
    return arm, last_air, False


def polyline_ned(mission: Mission, home_down_m: float) -> np.ndarray:
    """Mission vertices in true NED: ground below the first waypoint, the waypoints (z above
    the vehicle's home), ground below the last."""
    pts = [(y, x, home_down_m - z) for x, y, z in mission.points_m]
    first, last = pts[0], pts[-1]
    return np.array([(first[0], first[1], 0.0), *pts, (last[0], last[1], 0.0)])


def distance_to_polyline(p: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance of each point (N, d) from the polyline through ``vertices`` (M, d)."""
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.sqrt(((p[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1)


def _waypoint_miss(pos: np.ndarray, wps: np.ndarray) -> np.ndarray:
    """Closest approach (m) of positions (N, 3) to each waypoint; to the first (take-off) and
    the last (landing) point horizontally (module docstring)."""
    miss = np.sqrt(((pos[:, None, :] - wps[None]) ** 2).sum(axis=2)).min(axis=0)
    for k in (0, -1):
        miss[k] = np.linalg.norm(pos[:, :2] - wps[k, :2], axis=1).min()
    return miss


def flight_metrics(samples: list[Sample], mission: Mission,
                   home_down_m: float) -> FlightMetrics:
    arm, touch, landed = _flight_span(samples)
    before = samples[arm - 1] if arm > 0 else samples[arm]
    end = samples[touch]
    fl = samples[arm:touch + 1]
    pos = np.array([(s.north_m, s.east_m, s.down_m) for s in fl])
    vel = np.array([(s.v_north_m_s, s.v_east_m_s, s.v_down_m_s) for s in fl])
    energy = end.energy_wh - before.energy_wh
    duration = end.t_s - before.t_s
    poly = polyline_ned(mission, home_down_m)
    off = distance_to_polyline(pos, poly)
    off_xy = distance_to_polyline(pos[:, :2], poly[1:-1, :2])
    est = np.array([(s.est_north_m, s.est_east_m, s.est_down_m) for s in fl])
    off_est = distance_to_polyline(est[:, :2], poly[1:-1, :2])
    gps_err = np.linalg.norm(est[:, :2] - pos[:, :2], axis=1)
    wps = poly[1:-1]
    miss, miss_est = _waypoint_miss(pos, wps), _waypoint_miss(est, wps)
    errs = [math.dist((s.north_m, s.east_m, s.down_m), s.ref_ned_m) for s in fl
            if s.ref_ned_m is not None and not s.contact]
    rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None
    disarmed = not samples[-1].armed and samples[-1].landed and landed
    return FlightMetrics(energy, duration, 3600.0 * energy / duration if duration > 0 else 0.0,
                         float(off.max()), float(off_xy.max()), float(np.nanmax(off_est)),
                         float(np.nanmax(gps_err)), tuple(float(m) for m in miss),
                         tuple(float(m) for m in miss_est),
                         rms, float(np.sqrt((vel[:, :2] ** 2).sum(axis=1)).max()), landed,
                         disarmed)


def profile(samples: list[Sample], smooth_s: float = 0.5) -> dict[str, list[float]]:
    """Time from arming (s), true horizontal speed (m/s) and electrical power (W, a moving
    mean over ``smooth_s``) over the flight, for plots."""
    arm, touch, _ = _flight_span(samples)
    fl = samples[max(arm - 1, 0):touch + 1]
    t = np.array([s.t_s for s in fl])
    e = np.array([s.energy_wh for s in fl])
    p = np.diff(e) * 3600.0 / np.maximum(np.diff(t), 1e-9)
    n = max(1, int(round(smooth_s / max(float(np.median(np.diff(t))), 1e-3))))
    p = np.convolve(p, np.ones(n) / n, mode="same")
    speed = [math.hypot(s.v_north_m_s, s.v_east_m_s) for s in fl[1:]]
    return {"t_s": list(t[1:] - t[0]), "speed_m_s": speed, "power_w": list(p)}
