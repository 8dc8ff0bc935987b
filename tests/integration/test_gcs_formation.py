"""A two-vehicle formation flown through the GCS keeps the separation the operator set.

Real processes on loopback, nothing mocked: two SITL vehicles 5 m apart, one `ecoswarm
companion` process on both (routing their MAVLink to the GCS over UDP) and the GCS (uvicorn in
this process) that knows the companion's API and token. As an operator would, through the GCS's
HTTP API: a mission whose straight paths cross (vehicle 1 to the north-east, vehicle 2 to the
north-west, both would reach the crossing at once), ``separation_m`` 2.5 with the formation
planner ``irrtoptacc``, previewed (the preview reports the planned minimum separation), saved,
started via the companion and flown to the end. The figure that matters is the *flown* one: the
minimum distance between the two vehicles' measured positions, which the companion monitors in
flight and keeps in its mission record, must be at least the set separation less 0.5 m (issue
16, "must show"). The vehicles are checked to have flown: the mission is done and each hovers
at its own goal, as the GCS's telemetry shows.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pymap3d
import pytest

from companion.testing import wait_for
from ecoswarm.reliability.stack import free_tcp_port, free_udp_port, stop_process
from firmware_sitl.testing import THESIS_HOME
from firmware_sitl.types import GeoPoint

pytestmark = pytest.mark.integration
REPO = Path(__file__).resolve().parents[2]
SPEEDUP = 2.0  # the companion's link and GCS-loss timers run on vehicle time: keep slack
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg
SEPARATION_M = 2.5
FLOWN_TOLERANCE_M = 0.5  # issue 16: flown minimum ≥ set − 0.5 m
ALT_M = 3.0


def geo(x_east_m: float, y_north_m: float) -> dict:
    lat, lon, _ = pymap3d.enu2geodetic(x_east_m, y_north_m, 0.0, LAT0, LON0, 0.0)
    return {"lat": float(lat), "lon": float(lon)}


def enu(lat: float, lon: float) -> tuple[float, float]:
    e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, LAT0, LON0, 0.0)
    return float(e), float(n)


# homes: vehicle 1 at (0, 0), vehicle 2 5 m east; goals 6 m north, swapped east-west: the
# straight lines cross at (2.5, 3) and, flown alike, both vehicles would be there at once
GOALS = {1: (5.0, 6.0), 2: (0.0, 6.0)}


def mission(separation_m: float) -> dict:
    return {"name": "crossing pair", "planner": "irrtoptacc",
            "limits": {"v_max_m_s": 2.0, "a_max_m_s2": 2.0},
            "safety_distance_m": 0.5, "separation_m": separation_m, "altitude_m": ALT_M,
            "finish": "hold", "dt_s": 0.5,
            # no AUTO-flight energy estimate (an in-process SITL run beside each plan): not
            # what is tested here, and it takes the companion's CPU just before take-off
            "auto_estimate": False,
            "vehicles": [{"sysid": 1, "waypoints": [geo(0.0, 0.0), geo(*GOALS[1])]},
                         {"sysid": 2, "waypoints": [geo(5.0, 0.0), geo(*GOALS[2])]}]}


def start_companion(autopilots: list[str], gcs_udp: int, state_dir: Path,
                    ) -> tuple[subprocess.Popen, str]:
    api = free_tcp_port()
    cmd = [sys.executable, "-m", "ecoswarm.cli", "companion", "--gcs",
           f"udp:127.0.0.1:{gcs_udp}", "--api", f"127.0.0.1:{api}", "--state-dir",
           str(state_dir), "--speedup", str(SPEEDUP)]
    for uri in autopilots:
        cmd += ["--autopilot", uri]
    state_dir.mkdir(parents=True, exist_ok=True)
    log = open(state_dir / "companion.log", "wb")  # noqa: SIM115 - the child owns it
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                            start_new_session=True)
    log.close()
    url = f"http://127.0.0.1:{api}"

    def healthy() -> bool:
        if proc.poll() is not None:
            raise AssertionError("companion exited:\n"
                                 + (state_dir / "companion.log").read_text()[-3000:])
        try:
            return httpx.get(url + "/api/v1/health", timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    try:
        wait_for(healthy, 60.0, "the companion's API")  # its imports take a while on busy cores
    except BaseException:
        proc.kill()
        raise
    return proc, url


@pytest.fixture
def stack(sitl_factory, tmp_path: Path) -> Iterator[dict]:
    """Two SITL vehicles → one companion process → the GCS (logged in, password changed)."""
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    params = {"FS_GCS_ENABLE": 0}
    a = sitl_factory(instances=1, speedup=SPEEDUP, params=params)
    east = pymap3d.enu2geodetic(5.0, 0.0, 0.0, LAT0, LON0, 0.0)
    b = sitl_factory(instances=1, speedup=SPEEDUP, params=params,
                     home=GeoPoint(float(east[0]), float(east[1]), THESIS_HOME.altitude_amsl_m),
                     extra_args=["--sysid-base", "2", "--seed", "7"])
    udp = free_udp_port()
    comp, comp_url = start_companion([a[0].pymavlink_url, b[0].pymavlink_url], udp,
                                     tmp_path / "companion")
    token_file = tmp_path / "companion" / "api_token"  # written by the companion at start
    server = thread = None
    try:
        # heartbeats at 10 Hz: the companion's GCS-loss timer (5 s) runs on vehicle time
        settings = Settings(state_dir=tmp_path / "gcs", links=[f"udpin:127.0.0.1:{udp}"],
                            companion_url=comp_url, companion_token_file=token_file,
                            heartbeat_hz=10.0, tile_url="")
        port = free_tcp_port()
        server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1",
                                               port=port, log_level="error"))
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        gcs = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=90.0)

        def up() -> bool:
            try:
                return gcs.get("/health").status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 60.0, "the GCS's API", 0.1)
        r = gcs.post("/auth/login", json={"username": "admin", "password": "admin"})
        assert r.status_code == 200, r.text
        gcs.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
        r = gcs.post("/auth/password", json={"old_password": "admin",
                                             "new_password": "formation-pass-1"})
        assert r.status_code == 200, r.text
        companion = httpx.Client(base_url=comp_url + "/api/v1", timeout=30.0, headers={
            "Authorization": f"Bearer {token_file.read_text().strip()}"})
        yield {"gcs": gcs, "companion": companion, "companion_log": tmp_path / "companion"
               / "companion.log"}
        gcs.close()
        companion.close()
    finally:
        if server is not None:
            server.should_exit = True
            thread.join(15)
        stop_process(comp)


def wait_both_vehicles(gcs: httpx.Client) -> dict[int, dict]:
    """Both vehicles seen by the GCS (through the companion's routing) with a 3-D fix."""
    def ready() -> dict[int, dict] | None:
        vs = {v["sysid"]: v for v in gcs.get("/vehicles").json()}
        ok = set(vs) >= {1, 2} and all(vs[s]["connected"] and vs[s]["gps_fix"] >= 3
                                       and vs[s]["lat"] is not None for s in (1, 2))
        return vs if ok else None
    return wait_for(ready, 60.0, "vehicles 1 and 2 in the GCS with a 3-D fix")  # type: ignore


def fly_through_gcs(stack: dict, separation_m: float) -> tuple[dict, dict, dict]:
    """Preview, save, start via the companion, wait for the end: (preview, progress, the
    companion's mission record)."""
    gcs, companion = stack["gcs"], stack["companion"]
    wait_both_vehicles(gcs)
    body = mission(separation_m)
    r = gcs.post("/plans", json=body)  # from the vehicles' positions, as the page does
    assert r.status_code == 200, r.text
    preview = r.json()
    r = gcs.post("/missions", json=body)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    assert r.json()["body"]["separation_m"] == separation_m  # stored as the operator set it
    r = gcs.post(f"/missions/{mid}/start", json={"via": "companion"})
    assert r.status_code == 200, r.text
    assert r.json()["via"] == "companion" and r.json()["state"] == "running", r.json()
    end = ("done", "failed", "aborted", "lost")
    progress = wait_for(lambda: (p := gcs.get(f"/missions/{mid}/progress").json())["state"] in end
                    and p, 120.0, f"GCS mission {mid} to end", 0.3)
    records = companion.get("/missions").json()
    assert len(records) == 1, records  # the GCS created exactly one companion mission
    record = companion.get(f"/missions/{records[0]['id']}").json()
    print("\npreview", {k: preview[k] for k in ("status", "duration_s", "min_separation_m",
                                                 "solve_time_s")},
          "\nflown", {k: record[k] for k in ("state", "reason", "progress", "min_separation_m",
                                              "tracking_rms_m", "tracking_max_m", "replans")},
          record["events"])
    return preview, progress, record  # type: ignore[return-value]


def test_crossing_pair_flown_through_gcs_keeps_the_set_separation(stack: dict) -> None:
    # the control: without a separation asked, the same paths come within a metre (so the
    # separation below is the formation planner's doing, not the geometry's; flown so, the
    # companion measured 0.37 m)
    r = stack["gcs"].post("/plans?from_vehicle=false", json=mission(0.0))
    assert r.status_code == 200, r.text
    assert r.json()["min_separation_m"] < 1.0, r.json()["min_separation_m"]

    preview, progress, record = fly_through_gcs(stack, SEPARATION_M)

    # the preview: the formation planner kept the separation (and reports it)
    assert preview["planner"] == "irrtoptacc" and len(preview["vehicles"]) == 2
    assert preview["min_separation_m"] is not None
    assert preview["min_separation_m"] >= SEPARATION_M - 1e-6, preview["min_separation_m"]
    # the flight: done as the GCS sees it, through the companion, to the end
    assert progress["via"] == "companion" and progress["state"] == "done", progress
    assert [v["fraction"] for v in progress["vehicles"]] == [1.0, 1.0], progress
    assert record["state"] == "done" and record["progress"] == 1.0, record
    # the flown minimum between the two measured positions, monitored by the companion
    assert record["min_separation_m"] is not None, record
    assert record["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, record
    assert progress["min_separation_m"] == record["min_separation_m"]  # shown by the GCS too
    # both flew: each hovers at its own goal at the mission altitude (the GCS's telemetry),
    # which the straight lines only reach by crossing the other's
    vs = {v["sysid"]: v for v in stack["gcs"].get("/vehicles").json()}
    for s, goal in GOALS.items():
        e, n = enu(vs[s]["lat"], vs[s]["lon"])
        assert math.dist((e, n), goal) < 1.0, (s, (e, n), goal)
        assert vs[s]["armed"] and abs(vs[s]["relative_alt_m"] - ALT_M) < 1.0, vs[s]
