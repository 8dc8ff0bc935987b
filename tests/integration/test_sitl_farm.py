"""A real `ecoswarm sitl --farm` process: a pymavlink client flies GUIDED over a sensor and sees
its collected volume rise to the data volume over MAVLink (NAMED_VALUE_FLOAT), the GCS's REST
and WebSocket show it; two instances of one process share the sensors' progress and the
companion's router and API pass the reports on (issue 13 item 1)."""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.testing import Companion, Gcs, wait_for
from ecoswarm_common.farm import Farm, Sensor, farm_to_mapping
from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.testing import THESIS_HOME, command_long, connect, takeoff

pytestmark = pytest.mark.integration
SPEEDUP = 5.0


def farm_file(tmp_path: Path, sensors: list[tuple[str, float, float, float, float]]) -> Path:
    """(name, north_m, east_m of home, data_kb, range_m) at 20 kB/s, as a TOML-free JSON."""
    to_geo = NedToGeodetic(THESIS_HOME)
    farm = Farm("test", tuple(
        Sensor(name, (g := to_geo((n, e, 0.0))).latitude_deg, g.longitude_deg, range_m, data,
               20.0) for name, n, e, data, range_m in sensors))
    path = tmp_path / "farm.json"
    path.write_text(json.dumps(farm_to_mapping(farm)))
    return path


def start_gcs(links: list[str], state_dir: Path, **settings: object
              ) -> tuple[httpx.Client, object, threading.Thread]:
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(Settings(state_dir=state_dir, links=links, heartbeat_hz=5.0,
                              **settings))  # type: ignore[arg-type]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    c = httpx.Client(base_url=url + "/api/v1", timeout=20)
    wait_for(lambda: _up(c), 20.0, "the GCS API")
    tok = c.post("/auth/login", json={"username": "admin", "password": "admin"}).json()
    c.headers["Authorization"] = f"Bearer {tok['access_token']}"
    c.post("/auth/password", json={"old_password": "admin", "new_password": "operator-pass-1"})
    c.ws_url = url.replace("http", "ws") + "/api/v1/ws/telemetry"  # type: ignore[attr-defined]
    c.token = tok["access_token"]  # type: ignore[attr-defined]
    return c, server, thread


def _up(c: httpx.Client) -> bool:
    try:
        return c.get("/health").status_code == 200
    except httpx.HTTPError:
        return False


