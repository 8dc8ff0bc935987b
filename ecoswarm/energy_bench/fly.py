"""Fly one mission in an in-process SITL: as ArduCopter-style AUTO, or through the companion.

AUTO: the mission is uploaded over MAVLink with pymavlink's mission protocol (COUNT →
REQUEST(_INT) → ITEM_INT … → ACK), seq 0 home, NAV_TAKEOFF to the first waypoint's altitude,
one NAV_WAYPOINT per further waypoint, NAV_LAND "here" (lat/lon 0) at the last one; then
GUIDED, arm, AUTO, as a MAVProxy user does. The bench's MAVLink connection is closed once AUTO
runs (the SITL has ``FS_GCS_ENABLE=0``): the flight is watched in-process.

Companion: a real ``ecoswarm companion`` process (``--speedup`` = the SITL's) talks real
MAVLink to the SITL's TCP port; the bench plans with ``POST /plans`` (solve time, planned
energy), creates the mission with ``POST /missions`` (finish ``land``) and starts it. A
planner the companion does not accept (422 naming ``planner``) is reported "not available".

Both end when the vehicle has disarmed after a flight, or at a simulated-time limit.
"""

from __future__ import annotations

import math
import os
import secrets
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from ecoswarm.energy_bench.missions import Mission
from ecoswarm.energy_bench.sitl import InProcessSitl
from ecoswarm.reliability.stack import free_tcp_port, stop_process
from firmware_sitl.testing import command_long, connect, wait_prearm

REPO = Path(__file__).resolve().parents[2]
NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_SET_MODE, ARM = 16, 21, 22, 176, 400
FRAME_GLOBAL, FRAME_RELATIVE = 0, 3
GUIDED, AUTO = 4, 3


class FlightError(RuntimeError):
    """A flight that could not be flown; the message says where it stopped."""


class NotAvailable(FlightError):
    """The companion does not accept this planner (yet)."""


@dataclass
class FlightOutcome:
    """What a flight function reports besides the SITL recording."""

    status: str = "ok"  # ok | timeout | failed
    reason: str = ""
    solve_time_s: float | None = None
    planned_wh: float | None = None
    planned_s: float | None = None
    companion: dict = field(default_factory=dict)  # the mission record's figures


def _wait_sim(sitl: InProcessSitl, limit_s: float, done, poll_s: float = 0.05) -> bool:
    """Wait (wall) until ``done()`` or until simulated time passes ``limit_s``."""
    while sitl.time_s < limit_s:
        if done():
            return True
        if not sitl.alive:
            raise FlightError(f"the SITL stopped at t={sitl.time_s:.1f} s: {sitl.error!r}")
        time.sleep(poll_s)
    return bool(done())


# -- AUTO ------------------------------------------------------------------------------------------
def mission_items(mission: Mission, home_lat: float, home_lon: float,
                  home_alt_amsl: float) -> list[tuple[int, int, float, float, float]]:
    """(command, frame, lat, lon, alt) from seq 0 (home) to the final NAV_LAND."""
    wps = mission.waypoints()
    items = [(NAV_WAYPOINT, FRAME_GLOBAL, home_lat, home_lon, home_alt_amsl),
             (NAV_TAKEOFF, FRAME_RELATIVE, 0.0, 0.0, wps[0]["alt_m"])]
    first = mission.points_m[0]
    start = 1 if math.hypot(first[0], first[1]) < 0.5 else 0  # the take-off point itself
    items += [(NAV_WAYPOINT, FRAME_RELATIVE, w["lat"], w["lon"], w["alt_m"])
              for w in wps[start:]]
    items.append((NAV_LAND, FRAME_RELATIVE, 0.0, 0.0, 0.0))
    return items


