"""The bench matrix: missions × wind × planners × repeats, one fresh SITL vehicle per flight.

Planners are data (``PLANNERS``): an AUTO baseline is a set of SITL parameters; any other
name is sent to the companion as its ``planner`` (a name it refuses is "not available", not
an error), so a planner the companion learns later runs without a change here. Parameters the
SITL does not have (yet) are skipped and listed in the flight's notes; wind needs
``SIM_WIND_SPD`` (else the windy flights are "not available").
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from ecoswarm.energy_bench.fly import FlightError, NotAvailable, fly_auto, fly_companion
from ecoswarm.energy_bench.metrics import MetricsError, flight_metrics, profile
from ecoswarm.energy_bench.missions import Mission
from ecoswarm.energy_bench.sitl import InProcessSitl
from firmware_sitl.params import ParameterStore

V_MAX_M_S, A_MAX_M_S2 = 15.0, 4.0  # the operator's limits, for every planner
# the bench's own SITL set-up: no GCS heartbeats (the bench is no GCS), room for 250 m legs
BASE_PARAMS = {"FS_GCS_ENABLE": 0, "FENCE_RADIUS": 1000.0}
AUTO_PLANNERS: dict[str, dict[str, float]] = {
    # ArduCopter 4.5 AUTO: S-curves that cut corners, its default take-off and LAND
    "auto": {"WPNAV_SPEED": V_MAX_M_S, "WPNAV_ACCEL": A_MAX_M_S2, "WP_STOP": 0},
    # the thesis's AUTO: rest to rest at every waypoint, 5 m/s
    "auto-stop5": {"WPNAV_SPEED": 5.0, "WPNAV_ACCEL": A_MAX_M_S2, "WP_STOP": 1,
                   "WPNAV_RADIUS": 1.0},
}
COMPANION_PLANNERS = ("minacc", "minsnap", "minenergy")
PLANNERS = tuple(AUTO_PLANNERS) + COMPANION_PLANNERS
QUICK_PLANNERS = ("auto", "auto-stop5", "minacc", "minenergy")


@dataclass(frozen=True)
class Wind:
    speed_m_s: float = 0.0
    from_deg: float = 0.0  # direction the wind comes from (ArduPilot SIM_WIND_DIR)
    turbulence_m_s: float = 0.0

    @property
    def label(self) -> str:
        return "calm" if self.speed_m_s == 0 else f"{self.speed_m_s:g} m/s from " \
            f"{self.from_deg:g}°"

    def params(self) -> dict[str, float]:
        return {"SIM_WIND_SPD": self.speed_m_s, "SIM_WIND_DIR": self.from_deg,
                "SIM_WIND_TURB": self.turbulence_m_s}


@dataclass
class Flight:
    """One flight's figures (``status`` ok | not available | timeout | failed | error)."""

    mission: str
    wind: str
    planner: str
    repeat: int
    status: str
    reason: str = ""
    energy_wh: float | None = None
    duration_s: float | None = None
    mean_power_w: float | None = None
    max_off_polyline_m: float | None = None
    max_off_polyline_xy_m: float | None = None
    max_off_polyline_est_xy_m: float | None = None
    gps_error_max_m: float | None = None
    max_wp_miss_m: float | None = None
    wp_miss_m: list[float] = field(default_factory=list)
    max_wp_miss_est_m: float | None = None
    track_rms_m: float | None = None
    max_speed_m_s: float | None = None
    solve_time_s: float | None = None
    planned_wh: float | None = None
    planned_s: float | None = None
    landed: bool | None = None
    disarmed: bool | None = None
    companion: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    profile: dict | None = None

    def as_json(self) -> dict:
        return asdict(self)


def sitl_has(name: str) -> bool:
    return name in ParameterStore()


def time_limit_s(mission: Mission, planner: str) -> float:
    """Simulated seconds a flight may take before it counts as timed out (generous)."""
    speed = 5.0 if planner == "auto-stop5" else 8.0
    stops = 6.0 * len(mission.points_m)
    return 180.0 + 2.5 * (mission.length_m / speed + stops)