def test_flying_over_a_sensor_collects_its_data_seen_over_mavlink_and_the_gcs(
        sitl_factory, tmp_path: Path) -> None:
    # S1 40 m north: 25 m range, so a 20 m disk at 15 m; 200 kB at 20 kB/s = 10 s inside
    farm = farm_file(tmp_path, [("S1", 40.0, 0.0, 200.0, 25.0), ("far", 900.0, 0.0, 200.0, 25.0)])
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(farm)])
    gcs, server, thread = start_gcs([sitl[0].pymavlink_url], tmp_path / "gcs")
    conn = connect(sitl[0].pymavlink_url)
    try:
        values: dict[str, list[float]] = {}
        texts: list[str] = []

        def read(until, timeout_s: float) -> None:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                m = conn.recv_match(type=["NAMED_VALUE_FLOAT", "STATUSTEXT"], blocking=True,
                                    timeout=1)
                if m is None:
                    continue
                if m.get_type() == "STATUSTEXT":
                    texts.append(m.text)
                else:
                    values.setdefault(m.name, []).append(m.value)
                if until():
                    return
            raise AssertionError(f"timed out; values {values}, texts {texts}")

        read(lambda: "SV_0" in values and "SV_1" in values, 20.0)  # round robin: both said
        assert values["SD_0"][-1] == 200.0 and values["SC_0"][-1] == 0.0
        takeoff(conn, 15.0)
        assert max(values.get("SC_0", [0.0])) == 0.0  # 40 m away: out of range
        lat, lon = (g := NedToGeodetic(THESIS_HOME)((40.0, 0.0, 0.0))).latitude_deg, \
            g.longitude_deg
        conn.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 192, 0, 0, -1, 1,
                                  0, math.nan, round(lat * 1e7), round(lon * 1e7), 15.0)
        read(lambda: min(values.get("SC_0", [0])[-1], values.get("SV_0", [0])[-1])
             >= 200.0 - 1e-3, 60.0)
        rising = values["SC_0"]
        assert any(0.0 < v < 200.0 for v in rising), rising  # seen rising, not only at the end
        assert rising == sorted(rising)
        assert values["SV_0"][-1] == pytest.approx(200.0, abs=1e-3)
        read(lambda: any("Sensor S1 collected: 200 kB" in t for t in texts), 10.0)
        assert max(values["SC_1"]) == 0.0

        def progress() -> dict | None:
            p = gcs.get("/farm/progress").json()
            return p if p["complete"] == 1 and len(p["sensors"]) == 2 else None

        p = wait_for(progress, 20.0, "the GCS sees the collection")
        s0, s1 = p["sensors"]
        assert s0["collected_kb"] == pytest.approx(200.0, abs=1e-3) and s0["remaining_kb"] < 1e-3
        assert s0["by_sysid_kb"]["1"] == pytest.approx(200.0, abs=1e-3)
        assert s1["collected_kb"] == 0.0 and s1["remaining_kb"] == 200.0
        assert p["fraction"] == pytest.approx(0.5, abs=1e-5) and p["data_kb"] == 400.0
        v = gcs.get("/vehicles/1").json()
        assert v["sensors"][0]["collected_kb"] == pytest.approx(200.0, abs=1e-3)
        frame = _ws_vehicle_frame(gcs)
        assert frame["sensors"][0]["index"] == 0 and frame["sensors"][0]["data_kb"] == 200.0
        assert command_long(conn, 176, 1, 9) == 0  # LAND
    finally:
        conn.close()
        server.should_exit = True
        thread.join(10)


def _ws_vehicle_frame(gcs: httpx.Client) -> dict:
    import asyncio

    import websockets

    from gcs.api.routes.ws import unbatch, ws_subprotocols

    async def one() -> dict:
        async with websockets.connect(gcs.ws_url, subprotocols=ws_subprotocols(gcs.token),
                                      origin=None) as ws:
            while True:
                for m in unbatch(await asyncio.wait_for(ws.recv(), 10)):
                    if m.get("type") == "vehicle" and m["vehicle"]["sensors"]:
                        return m["vehicle"]

    return asyncio.run(one())


def test_two_instances_share_a_sensor_through_the_companion(sitl_factory, tmp_path: Path):
    """-n 2, 20 m apart, both on the ground 10 m from one sensor: they collect it together,
    its 300 kB once in all; the reports of both reach a GCS through the companion's router,
    and the companion's API shows them."""
    farm = farm_file(tmp_path, [("mid", 0.0, 10.0, 300.0, 30.0)])
    sitl = sitl_factory(instances=2, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(farm), "--spacing", "20"])
    gcs = Gcs(heartbeat_hz=2.0)
    try:
        with Companion(autopilots=[v.pymavlink_url for v in sitl], gcs=[gcs.uri],
                       speedup=SPEEDUP) as c:
            def done(sysid: int):
                m = gcs.wait_message("NAMED_VALUE_FLOAT", lambda x: x.get_srcSystem() == sysid
                                     and x.name == "SC_0" and x.value >= 300.0 - 1e-3, 60.0)
                return m

            assert done(1) and done(2)  # each vehicle reports the shared total
            mark = len(gcs.messages)  # from here on the shares are final
            mine = {s: gcs.wait_message("NAMED_VALUE_FLOAT", lambda x, s=s: x.get_srcSystem()
                                        == s and x.name == "SV_0", 30.0, mark).value
                    for s in (1, 2)}
            assert sum(mine.values()) == pytest.approx(300.0, abs=1e-2)
            assert min(mine.values()) > 100.0  # both in range: each took a share

            def api() -> dict | None:
                p = c.http.get("/api/v1/farm/progress").json()
                return p if p["complete"] == 1 and len(p["sensors"][0]["by_sysid_kb"]) == 2 \
                    else None

            p = wait_for(api, 30.0, "the companion's farm progress")
            assert p["collected_kb"] == pytest.approx(300.0, abs=1e-2)
            row = p["sensors"][0]
            assert sum(row["by_sysid_kb"].values()) == pytest.approx(300.0, abs=1e-2)
            vs = c.http.get("/api/v1/vehicles").json()
            assert all(v["sensors"][0]["collected_kb"] == pytest.approx(300.0, abs=1e-2)
                       for v in vs)
    finally:
        gcs.close()