def upload_mission(conn, items: list[tuple[int, int, float, float, float]],
                   timeout_s: float = 1.5, retries: int = 5) -> None:
    """The MAVLink mission upload (MISSION_COUNT, answer each request, wait for the ACK)."""
    tsys = conn.target_system
    conn.mav.mission_count_send(tsys, 1, len(items), 0)
    misses = 0
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=timeout_s)
        if msg is None:
            misses += 1
            if misses > retries:
                raise FlightError("mission upload: no request or ACK from the vehicle")
            conn.mav.mission_count_send(tsys, 1, len(items), 0)
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise FlightError(f"mission upload refused: MAV_MISSION_RESULT {msg.type}")
            return
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            continue
        cmd, frame, lat, lon, alt = items[seq]
        conn.mav.mission_item_int_send(tsys, 1, seq, frame, cmd, 0, 1, 0, 0, 0, 0,
                                       int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0)


def fly_auto(sitl: InProcessSitl, mission: Mission, time_limit_s: float) -> FlightOutcome:
    # patient: on a fresh checkout the first vehicle compiles the SITL's numba kernels (cached
    # per source file afterwards), which takes tens of seconds on two busy cores
    conn = connect(sitl.url, timeout_s=120.0)
    try:
        wait_prearm(conn, timeout_s=30.0)
        home = sitl.vehicle.home
        if home is None:
            raise FlightError("no home position after the pre-arm checks")
        upload_mission(conn, mission_items(mission, home.latitude_deg, home.longitude_deg,
                                           home.altitude_amsl_m))
        for cmd, params in ((DO_SET_MODE, (1, GUIDED)), (ARM, (1,)), (DO_SET_MODE, (1, AUTO))):
            result = command_long(conn, cmd, *params)
            if result != 0:
                raise FlightError(f"command {cmd}{params} refused: MAV_RESULT {result}")
    finally:
        conn.close()
    done = _wait_sim(sitl, sitl.time_s + time_limit_s, sitl.recorder.disarmed_after_flight.is_set)
    return FlightOutcome() if done else FlightOutcome("timeout", "not landed and disarmed "
                                                      f"within {time_limit_s:.0f} s")


