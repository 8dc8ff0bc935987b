"""Web security against the real processes: `ecoswarm gcs` at DEBUG log level is logged into,
has passwords changed, users created, log-ins failed, WebSockets opened, its API called and a
MAVLink signing key generated; then its stdout/stderr and the audit rows of its SQLite file
hold none of the passwords, tokens or keys used. Its OpenAPI operations are walked: 401 without
a live token (also a disabled and a deleted user's), 403 to a viewer on state changes and to a
viewer and an operator on the admin routes (users, signing keys); a disabled, deleted or reset
user's token is refused on their next request and their open WebSocket closed (4401) by the
change itself, not by the periodic re-check. `ecoswarm companion` writes its API token 0600
and answers 401 on every route but health without it."""

from __future__ import annotations

import stat
from pathlib import Path

import httpx
import pytest

from ecoswarm.reliability.security_probes import (
    api,
    audit_rows,
    exercise,
    find_secrets,
    revocation,
    secret,
    start_companion,
    start_gcs,
    token_of,
    walk_companion,
    walk_gcs,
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


def test_route_walk_roles_and_user_revocation_on_the_real_process(tmp_path: Path) -> None:
    first = secret("first-")
    # the periodic WebSocket re-check is an hour: only the admin's change can close the socket
    with start_gcs(tmp_path / "gcs", first, ws_token_check_s="3600") as gcs:
        url = gcs.url
        admin = token_of(url, "admin", first)
        password = secret("pw-")
        api(url, admin).post("/auth/password", json={"old_password": first,
                                                     "new_password": password})
        admin = token_of(url, "admin", password)
        tokens = {}
        for name, role in (("vera", "viewer"), ("otto", "operator"), ("dora", "operator"),
                           ("dave", "operator"), ("rita", "viewer"), ("xena", "operator")):
            api(url, admin).post("/users", json={"username": name, "role": role,
                                                 "password": f"{name}-pass-123"}
                                 ).raise_for_status()
            tokens[name] = token_of(url, name, f"{name}-pass-123")
        revoked = token_of(url, "admin", password)
        api(url, revoked).post("/auth/logout").raise_for_status()
        api(url, admin).patch("/users/xena", json={"disabled": True}).raise_for_status()
        api(url, admin).delete("/users/dave").raise_for_status()
        w = walk_gcs(url, tokens["vera"], revoked, tokens["otto"], disabled=tokens["xena"],
                     deleted=tokens["dave"])
        assert w.routes >= 25 and w.accepted_without_token == [], w.accepted_without_token
        assert w.viewer_checked >= 10 and w.viewer_allowed == [], w.viewer_allowed
        assert w.admin_checked >= 6 and w.admin_allowed == (), w.admin_allowed
        results = [revocation(url, admin, "dora", "dora-pass-123", "disable"),
                   revocation(url, admin, "rita", "rita-pass-123", "password reset"),
                   revocation(url, admin, "otto", "otto-pass-123", "delete")]
        for r in results:
            assert (r.status_before, r.status_after, r.ws) == (200, 401, "close 4401"), r
        audit = [(e["action"], e["target"]) for e in
                 api(url, admin).get("/audit", params={"limit": 1000}).json()]
        for entry in (("user.disable", "dora"), ("user.password_reset", "rita"),
                      ("user.delete", "otto"), ("user.disable", "xena")):
            assert entry in audit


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