def test_mavproxy_shows_the_reports(sitl_factory, tmp_path: Path) -> None:
    """MAVProxy (PyPI) prints NAMED_VALUE_FLOAT out of the box (`watch`): a vehicle on the
    ground 10 m from a sensor collects its 300 kB, and MAVProxy shows the total."""
    from firmware_sitl.testing import MavProxy

    farm = farm_file(tmp_path, [("S1", 0.0, 10.0, 300.0, 30.0)])
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(farm)])
    mp = MavProxy(sitl[0].mavproxy_master, tmp_path)
    try:
        mp.expect(r"Received (\d+) parameters", 30.0)
        mp.send("watch NAMED_VALUE_FLOAT")
        mp.expect(r"name : SD_0, value : 300\.0", 30.0)
        mp.expect(r"name : SC_0, value : 300\.0", 60.0)
    finally:
        mp.close()


def test_mavsdk_sees_the_reports(sitl_factory, tmp_path: Path) -> None:
    """MAVSDK (PyPI, C++ core) has no named-value plugin, but its MavlinkDirect plugin
    subscribes to NAMED_VALUE_FLOAT by name and hands over the fields as JSON."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mavlink_direct import MavlinkDirect

    farm = farm_file(tmp_path, [("S1", 0.0, 10.0, 300.0, 30.0)])
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(farm)])
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    got: dict[str, float] = {}
    lock = threading.Lock()

    def on_message(msg, _user) -> None:  # MAVSDK's thread
        fields = json.loads(msg.fields_json)
        with lock:
            got[fields["name"]] = float(fields["value"])

    try:
        sdk.add_any_connection(sitl[0].mavsdk_url)
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the autopilot"
        direct = MavlinkDirect(system)
        handle = direct.subscribe_message("NAMED_VALUE_FLOAT", on_message)

        def total() -> bool:
            with lock:
                return got.get("SD_0") == 300.0 and got.get("SC_0", 0.0) >= 300.0 - 1e-3

        wait_for(total, 60.0, "MAVSDK sees SC_0 reach 300 kB")
        direct.unsubscribe_message(handle)
        direct.destroy()
    finally:
        sdk.destroy()


def test_signed_reports_reach_a_keyed_only_gcs(sitl_factory, tmp_path: Path) -> None:
    """With signing the reports are signed like every frame: a keyed-only GCS takes them."""
    from ecoswarm_common.keys import KeyStore

    store = KeyStore(tmp_path / "keys")
    store.generate(1)
    farm = farm_file(tmp_path, [("S1", 0.0, 10.0, 300.0, 30.0)])
    sitl = sitl_factory(instances=1, speedup=SPEEDUP, params={"FS_GCS_ENABLE": 0},
                        extra_args=["--farm", str(farm), "--signing-keys", str(store.root)])
    gcs, server, thread = start_gcs([sitl[0].pymavlink_url], tmp_path / "gcs",
                                    signing_keys=store.root, keyed_only=True)
    try:
        p = wait_for(lambda: (r := gcs.get("/farm/progress").json())["complete"] == 1 and r,
                     60.0, "the keyed-only GCS sees the sensor collected")
        assert p["sensors"][0]["collected_kb"] == pytest.approx(300.0, abs=1e-2)
        v = gcs.get("/vehicles/1").json()
        assert v["signing"]["enabled"] and not any(v["signing"]["rejected"].values())
    finally:
        server.should_exit = True
        thread.join(10)
