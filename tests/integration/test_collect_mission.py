"""A farm's data collected by three vehicles through the companion and the GCS (issue 13).

Real processes on loopback, nothing mocked: one `ecoswarm sitl --farm` process with three
vehicles 6 m apart (they share the farm's progress, as one world), each behind a fault proxy
(``ecoswarm.faultproxy``, faultless until a test cuts it), one `ecoswarm companion` process
on the three proxies, the GCS (uvicorn in this process) on the companion's routed MAVLink and
its API. As an operator would, through the GCS's HTTP API: a collect mission over the farm's
30 sensors (no waypoints: each vehicle starts where it stands), previewed, saved, started via
the companion, flown to the end.

1. ``test_thirty_sensors_collected_by_three_vehicles``: every sensor's data collected as the
   vehicles report it over MAVLink (the GCS's /farm/progress folds the NAMED_VALUE_FLOAT
   reports), every vehicle landed at home with at least the reserve, the flown separation
   (the companion's live monitor) kept.
2. ``test_a_vehicle_that_loses_its_link_hands_its_sensors_over``: the vehicle with the most
   sensors loses its link once it has collected from one of them; its GCS failsafe takes it
   home (watched directly on the SITL), the companion replans the other two over what is
   left, and every sensor is still collected, those it was to visit by the others.

Speed: the SITL at 2× (as the formation tests: the companion's link and GCS-loss timers run on
vehicle time, keep slack on a loaded box); a 120 m × 95 m field, 60 kB per sensor at 20 kB/s.
"""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pymap3d
import pytest

from companion.testing import wait_for
from ecoswarm.faultproxy import FaultProxy
from ecoswarm.reliability.stack import free_tcp_port, free_udp_port, stop_process
from ecoswarm_common.farm import Farm, Sensor, farm_to_mapping
from firmware_sitl.testing import THESIS_HOME, connect

pytestmark = pytest.mark.integration
REPO = Path(__file__).resolve().parents[2]
SPEEDUP = 2.0
LAT0, LON0 = THESIS_HOME.latitude_deg, THESIS_HOME.longitude_deg
SPACING_M = 6.0
ALT_M, SEPARATION_M, RESERVE_PCT = 8.0, 3.0, 20.0
FLOWN_TOLERANCE_M = 0.5  # as issue 16: flown minimum ≥ set − 0.5 m
HOME_TOLERANCE_M = 3.0  # landed this close to its home (GPS, RTL/LAND drift)
FLIGHT_WALL_S = 170.0
# an 800 mAh pack (8.9 Wh; the companion reads BATT_CAPACITY): two vehicles cannot carry the
# field with the 20 % reserve, three can; the autopilot's own low/critical levels below it
PARAMS = {"FS_GCS_ENABLE": 1, "BATT_CAPACITY": 800, "BATT_LOW_MAH": 100, "BATT_CRT_MAH": 50}
SMALL_PACK = {"BATT_CAPACITY": 240, "BATT_LOW_MAH": 30, "BATT_CRT_MAH": 15, "BATT_LOW_VOLT": 0,
              "BATT_CRT_VOLT": 0}  # a pack smaller than the mission says, set in flight


def shrink_pack(url: str, sysid: int) -> None:
    """Give vehicle ``sysid`` the ``SMALL_PACK`` in flight: it reaches its reserve early."""
    set_params(url, sysid, SMALL_PACK)


def geo(east_m: float, north_m: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(east_m, north_m, 0.0, LAT0, LON0, 0.0)
    return float(lat), float(lon)


def enu(lat: float, lon: float) -> np.ndarray:
    e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, LAT0, LON0, 0.0)
    return np.array([e, n])


def farm(seed: int = 13) -> Farm:
    rng = np.random.default_rng(seed)
    sensors = []
    for i in range(30):
        lat, lon = geo(float(rng.uniform(-50.0, 70.0)), float(rng.uniform(15.0, 110.0)))
        sensors.append(Sensor(f"S{i + 1}", lat, lon, 25.0, 60.0, 20.0))
    return Farm("test field", tuple(sensors))