def fly_one(mission: Mission, planner: str, wind: Wind, repeat: int, speedup: float,
            keep_profile: bool = False, gps: str | None = None) -> Flight:
    t0 = time.monotonic()
    rec = Flight(mission.name, wind.label, planner, repeat, "ok")
    params = dict(BASE_PARAMS)
    if wind.speed_m_s > 0:
        if not sitl_has("SIM_WIND_SPD"):
            rec.status, rec.reason = "not available", "the SITL has no SIM_WIND_SPD yet"
            return rec
        params.update(wind.params())
    params.update(AUTO_PLANNERS.get(planner, {}))
    try:
        with InProcessSitl(speedup, params, seed=repeat, gps=gps) as sitl:
            if sitl.unknown_params:
                rec.notes.append("SITL lacks " + ", ".join(sitl.unknown_params))
            limit = time_limit_s(mission, planner)
            if planner in AUTO_PLANNERS:
                out = fly_auto(sitl, mission, limit)
            else:
                out = fly_companion(sitl, mission, planner, V_MAX_M_S, A_MAX_M_S2, speedup,
                                    limit, (wind.speed_m_s, wind.from_deg))
            samples = list(sitl.recorder.samples)
            home_down = sitl.vehicle.home_ned()[2]
    except NotAvailable as exc:
        rec.status, rec.reason = "not available", str(exc)
        return rec
    except (FlightError, TimeoutError, OSError) as exc:
        rec.status, rec.reason = "error", f"{type(exc).__name__}: {exc}"[:600]
        rec.wall_s = time.monotonic() - t0
        return rec
    rec.status, rec.reason = out.status, out.reason
    rec.solve_time_s, rec.planned_wh, rec.planned_s = out.solve_time_s, out.planned_wh, \
        out.planned_s
    rec.companion = out.companion
    try:
        m = flight_metrics(samples, mission, home_down)
    except MetricsError as exc:
        rec.status, rec.reason = "failed", str(exc)
    else:
        rec.energy_wh, rec.duration_s, rec.mean_power_w = m.energy_wh, m.duration_s, \
            m.mean_power_w
        rec.max_off_polyline_m, rec.max_off_polyline_xy_m = m.max_off_polyline_m, \
            m.max_off_polyline_xy_m
        rec.max_off_polyline_est_xy_m, rec.gps_error_max_m = m.max_off_polyline_est_xy_m, \
            m.gps_error_max_m
        rec.wp_miss_m, rec.max_wp_miss_m = list(m.wp_miss_m), m.max_wp_miss_m
        rec.max_wp_miss_est_m = max(m.wp_miss_est_m)
        rec.track_rms_m, rec.max_speed_m_s = m.track_rms_m, m.max_speed_m_s
        rec.landed, rec.disarmed = m.landed, m.disarmed
        if keep_profile:
            rec.profile = profile(samples)
    rec.wall_s = time.monotonic() - t0
    return rec


NUMERIC = ("energy_wh", "duration_s", "mean_power_w", "max_off_polyline_m",
           "max_off_polyline_xy_m", "max_off_polyline_est_xy_m", "gps_error_max_m",
           "max_wp_miss_m", "max_wp_miss_est_m", "track_rms_m", "max_speed_m_s",
           "solve_time_s", "planned_wh", "planned_s")


def median_flight(flights: list[Flight]) -> Flight:
    """One row from repeats: the median of each figure over the flights that succeeded
    (the first flight's identity, status "ok" if any succeeded)."""
    ok = [f for f in flights if f.status == "ok" and f.energy_wh is not None]
    if not ok:
        return flights[0]
    row = Flight(ok[0].mission, ok[0].wind, ok[0].planner, len(flights), "ok",
                 notes=sorted({n for f in flights for n in f.notes}))
    if len(ok) < len(flights):
        row.notes.append(f"{len(flights) - len(ok)} of {len(flights)} repeats failed: "
                         + "; ".join(f.reason for f in flights if f not in ok)[:300])
    for name in NUMERIC:
        vals = [getattr(f, name) for f in ok if getattr(f, name) is not None]
        vals = [v for v in vals if math.isfinite(v)]
        setattr(row, name, statistics.median(vals) if vals else None)
    row.wp_miss_m = [statistics.median(col) for col in zip(*(f.wp_miss_m for f in ok),
                                                              strict=True)]
    row.landed = all(f.landed for f in ok)
    row.disarmed = all(f.disarmed for f in ok)
    row.profile = next((f.profile for f in ok if f.profile), None)
    row.companion = ok[0].companion
    row.wall_s = sum(f.wall_s for f in flights)
    return row


def run_matrix(missions: list[Mission], planners: list[str], winds: list[Wind], repeats: int,
               speedup: float, profile_mission: str | None,
               progress: Callable[[Flight], None] = lambda f: None,
               gps: str | None = None) -> list[Flight]:
    """Every combination, repeated; returns one median row per (mission, wind, planner).
    A planner found "not available" once is not tried again. ``gps``: the airframe's GPS
    receiver to fly (None: the fitted one)."""
    rows: list[Flight] = []
    unavailable: dict[str, str] = {}
    for mission in missions:
        for wind in winds:
            for planner in planners:
                if planner in unavailable:
                    rows.append(Flight(mission.name, wind.label, planner, 0, "not available",
                                       unavailable[planner]))
                    progress(rows[-1])
                    continue
                flights = []
                for r in range(repeats):
                    f = fly_one(mission, planner, wind, r, speedup,
                                keep_profile=(mission.name == profile_mission and
                                              wind.speed_m_s == 0 and r == 0), gps=gps)
                    flights.append(f)
                    progress(f)
                    if f.status == "not available":
                        if "SIM_WIND" not in f.reason:
                            unavailable[planner] = f.reason
                        break
                rows.append(median_flight(flights))
    return rows
