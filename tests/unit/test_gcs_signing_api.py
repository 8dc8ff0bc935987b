"""GCS signing routes in process: admin-only key generation/rotation into the store (never the
key itself in a response or the audit log), the signing view, signing off = 409."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from ecoswarm_common.keys import KeyStore
from gcs.app import create_app
from gcs.core.config import Settings

pytestmark = pytest.mark.unit
PASSWORD = "signing-admin-1"


def _client(tmp_path: Path, keys: Path | None, database_url: str = "") -> TestClient:
    return TestClient(create_app(Settings(state_dir=tmp_path, links=[], tile_url="",
                                          signing_keys=keys, database_url=database_url)))


def _admin(c: TestClient) -> dict:
    r = c.post("/api/v1/auth/login", json={"username": "admin", "password": "admin"})
    h = {"Authorization": f"Bearer {r.json()['access_token']}"}
    assert c.post("/api/v1/auth/password", headers=h, json={
        "old_password": "admin", "new_password": PASSWORD}).status_code == 200
    return h


def test_admin_generates_and_rotates_keys_by_fingerprint(tmp_path: Path,
                                                        database_url: str) -> None:
    store = KeyStore(tmp_path / "keys")
    store.generate(1)
    with _client(tmp_path, store.root, database_url) as c:
        admin = _admin(c)
        view = c.get("/api/v1/signing", headers=admin).json()
        assert view["enabled"] and view["vehicles"][0]["sysid"] == 1
        assert view["vehicles"][0]["active_fingerprint"] == store.fingerprint(1)

        r = c.post("/api/v1/signing/keys/2", headers=admin)
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["fingerprint"] == store.fingerprint(2) and out["restart_required"]
        assert c.post("/api/v1/signing/keys/2", headers=admin).status_code == 409
        old = store.fingerprint(1)
        r = c.post("/api/v1/signing/keys/1", headers=admin, json={"action": "rotate"})
        assert r.status_code == 200 and r.json()["fingerprint"] != old
        assert r.json()["active_fingerprint"] == old  # in use until restart
        assert c.post("/api/v1/signing/keys/255", headers=admin).status_code == 422

        r = c.post("/api/v1/users", headers=admin, json={
            "username": "op", "password": "operator-pass", "role": "operator"})
        assert r.status_code == 201
        op = c.post("/api/v1/auth/login", json={"username": "op", "password": "operator-pass"})
        h = {"Authorization": f"Bearer {op.json()['access_token']}"}
        assert c.post("/api/v1/signing/keys/3", headers=h).status_code == 403
        assert c.post("/api/v1/signing/keys/3").status_code == 401
        assert store.load(3) is None

        audit = c.get("/api/v1/audit", headers=admin).json()
        actions = [a["action"] for a in audit if a["action"].startswith("signing.")]
        assert actions == ["signing.rotate", "signing.generate", "signing.generate"]
        text = str(audit) + str(view) + str(out)
        for key in store.load_all().values():
            assert key.hex() not in text


def test_signing_off_is_a_conflict(tmp_path: Path) -> None:
    with _client(tmp_path, None) as c:
        admin = _admin(c)
        assert c.get("/api/v1/signing", headers=admin).json() == {
            "enabled": False, "keyed_only": False, "vehicles": [], "unknown": []}
        r = c.post("/api/v1/signing/keys/1", headers=admin)
        assert r.status_code == 409 and "--signing-keys" in r.json()["message"]
