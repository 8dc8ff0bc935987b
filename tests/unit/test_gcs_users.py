"""User management in process (the real app and its SQLite file through Starlette's
TestClient): role changes, disable/enable, password reset and delete, each audit-logged and
each taking effect on the user's very next request; the last enabled admin cannot be demoted,
disabled or deleted (409 ``last_admin``), also when two admins demote each other at once; an
open WebSocket of a disabled user is closed without waiting for its periodic token check."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from test_gcs_security import API, PASSWORD, add_user, bearer, first_admin, login, make_client

from gcs.api.routes.ws import ws_subprotocols

pytestmark = pytest.mark.unit


@pytest.fixture
def client(tmp_path: Path, database_url: str):  # SQLite, then PostgreSQL (tests/conftest.py)
    with make_client(tmp_path, database_url) as c:
        yield c


def actions(c: TestClient, admin: str) -> list[tuple[str, str, str]]:
    audit = c.get(f"{API}/audit", headers=bearer(admin)).json()
    return [(e["action"], e["target"], e["outcome"]) for e in reversed(audit)
            if e["action"].startswith("user.") and e["action"] != "user.password"]


def me(c: TestClient, token: str) -> int:
    return c.get(f"{API}/auth/me", headers=bearer(token)).status_code


def test_role_disable_enable_reset_delete_each_audited_and_at_once(client: TestClient) -> None:
    admin = first_admin(client)
    bob = add_user(client, admin, "bob", "viewer")
    r = client.patch(f"{API}/users/bob", headers=bearer(admin), json={"role": "operator"})
    assert r.status_code == 200 and r.json()["role"] == "operator", r.text
    arm = (f"{API}/vehicles/1/commands", {"kind": "arm"})
    r = client.post(arm[0], headers=bearer(bob), json=arm[1])
    assert r.status_code == 409 and r.json()["cause"] == "vehicle_unavailable"  # past the role
    client.patch(f"{API}/users/bob", headers=bearer(admin), json={"role": "viewer"})
    assert client.post(arm[0], headers=bearer(bob), json=arm[1]).status_code == 403  # at once

    r = client.patch(f"{API}/users/bob", headers=bearer(admin), json={"disabled": True})
    assert r.status_code == 200 and r.json()["disabled"] is True
    assert me(client, bob) == 401  # the next request
    r = client.post(f"{API}/auth/login", json={"username": "bob", "password": "bob-pass-1"})
    assert r.status_code == 403 and r.json()["cause"] == "account_disabled", r.text
    r = client.post(f"{API}/auth/login", json={"username": "bob", "password": "wrong-pass"})
    assert r.status_code == 401  # a wrong password does not learn that bob is disabled
    client.patch(f"{API}/users/bob", headers=bearer(admin), json={"disabled": False})
    assert me(client, bob) == 401  # enabling does not revive the old tokens
    bob = login(client, "bob", "bob-pass-1")

    r = client.post(f"{API}/users/bob/password", headers=bearer(admin),
                    json={"new_password": "reset-by-admin-1"})
    assert r.status_code == 200 and r.json()["must_change_password"] is True
    assert me(client, bob) == 401
    r = client.post(f"{API}/auth/login", json={"username": "bob", "password": "bob-pass-1"})
    assert r.status_code == 401
    bob = login(client, "bob", "reset-by-admin-1")
    assert client.get(f"{API}/vehicles", headers=bearer(bob)).status_code == 403  # change first

    assert client.delete(f"{API}/users/bob", headers=bearer(admin)).status_code == 204
    assert me(client, bob) == 401
    r = client.post(f"{API}/auth/login", json={"username": "bob", "password": "reset-by-admin-1"})
    assert r.status_code == 401
    assert [u["username"] for u in client.get(f"{API}/users", headers=bearer(admin)).json()] \
        == ["admin"]
    for method, path, body in (("PATCH", "/users/nobody", {"role": "admin"}),
                               ("DELETE", "/users/nobody", None),
                               ("POST", "/users/nobody/password", {"new_password": "x" * 8})):
        r = client.request(method, f"{API}{path}", headers=bearer(admin), json=body)
        assert r.status_code == 404 and r.json()["field"] == "username", (path, r.text)
    r = client.patch(f"{API}/users/admin", headers=bearer(admin), json={})
    assert r.status_code == 422 and "nothing to change" in r.json()["message"]

    assert actions(client, admin) == [
        ("user.create", "bob", "ok"), ("user.role", "bob", "ok"), ("user.role", "bob", "ok"),
        ("user.disable", "bob", "ok"), ("user.enable", "bob", "ok"),
        ("user.password_reset", "bob", "ok"), ("user.delete", "bob", "ok")]
    audit = str(client.get(f"{API}/audit", headers=bearer(admin)).json())
    assert "reset-by-admin-1" not in audit and "bob-pass-1" not in audit


def test_the_last_enabled_admin_cannot_be_removed(client: TestClient) -> None:
    admin = first_admin(client)
    for method, body in (("PATCH", {"role": "operator"}), ("PATCH", {"disabled": True}),
                         ("DELETE", None), ("PATCH", {"role": "viewer", "disabled": True})):
        r = client.request(method, f"{API}/users/admin", headers=bearer(admin), json=body)
        assert r.status_code == 409, (method, body, r.text)
        assert r.json()["cause"] == "last_admin" and "last enabled admin" in r.json()["message"]
    assert me(client, admin) == 200  # nothing was revoked
    add_user(client, admin, "ada", "admin")
    client.patch(f"{API}/users/ada", headers=bearer(admin), json={"disabled": True})
    r = client.delete(f"{API}/users/admin", headers=bearer(admin))
    assert r.status_code == 409  # ada is an admin, but a disabled one
    client.patch(f"{API}/users/ada", headers=bearer(admin), json={"disabled": False})
    ada = login(client, "ada", "ada-pass-1")
    assert client.patch(f"{API}/users/admin", headers=bearer(ada),
                        json={"role": "operator"}).status_code == 200
    assert client.get(f"{API}/users", headers=bearer(admin)).status_code == 403  # at once
    r = client.patch(f"{API}/users/ada", headers=bearer(ada), json={"role": "viewer"})
    assert r.status_code == 409 and r.json()["field"] == "role"
    refused = [a for a in actions(client, ada) if a[2] == "conflict"]
    assert len(refused) == 7 and {a[1] for a in refused} == {"admin", "ada"}


def test_two_admins_demoting_each_other_at_once_leave_one(tmp_path: Path,
                                                          database_url: str) -> None:
    """Real threads on the real database (a SQLite file; PostgreSQL, where the admins' rows
    are locked FOR UPDATE), many rounds: never zero admins."""
    with make_client(tmp_path, database_url) as c:
        admin = first_admin(c)
        add_user(c, admin, "ada", "admin")
        tokens = {"admin": login(c, "admin", PASSWORD), "ada": login(c, "ada", "ada-pass-1")}

        def demote(barrier: threading.Barrier, codes: dict[str, int], actor: str,
                   target: str) -> None:
            barrier.wait()
            codes[actor] = c.patch(f"{API}/users/{target}", headers=bearer(tokens[actor]),
                                   json={"role": "operator"}).status_code

        for _ in range(10):
            barrier = threading.Barrier(2)
            codes: dict[str, int] = {}
            threads = [threading.Thread(target=demote, args=(barrier, codes, *p))
                       for p in (("admin", "ada"), ("ada", "admin"))]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            with c.app.state.sessions() as s:  # type: ignore[attr-defined]
                from gcs.db.models import User

                admins = [u.username for u in s.query(User).filter_by(role="admin")]
            assert len(admins) >= 1, codes
            assert sorted(codes.values()) in ([200, 403], [200, 409], [403, 409]), codes
            survivor = admins[0]
            other = "ada" if survivor == "admin" else "admin"
            r = c.patch(f"{API}/users/{other}", headers=bearer(tokens[survivor]),
                        json={"role": "admin"})
            assert r.status_code == 200, r.text


def test_open_websocket_of_a_disabled_user_closes_without_the_periodic_check(
        tmp_path: Path) -> None:
    with make_client(tmp_path, ws_token_check_s=3600.0) as c:
        admin = first_admin(c)
        viewer = add_user(c, admin, "vic", "viewer")
        for change in ({"disabled": True}, None):
            with c.websocket_connect(f"{API}/ws/telemetry",
                                     subprotocols=ws_subprotocols(viewer)) as ws:
                if change:
                    r = c.patch(f"{API}/users/vic", headers=bearer(admin), json=change)
                else:
                    r = c.post(f"{API}/users/vic/password", headers=bearer(admin),
                               json={"new_password": "new-pass-for-vic"})
                assert r.status_code == 200
                with pytest.raises(WebSocketDisconnect) as exc:
                    ws.receive_text()  # no vehicles: the next frame is the close
                assert exc.value.code == 4401
            if change:
                c.patch(f"{API}/users/vic", headers=bearer(admin), json={"disabled": False})
                viewer = login(c, "vic", "vic-pass-1")