def mission(f: Farm) -> dict:
    return {"name": "collect the field", "kind": "collect",
            "limits": {"v_max_m_s": 8.0, "a_max_m_s2": 3.0},
            "altitude_m": ALT_M, "separation_m": SEPARATION_M, "safety_distance_m": 1.0,
            "reserve_pct": RESERVE_PCT, "finish": "land", "auto_estimate": False,
            "vehicles": [{"sysid": s} for s in (1, 2, 3)],
            "sensors": [{"name": s.name, "lat": s.lat_deg, "lon": s.lon_deg,
                         "range_m": s.range_m, "data_kb": s.data_kb,
                         "link_rate_kb_s": s.link_rate_kb_s} for s in f.sensors]}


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
        wait_for(healthy, 60.0, "the companion's API")
    except BaseException:
        proc.kill()
        raise
    return proc, url


def farm_world(sitl_factory, tmp_path: Path) -> tuple[Farm, list, list[FaultProxy]]:  # noqa: ANN001
    """The farm, one `ecoswarm sitl --farm` process with three vehicles on it, a fault proxy
    in front of each (faultless until a test cuts it)."""
    f = farm()
    farm_path = tmp_path / "farm.json"
    farm_path.write_text(json.dumps(farm_to_mapping(f)))
    sitl = sitl_factory(instances=3, speedup=SPEEDUP, params=PARAMS,
                        extra_args=["--farm", str(farm_path), "--spacing", str(SPACING_M)])
    return f, sitl, [FaultProxy.tcp(target=(s.host, s.tcp_port)).__enter__() for s in sitl]


@pytest.fixture
def stack(sitl_factory, tmp_path: Path) -> Iterator[dict]:
    """Three SITL vehicles on one farm → a fault proxy each → one companion → the GCS."""
    from gcs.core.config import Settings

    f, sitl, proxies = farm_world(sitl_factory, tmp_path)
    udp = free_udp_port()
    comp, comp_url = start_companion([p.uri for p in proxies], udp, tmp_path / "companion")
    token_file = tmp_path / "companion" / "api_token"
    try:
        settings = Settings(state_dir=tmp_path / "gcs", links=[f"udpin:127.0.0.1:{udp}"],
                            companion_url=comp_url, companion_token_file=token_file,
                            heartbeat_hz=10.0, tile_url="")
        with running_gcs(settings) as gcs:
            companion = httpx.Client(base_url=comp_url + "/api/v1", timeout=30.0, headers={
                "Authorization": f"Bearer {token_file.read_text().strip()}"})
            yield {"gcs": gcs, "companion": companion, "sitl": sitl, "proxies": proxies,
                   "farm": f, "log": tmp_path / "companion" / "companion.log"}
            companion.close()
    finally:
        stop_process(comp)
        for p in proxies:
            p.__exit__(None, None, None)


@contextlib.contextmanager
def running_gcs(settings) -> Iterator[httpx.Client]:  # noqa: ANN001 - gcs Settings
    """The GCS (uvicorn in a thread of this process) on ``settings``: a client logged in as
    the first admin, its password changed."""
    import uvicorn

    from gcs.app import create_app

    port = free_tcp_port()
    server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1",
                                           port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    gcs = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=90.0)
    try:
        def up() -> bool:
            try:
                return gcs.get("/health").status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(up, 60.0, "the GCS's API", 0.1)
        r = gcs.post("/auth/login", json={"username": "admin", "password": "admin"})
        gcs.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
        r = gcs.post("/auth/password", json={"old_password": "admin",
                                             "new_password": "collect-pass-1"})
        assert r.status_code == 200, r.text
        yield gcs
    finally:
        gcs.close()
        server.should_exit = True
        thread.join(15)


def wait_vehicles(gcs: httpx.Client) -> dict[int, dict]:
    def ready() -> dict[int, dict] | None:
        vs = {v["sysid"]: v for v in gcs.get("/vehicles").json()}
        ok = set(vs) >= {1, 2, 3} and all(vs[s]["connected"] and vs[s]["gps_fix"] >= 3
                                          and vs[s]["lat"] is not None for s in (1, 2, 3))
        return vs if ok else None
    return wait_for(ready, 60.0, "vehicles 1-3 in the GCS with a 3-D fix")  # type: ignore


def plan_and_start(stack: dict) -> tuple[dict, int]:
    """Preview (all 30 sensors assigned), save, start via the companion: (preview, GCS id)."""
    gcs = stack["gcs"]
    wait_vehicles(gcs)
    body = mission(stack["farm"])
    r = gcs.post("/plans", json=body)
    assert r.status_code == 200, r.text
    preview = r.json()
    assigned = sorted(v["index"] for vp in preview["vehicles"] for v in vp["visits"])
    assert assigned == list(range(30)), assigned  # every sensor, once
    return preview, save_and_start(gcs, body)


