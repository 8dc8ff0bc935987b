"""`ecoswarm gcs` over HTTPS as a real process: --tls-self-signed serves the certificate whose
fingerprint it printed and put in /health, a client trusting that certificate file verifies it
by 127.0.0.1 and localhost, responses carry HSTS, nothing is served in clear on the port, and a
restart reuses the kept pair (the pinned fingerprint stays); a key that is not the
certificate's is refused at start with the cause and exit 2, no traceback."""

from __future__ import annotations

import hashlib
import re
import ssl
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from ecoswarm.reliability.stack import REPO, free_tcp_port, free_udp_port, stop_process
from gcs.tls import ensure_self_signed

pytestmark = pytest.mark.integration
FINGERPRINT = re.compile(r"TLS SHA-256 fingerprint: ((?:[0-9A-F]{2}:){31}[0-9A-F]{2})")


def gcs(state_dir: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "ecoswarm.cli", "gcs", "--state-dir", str(state_dir),
            "--tile-url", "", "--link", f"udpin:127.0.0.1:{free_udp_port()}", *args]


def start_https(state_dir: Path, port: int) -> tuple[subprocess.Popen, Path]:
    log = state_dir / f"gcs-{time.monotonic_ns()}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(gcs(state_dir, "--port", str(port), "--tls-self-signed"),
                                stdout=out, stderr=subprocess.STDOUT, cwd=REPO,
                                start_new_session=True)
    deadline = time.monotonic() + 60  # the planners' imports take ~25 s on 2 busy cores
    while proc.poll() is None and time.monotonic() < deadline:
        try:  # readiness only: the certificate is checked below
            httpx.get(f"https://127.0.0.1:{port}/api/v1/health", verify=False, timeout=1)
            return proc, log
        except httpx.HTTPError:
            time.sleep(0.1)
    stop_process(proc)
    raise AssertionError(log.read_text()[-3000:])


def served_fingerprint(port: int) -> str:
    der = ssl.PEM_cert_to_DER_cert(ssl.get_server_certificate(("127.0.0.1", port), timeout=10))
    return ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def test_self_signed_https_is_pinnable_and_kept_across_a_restart(tmp_path: Path) -> None:
    port = free_tcp_port()
    proc, log = start_https(tmp_path, port)
    try:
        text = log.read_text()
        printed = FINGERPRINT.search(text).group(1)
        assert "(made a new self-signed certificate)" in text
        assert f"on https://127.0.0.1:{port}/" in text
        assert served_fingerprint(port) == printed
        trust = ssl.create_default_context(cafile=tmp_path / "tls" / "cert.pem")
        for host in ("127.0.0.1", "localhost"):
            r = httpx.get(f"https://{host}:{port}/api/v1/health", verify=trust, timeout=20)
            assert r.json()["tls"]["fingerprint_sha256"] == printed
            assert r.headers["strict-transport-security"] == "max-age=31536000"
        with pytest.raises(httpx.HTTPError):  # no plain-HTTP answer on the TLS port
            httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=5)
    finally:
        stop_process(proc)
    proc, log = start_https(tmp_path, port)
    try:
        assert "(reused)" in log.read_text()
        assert FINGERPRINT.search(log.read_text()).group(1) == printed
        assert served_fingerprint(port) == printed
    finally:
        stop_process(proc)
    assert "Traceback" not in "".join(p.read_text() for p in tmp_path.glob("gcs-*.log"))


def test_a_key_that_is_not_the_certificates_is_refused_at_start(tmp_path: Path) -> None:
    mine = ensure_self_signed(tmp_path / "a", ["localhost"])
    other = ensure_self_signed(tmp_path / "b", ["localhost"])
    run = subprocess.run(gcs(tmp_path, "--port", str(free_tcp_port()), "--tls-cert",
                             str(mine.cert_path), "--tls-key", str(other.key_path)),
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert run.stderr.startswith("ecoswarm gcs: the key ") and "does not belong to the " \
        f"certificate {mine.cert_path}" in run.stderr
    assert "Traceback" not in run.stderr + run.stdout