# -- companion ----------------------------------------------------------------------------------
class CompanionProcess:
    """``ecoswarm companion`` on a free API port, talking to the SITL over TCP."""

    def __init__(self, sitl_url: str, speedup: float, workdir: Path) -> None:
        self.token = secrets.token_urlsafe(18)
        self.port = free_tcp_port()
        self.url = f"http://127.0.0.1:{self.port}/api/v1"
        self.log_path = workdir / "companion.log"
        cmd = [sys.executable, "-m", "ecoswarm.cli", "companion", "--autopilot", sitl_url,
               "--api", f"127.0.0.1:{self.port}", "--state-dir", str(workdir / "state"),
               "--speedup", str(speedup)]
        # the link timeout is in companion (vehicle) time: at 5x its 3 s are 0.6 s of wall time,
        # which a loaded 2-core host stalls for; 3 s of wall time stays a lost link
        env = dict(os.environ, PYTHONUNBUFFERED="1", ECOSWARM_COMPANION_API_TOKEN=self.token,
                   ECOSWARM_COMPANION_LINK_TIMEOUT_S=str(3.0 * max(1.0, speedup)))
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                                         env=env, start_new_session=True)
        self.http = httpx.Client(base_url=self.url, timeout=120.0,
                                 headers={"Authorization": f"Bearer {self.token}"})

    def log_tail(self, chars: int = 2000) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def wait_up(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise FlightError(f"companion exited ({self.proc.returncode}):\n"
                                  + self.log_tail())
            try:
                v = self.http.get("/vehicles/1", timeout=2.0)
                if v.status_code == 200 and v.json().get("connected") and \
                        (v.json().get("gps_fix") or 0) >= 3 and v.json().get("lat") is not None:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise FlightError("companion did not see the vehicle ready:\n" + self.log_tail())

    def close(self) -> None:
        self.http.close()
        stop_process(self.proc)


def mission_body(mission: Mission, planner: str, v_max: float, a_max: float,
                 wind_speed_m_s: float = 0.0, wind_from_deg: float = 0.0) -> dict:
    """The operator's mission as POSTed: finish land, and the wind the operator reports (the
    SITL's mean wind: an operator reads it off a weather station or the autopilot's estimate)."""
    return {"name": f"bench {mission.name} {planner}", "planner": planner,
            "limits": {"v_max_m_s": v_max, "a_max_m_s2": a_max}, "safety_distance_m": 1.0,
            "altitude_m": mission.points_m[0][2], "finish": "land", "setpoint_rate_hz": 25,
            "wind_speed_m_s": wind_speed_m_s, "wind_from_deg": wind_from_deg,
            "vehicles": [{"sysid": 1, "waypoints": mission.waypoints()}]}


def _refuses_planner(response: httpx.Response) -> bool:
    if response.status_code != 422:
        return False
    try:
        detail = response.json().get("detail", [])
    except ValueError:
        return False
    return isinstance(detail, list) and any(
        "planner" in [str(x) for x in d.get("loc", [])] for d in detail if isinstance(d, dict))


def fly_companion(sitl: InProcessSitl, mission: Mission, planner: str, v_max: float,
                  a_max: float, speedup: float, time_limit_s: float,
                  wind: tuple[float, float] = (0.0, 0.0)) -> FlightOutcome:
    """Fly through a companion process; ``wind`` (speed m/s, from deg) goes to the planner."""
    with tempfile.TemporaryDirectory(prefix="ecoswarm-energy-") as tmp:
        comp = CompanionProcess(sitl.url, speedup, Path(tmp))
        try:
            return _fly_companion(sitl, comp, mission_body(mission, planner, v_max, a_max,
                                                           *wind), time_limit_s)
        except NotAvailable:
            raise
        except FlightError as exc:
            comp.close()  # its log is complete once it has exited
            raise FlightError(f"{exc}; companion log: ...{comp.log_tail(700)}") from exc
        finally:
            comp.close()


def _fly_companion(sitl: InProcessSitl, comp: CompanionProcess, body: dict,
                   time_limit_s: float) -> FlightOutcome:
    comp.wait_up()
    # the vehicle must be ready (pre-arm, home) before planning: routes start where it is
    _wait_sim(sitl, sitl.time_s + 30.0, lambda: sitl.vehicle.home is not None)
    r = comp.http.post("/plans", json=body)
    if _refuses_planner(r):
        raise NotAvailable(f"the companion does not accept planner {body['planner']!r}")
    if r.status_code != 200:
        raise FlightError(f"POST /plans {r.status_code}: {r.text[:400]}")
    plan = r.json()
    out = FlightOutcome(solve_time_s=plan.get("solve_time_s"),
                        planned_wh=plan["vehicles"][0].get("energy_wh"),
                        planned_s=plan["vehicles"][0].get("duration_s"))
    r = comp.http.post("/missions", json=body)
    if r.status_code != 201:
        raise FlightError(f"POST /missions {r.status_code}: {r.text[:400]}")
    mid = r.json()["id"]
    r = comp.http.post(f"/missions/{mid}/start")
    if r.status_code != 200:
        raise FlightError(f"start {r.status_code}: {r.text[:400]}")
    state: dict = {}

    def finished() -> bool:
        nonlocal state
        state = comp.http.get(f"/missions/{mid}").json()
        if state["state"] in ("failed", "aborted"):
            return True
        return state["state"] == "done" and sitl.recorder.disarmed_after_flight.is_set()

    ok = _wait_sim(sitl, sitl.time_s + time_limit_s, finished, poll_s=0.2)
    out.companion = {k: state.get(k) for k in ("state", "reason", "tracking_rms_m",
                                               "tracking_max_m", "streamer_stalls",
                                               "replans", "events")}
    out.companion["measured"] = state.get("measured", {}).get("1", {})
    if not ok:
        out.status, out.reason = "timeout", (f"mission {state.get('state')} and vehicle not "
                                             f"disarmed within {time_limit_s:.0f} s")
    elif state["state"] != "done":
        out.status, out.reason = "failed", f"mission {state['state']}: {state.get('reason')}"
    return out
