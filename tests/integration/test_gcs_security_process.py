"""Web security against the real processes: `ecoswarm gcs` at DEBUG log level is logged into,
has passwords changed, users created, log-ins failed, WebSockets opened, its API called and a
MAVLink signing key generated; then its stdout/stderr and the audit rows of its SQLite file
hold none of the passwords, tokens or keys used. `ecoswarm companion` writes its API token
0600 and answers 401 on every route but health without it."""

from __future__ import annotations

import stat
from pathlib import Path

import httpx
import pytest

from ecoswarm.reliability.security_probes import (
    audit_rows,
    exercise,
    find_secrets,
    secret,
    start_companion,
    start_gcs,
    walk_companion,
)
from ecoswarm_common.keys import KeyStore

pytestmark = pytest.mark.integration


def test_no_secret_reaches_the_gcs_logs_or_the_audit_log(tmp_path: Path) -> None:
    keys = tmp_path / "keys"
    KeyStore(keys).generate(1)
    first = secret("first-")
    companion_token = secret("ct-")
    gcs = start_gcs(tmp_path / "gcs", first, signing_keys=str(keys),
                    companion_url="http://127.0.0.1:9", companion_token=companion_token,
                    cors_origins=["http://app.example"])
    try:
        used, calls = exercise(gcs, first, keys)
    finally:
        gcs.stop()
    used["companion token"] = companion_token
    log = gcs.log_text()
    audit = audit_rows(tmp_path / "gcs" / "gcs.sqlite3")
    # the log is the DEBUG one and holds the calls made (a grep of an empty log proves nothing)
    assert log.count('"GET /api/v1/') >= calls - 2, log[-3000:]
    assert "POST /api/v1/auth/login" in log and "POST /api/v1/auth/password" in log
    assert log.count("/api/v1/ws/telemetry") >= 2, log[-3000:]
    assert "DEBUG:" in log  # uvicorn at DEBUG prints each WebSocket handshake's headers
    assert "oscar" in audit and "signing.generate" in audit
    assert len(used) >= 12
    assert find_secrets(used, {"GCS stdout/stderr": log, "audit rows": audit}) == []


def test_companion_api_token_is_written_0600_and_required(tmp_path: Path) -> None:
    with start_companion(tmp_path / "companion") as comp:
        token_file = tmp_path / "companion" / "api_token"
        assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
        token = token_file.read_text().strip()
        walk = walk_companion(comp.url)
        assert walk.routes >= 10 and walk.accepted_without_token == []
        r = httpx.get(f"{comp.url}/api/v1/missions", headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 200 and r.json() == []
    assert find_secrets({"companion token": token}, {"companion log": comp.log_text()}) == []