def save_and_start(gcs: httpx.Client, body: dict) -> int:
    """Save the mission ``body`` at the GCS and start it via the companion(s): its GCS id."""
    r = gcs.post("/missions", json=body)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    r = gcs.post(f"/missions/{mid}/start", json={"via": "companion"})
    assert r.status_code == 200, r.text
    return mid


def wait_end(stack: dict, mid: int) -> tuple[dict, dict]:
    gcs, companion = stack["gcs"], stack["companion"]
    end = ("done", "failed", "aborted", "lost")
    try:
        progress = wait_for(lambda: (p := gcs.get(f"/missions/{mid}/progress").json())[
            "state"] in end and p, FLIGHT_WALL_S, f"GCS mission {mid} to end", 0.5)
    finally:
        records = companion.get("/missions").json()
        record = companion.get(f"/missions/{records[-1]['id']}").json() if records else {}
        print("\nflown", {k: record.get(k) for k in ("state", "reason", "min_separation_m",
                                                     "replans", "measured")},
              "\nevents", record.get("events"))
    return progress, record  # type: ignore[return-value]


def all_collected(gcs: httpx.Client) -> dict:
    """The farm as the vehicles report it over MAVLink, once every sensor is complete."""
    return wait_for(lambda: (p := gcs.get("/farm/progress").json())["complete"] == 30 and p,
                    20.0, "all 30 sensors reported complete", 0.5)  # type: ignore


def landed_home_with_reserve(gcs: httpx.Client, sysids: list[int]) -> dict[int, dict]:
    def landed() -> dict[int, dict] | None:
        vs = {v["sysid"]: v for v in gcs.get("/vehicles").json()}
        return vs if all(not vs[s]["armed"] for s in sysids) else None
    vs = wait_for(landed, 60.0, f"vehicles {sysids} landed and disarmed", 0.5)
    for s in sysids:
        v = vs[s]  # type: ignore[index]
        home = enu(LAT0, LON0) + np.array([SPACING_M * (s - 1), 0.0])
        off = float(np.linalg.norm(enu(v["lat"], v["lon"]) - home))
        assert off <= HOME_TOLERANCE_M, (s, off)
        assert v["battery_pct"] is not None and v["battery_pct"] >= RESERVE_PCT, (s, v)
        print(f"sysid {s}: landed {off:.1f} m from home, battery {v['battery_pct']:.0f} %")
    return vs  # type: ignore[return-value]


class Watch:
    """Reads one SITL vehicle's port (sends nothing: no heartbeat that would look like a
    GCS): the modes it flew, whether it disarmed after an RTL, its last position."""

    def __init__(self, url: str) -> None:
        self.conn = connect(url)
        self.modes: set[str] = set()
        self.disarmed_after_rtl = False
        self.last_position: tuple[float, float] = (math.nan, math.nan)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True,
                                     timeout=0.5)
            if m is None:
                continue
            if m.get_type() == "HEARTBEAT":
                self.modes.add(self.conn.flightmode)
                if "RTL" in self.modes and not m.base_mode & 128:
                    self.disarmed_after_rtl = True
            else:
                self.last_position = (m.lat * 1e-7, m.lon * 1e-7)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()


