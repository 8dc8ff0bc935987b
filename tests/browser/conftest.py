"""Browser-test fixtures: a SITL vehicle, the GCS as a real `ecoswarm gcs` process, and
Debian's Chromium driven by Playwright (never a downloaded browser).

The page's Content-Security-Policy forbids eval: give ``page.wait_for_function`` an arrow
function, ``"() => …"``, never a bare expression (Playwright re-evaluates a bare expression with
eval on every poll, which the CSP blocks; a function is evaluated once and then called)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "artifacts"
CHROMIUM = os.environ.get("ECOSWARM_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def browser():
    playwright_sync = pytest.importorskip("playwright.sync_api")
    # CI installs both (tools/setup_browser.sh): there a missing one is a failure, not a skip
    missing = pytest.fail if os.environ.get("CI") else pytest.skip
    if not Path(CHROMIUM).exists():
        missing(f"{CHROMIUM} missing: run tools/setup_browser.sh")
    if not (REPO / "web" / "node_modules" / "leaflet").is_dir():
        missing("web/node_modules missing: run tools/setup_browser.sh (npm ci)")
    with playwright_sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


def stop_process(proc: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL after 5 s."""
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()


def start_gcs(links: list[str], state_dir: Path,
              env: dict[str, str] | None = None) -> tuple[subprocess.Popen, str]:
    """`ecoswarm gcs` on a free port; ``links`` are link URIs or extra ``--option``s (with
    ``--tls-self-signed`` or ``--tls-cert=…`` the URL is https); ``env`` adds variables.

    Heartbeats at 10 Hz: the vehicles and the companion run 5x faster than the wall clock and
    their GCS-loss timers (5 s) run on simulated time."""
    port = free_port()
    cmd = [sys.executable, "-m", "ecoswarm.cli", "gcs", "--port", str(port), "--state-dir",
           str(state_dir)]
    for link in links:
        cmd += [link] if link.startswith("--") else ["--link", link]
    log = open(state_dir / "gcs.log", "wb")  # noqa: SIM115 - the child owns it
    env = {**os.environ, "ECOSWARM_GCS_HEARTBEAT_HZ": "10", **(env or {})}
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO, env=env,
                            start_new_session=True)
    log.close()
    tls = any(a == "--tls-self-signed" or a.startswith("--tls-cert") for a in links)
    url = f"{'https' if tls else 'http'}://127.0.0.1:{port}"
    deadline = time.monotonic() + 60  # the planners' imports take ~25 s on 2 busy cores
    while time.monotonic() < deadline:
        try:  # readiness only: a TLS test checks the served certificate itself
            if httpx.get(f"{url}/api/v1/health", timeout=0.5,
                         verify=not tls).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError((state_dir / "gcs.log").read_text()[-3000:])


@pytest.fixture
def gcs_factory(tmp_path: Path) -> Iterator:
    """Start `ecoswarm gcs` processes on given links; returns the base URL; stopped after."""
    procs: list[subprocess.Popen] = []

    def factory(links: list[str]) -> str:
        proc, url = start_gcs(links, tmp_path)
        procs.append(proc)
        return url

    yield factory
    for proc in procs:
        stop_process(proc)


@pytest.fixture
def gcs_with_sitl(sitl_factory, tmp_path: Path) -> Iterator[dict]:
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0})
    proc, url = start_gcs([sitl[0].pymavlink_url], tmp_path)
    try:
        yield {"url": url, "sitl": sitl, "state_dir": tmp_path}
    finally:
        stop_process(proc)


@pytest.fixture
def gcs_with_companion(sitl_factory, gcs_factory, tmp_path: Path) -> Iterator[dict]:
    """SITL → `ecoswarm companion` (routes MAVLink to the GCS over UDP) → `ecoswarm gcs`."""
    sitl = sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0})
    udp = free_port_udp()
    api = free_port()
    log = open(tmp_path / "companion.log", "wb")  # noqa: SIM115 - the child owns it
    comp = subprocess.Popen(
        [sys.executable, "-m", "ecoswarm.cli", "companion", "--autopilot", sitl[0].pymavlink_url,
         "--gcs", f"udp:127.0.0.1:{udp}", "--api", f"127.0.0.1:{api}", "--state-dir",
         str(tmp_path / "companion"), "--speedup", "5"],
        stdout=log, stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True)
    log.close()
    companion = f"http://127.0.0.1:{api}"
    deadline = time.monotonic() + 30
    while True:
        try:
            if httpx.get(companion + "/api/v1/health", timeout=0.5).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if comp.poll() is not None or time.monotonic() > deadline:
            comp.kill()
            pytest.fail("companion did not start:\n"
                        + (tmp_path / "companion.log").read_text()[-3000:])
        time.sleep(0.1)
    token_file = tmp_path / "companion" / "api_token"  # written by the companion at start
    url = gcs_factory([f"udpin:127.0.0.1:{udp}", f"--companion={companion}",
                       f"--companion-token-file={token_file}"])
    try:
        yield {"url": url, "sitl": sitl, "state_dir": tmp_path}
    finally:
        stop_process(comp)


def free_port_udp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS

