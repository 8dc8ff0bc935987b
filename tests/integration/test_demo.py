"""`ecoswarm demo`: the README's main job starts all three parts wired together and stops clean.

Uses the demo's fixed ports (SITL 5760/5770, companion 8100, MAVLink 14550) as a user gets them.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import httpx
import pytest

pytestmark = pytest.mark.integration


def _wait_for(check, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        try:
            last = check()
            if last:
                return last
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise AssertionError(f"not ready after {timeout_s} s (last: {last!r})")


def test_demo_runs_sitl_companion_and_gcs_and_stops_on_ctrl_c(tmp_path):
    demo = subprocess.Popen([sys.executable, "-m", "ecoswarm.cli", "demo", "--port", "8017"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"})
    try:
        gcs = _wait_for(lambda: (h := httpx.get("http://127.0.0.1:8017/api/v1/health").json())
                        ["vehicles"] == 2 and h, 60)
        assert gcs["status"] == "ok"
        comp = _wait_for(lambda: (h := httpx.get("http://127.0.0.1:8100/api/v1/health").json())
                         ["gcs_link"] == "connected" and h, 30)
        assert [v["connected"] for v in comp["vehicles"]] == [True, True]
        page = httpx.get("http://127.0.0.1:8017/")
        assert page.status_code == 200 and "ecoswarm" in page.text
    finally:
        demo.send_signal(signal.SIGINT)
        out, _ = demo.communicate(timeout=30)
    assert demo.returncode == 0, out
    assert "http://127.0.0.1:8017/" in out and "admin / admin" in out
    assert "Traceback" not in out and "ecoswarm demo stopped." in out