def test_thirty_sensors_collected_by_three_vehicles(stack: dict) -> None:
    preview, mid = plan_and_start(stack)
    progress, record = wait_end(stack, mid)
    flying = sorted(v["sysid"] for v in record["vehicles"])  # the companion's own plan
    assert flying == [1, 2, 3], flying
    assert progress["state"] == "done", (progress, record.get("reason"))
    assert record["state"] == "done", record
    farm_now = all_collected(stack["gcs"])
    assert farm_now["fraction"] == pytest.approx(1.0, abs=1e-6)
    assert farm_now["collected_kb"] == pytest.approx(30 * 60.0, abs=0.1)
    # the collection was shared: every vehicle the plan flew collected some of it
    by = {int(s) for row in farm_now["sensors"] for s, kb in row["by_sysid_kb"].items()
          if kb > 0}
    assert by >= set(flying), (by, flying)
    landed_home_with_reserve(stack["gcs"], flying)
    assert record["min_separation_m"] is not None
    assert record["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, record
    print("preview", {k: preview[k] for k in ("duration_s", "min_separation_m",
                                               "solve_time_s")},
          [(v["sysid"], len(v["visits"]), round(v["energy_wh"], 2)) for v in
           preview["vehicles"]])


def test_a_vehicle_that_loses_its_link_hands_its_sensors_over(stack: dict) -> None:
    gcs = stack["gcs"]
    preview, mid = plan_and_start(stack)
    first = wait_for(lambda: stack["companion"].get("/missions").json(), 30.0,
                     "the companion's mission")[0]
    cut = max(first["vehicles"], key=lambda v: len(v["visits"]))  # the companion's plan
    sysid = cut["sysid"]
    inst = next(s for s in stack["sitl"] if s.sysid == sysid)

    # cut late enough that the other two can carry what it leaves (the packs are sized so that
    # two cannot carry the whole field): collecting, two to four sensors still on its list
    def under_way() -> tuple[dict, dict] | None:
        rec = stack["companion"].get(f"/missions/{first['id']}").json()
        if rec["state"] not in ("flying", "paused") or rec["phase"] != "tracking":
            return None
        p = gcs.get("/farm/progress").json()
        rows = {r["index"]: r for r in p["sensors"]}
        mine = [i for i, r in rows.items() if r["by_sysid_kb"].get(str(sysid), 0) > 0]
        visits = next(v for v in rec["vehicles"] if v["sysid"] == sysid)["visits"]
        pending = [v for v in visits if (rows.get(v["index"]) or {}).get("remaining_kb")]
        return (rec, p) if mine and 2 <= len(pending) <= 4 else None

    rec, before = wait_for(under_way, 120.0, f"sysid {sysid} under way", 0.2)
    stack["proxies"][sysid - 1].cut()
    # its assignment now (the record's figures follow every replan) and what it had left
    at_cut = {r["index"]: r for r in before["sensors"]}
    current = next(v for v in rec["vehicles"] if v["sysid"] == sysid)["visits"]

    def left(i: int) -> float:
        r = at_cut.get(i)
        return 60.0 if r is None or r["remaining_kb"] is None else r["remaining_kb"]

    def others_kb(row: dict | None) -> float:
        return 0.0 if row is None else sum(kb for s, kb in row["by_sysid_kb"].items()
                                           if s != str(sysid))

    handed = {v["index"] for v in current if left(v["index"]) > 1e-3}
    left_kb = sum(left(i) for i in handed)
    assert handed and left_kb > 0, (current, at_cut)  # it had sensors left to hand over
    watch = Watch(inst.pymavlink_url)  # straight to the SITL, sending nothing
    try:
        progress, record = wait_end(stack, mid)
        assert progress["state"] == "done", (progress, record.get("reason"))
        assert any(f"sysid {sysid} leaves the flight: link lost" in e for e in
                   record["events"]), record["events"]
        assert record["replans"] >= 1
        farm_now = all_collected(gcs)
        # what it left was collected by the others: its own reports stop at the cut (it may
        # still pick up a sensor it flies over on its way home, which the SITL's shared total
        # shows and the others then find complete), so most, not every kB, is theirs
        final = {r["index"]: r for r in farm_now["sensors"]}
        theirs_kb = sum(others_kb(final.get(i)) - others_kb(at_cut.get(i)) for i in handed)
        print(f"handed over {len(handed)} sensors with {left_kb:.0f} kB left at the cut; "
              f"the others collected {theirs_kb:.0f} kB of them after it")
        assert theirs_kb >= 0.5 * left_kb, (theirs_kb, left_kb)
        others = [s for s in (v["sysid"] for v in first["vehicles"]) if s != sysid]
        landed_home_with_reserve(gcs, others)
        assert record["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, record
        # the cut vehicle went home on its own failsafe (RTL) and landed there
        wait_for(lambda: "RTL" in watch.modes and watch.disarmed_after_rtl, 60.0,
                 f"sysid {sysid} RTL and disarmed", 0.5)
        home = enu(LAT0, LON0) + np.array([SPACING_M * (sysid - 1), 0.0])
        off = float(np.linalg.norm(enu(*watch.last_position) - home))
        assert off <= HOME_TOLERANCE_M and math.isfinite(off), off
    finally:
        watch.close()


def set_params(url: str, sysid: int, values: dict[str, float]) -> None:
    """PARAM_SET each value on one SITL vehicle (its own port), each confirmed by PARAM_VALUE."""
    conn = connect(url)
    try:
        for name, value in values.items():
            for _ in range(5):
                conn.mav.param_set_send(sysid, 1, name.encode(), float(value), 9)
                m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                while m is not None and m.param_id != name:
                    m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                if m is not None and m.param_value == pytest.approx(value):
                    break
            else:
                raise AssertionError(f"sysid {sysid}: {name} = {value} not confirmed")
    finally:
        conn.close()


def test_a_vehicle_at_its_battery_reserve_hands_its_sensors_over(stack: dict) -> None:
    """The operator's figure is wrong for one vehicle: the mission says 8.9 Wh for each, but
    the vehicle with the most sensors really carries a 240 mAh pack (set in flight, its own
    low/critical levels below the reserve): it shows the 20 % reserve before its route ends,
    the companion sends it home (RTL) and the others collect what it leaves."""
    gcs = stack["gcs"]
    body = mission(stack["farm"])
    for v in body["vehicles"]:
        v["battery_wh"] = 8.9
    wait_vehicles(gcs)
    mid = save_and_start(gcs, body)
    first = wait_for(lambda: stack["companion"].get("/missions").json(), 30.0,
                     "the companion's mission")[0]
    small = max(first["vehicles"], key=lambda v: len(v["visits"]))
    sysid = small["sysid"]
    inst = next(s for s in stack["sitl"] if s.sysid == sysid)
    shrink_pack(inst.pymavlink_url, sysid)
    watch = Watch(inst.pymavlink_url)

    def leaving() -> tuple[dict, dict] | None:  # its assignment and the farm as it leaves
        rec = stack["companion"].get(f"/missions/{first['id']}").json()
        if rec["state"] not in ("flying", "paused"):
            raise AssertionError(f"mission ended before sysid {sysid} left: {rec['events']}")
        if not any(f"sysid {sysid} leaves the flight" in e for e in rec["events"]):
            return None
        return rec, gcs.get("/farm/progress").json()

    try:
        rec, at_leave = wait_for(leaving, FLIGHT_WALL_S, f"sysid {sysid} at its reserve", 0.2)
        rows = {r["index"]: r for r in at_leave["sensors"]}
        visits = next(v for v in rec["vehicles"] if v["sysid"] == sysid)["visits"]
        handed = {v["index"] for v in visits if (rows.get(v["index"]) or {}).get(
            "remaining_kb", 60.0) > 1e-3}
        print("at its reserve:", [(v["index"], (rows.get(v["index"]) or {}).get("remaining_kb"))
                                  for v in visits], rec["events"][-3:])
        progress, record = wait_end(stack, mid)
        assert progress["state"] == "done", (progress, record.get("reason"))
        gone = [e for e in record["events"] if f"sysid {sysid} leaves the flight" in e]
        assert gone and "≤ the reserve 20%: RTL" in gone[0], record["events"]
        assert "RTL" in watch.modes, watch.modes
        farm_now = all_collected(gcs)
        after = record["events"][record["events"].index(gone[0]):]
        print("reserve handoff:", after, "; collected", farm_now["collected_kb"], "kB")
        # it left sensors behind, and the others collected them after it left
        final = {r["index"]: r for r in farm_now["sensors"]}
        theirs = sum(kb for i in handed for s, kb in final[i]["by_sysid_kb"].items()
                     if s != str(sysid)) - sum(kb for i in handed for s, kb in (
                         rows.get(i) or {"by_sysid_kb": {}})["by_sysid_kb"].items()
                         if s != str(sysid))
        print(f"it left {len(handed)} sensors; the others collected {theirs:.0f} kB of them")
        # the others replanned over what it left (how much that is depends on the replans
        # before: the kB themselves are checked in the link test), and it is all in
        assert any(e.startswith("replanned:") for e in after[1:]), after
        others = [v["sysid"] for v in first["vehicles"] if v["sysid"] != sysid]
        landed_home_with_reserve(gcs, others)
        assert record["min_separation_m"] >= SEPARATION_M - FLOWN_TOLERANCE_M, record
    finally:
        watch.close()
