"""Keyed-only signing against real processes: a keyed SITL vehicle (sysid 1) and a spoofer
process (``python -m ecoswarm.reliability.spoofer``, sysid 9: unsigned frames and frames signed
with a key nobody holds) both send to one `ecoswarm gcs --keyed-only` UDP port. Every spoofed
frame is rejected and counted in GET /signing (exactly what the spoofer says it sent), sysid 9
never becomes a vehicle, and the keyed vehicle meanwhile takes off through the REST API, its
telemetry fresh and none of its own frames rejected."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ecoswarm.reliability.security_probes import Process, api, secret, token_of
from ecoswarm.reliability.stack import REPO, free_tcp_port, free_udp_port, wait_until
from ecoswarm_common.keys import KeyStore
from firmware_sitl.testing import start_sitl

pytestmark = pytest.mark.integration


def test_spoofer_on_a_new_sysid_is_rejected_and_the_keyed_vehicle_flies(
        tmp_path: Path) -> None:
    store = KeyStore(tmp_path / "keys")
    store.generate(1)
    udp = free_udp_port()
    sitl = start_sitl(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0},
                      extra_args=["--signing-keys", str(store.root),
                                  "--udp-out", f"127.0.0.1:{udp}"])
    first, port = secret("first-"), free_tcp_port()
    gcs = None
    try:
        gcs = Process("gcs", ["--port", str(port), "--state-dir", str(tmp_path / "gcs"),
                              "--tile-url", "", "--link", f"udpin:127.0.0.1:{udp}",
                              "--signing-keys", str(store.root), "--keyed-only"],
                      tmp_path / "gcs", f"http://127.0.0.1:{port}",
                      {"ECOSWARM_GCS_FIRST_ADMIN_PASSWORD": first,
                       "ECOSWARM_GCS_HEARTBEAT_HZ": "10"})
        token = token_of(gcs.url, "admin", first)
        api(gcs.url, token).post("/auth/password", json={
            "old_password": first, "new_password": "keyed-only-admin-1"}).raise_for_status()
        c = api(gcs.url, token_of(gcs.url, "admin", "keyed-only-admin-1"))
        wait_until(lambda: (v := c.get("/vehicles/1")).status_code == 200
                   and v.json()["gps_fix"] >= 3 and v.json()["signing"]["enabled"], 60,
                   "keyed vehicle 1 in the GCS")

        spoofer = subprocess.Popen(
            [sys.executable, "-m", "ecoswarm.reliability.spoofer", "--to", f"127.0.0.1:{udp}",
             "--sysid", "9", "--rounds", "100", "--rate-hz", "10"],
            stdout=subprocess.PIPE, text=True, cwd=REPO)
        try:  # while it spoofs: the keyed vehicle is commanded through the GCS
            def took_off() -> bool:
                r = c.post("/vehicles/1/commands", json={"kind": "takeoff", "alt_m": 5})
                return r.status_code == 200 and r.json()["result"] in ("ACCEPTED",
                                                                       "IN_PROGRESS")

            wait_until(took_off, 60, "take-off of vehicle 1 accepted", poll_s=1.0)
            wait_until(lambda: (c.get("/vehicles/1").json()["relative_alt_m"] or 0) > 4.0, 60,
                       "vehicle 1 at 4 m")
            out, _ = spoofer.communicate(timeout=120)
        finally:
            if spoofer.poll() is None:
                spoofer.kill()
        sent = json.loads(out)
        assert spoofer.returncode == 0 and sent == {"unsigned": 200, "unknown_key": 200}

        want = [{"sysid": 9, "rejected": sent, "total": 400}]
        wait_until(lambda: c.get("/signing").json()["unknown"] == want, 30,
                   f"GCS counted {want}")
        view = c.get("/signing").json()
        assert view["keyed_only"] is True
        assert [(v["sysid"], sum(v["rejected"].values())) for v in view["vehicles"]] == [(1, 0)]
        assert [v["sysid"] for v in c.get("/vehicles").json()] == [1]
        assert c.get("/vehicles/9").status_code == 404
        v1 = c.get("/vehicles/1").json()
        assert v1["connected"] and v1["armed"] and v1["mode"] == "GUIDED", v1
    finally:
        if gcs is not None:
            gcs.stop()
        sitl.stop()
