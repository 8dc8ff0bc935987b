"""Web security in process (Starlette's TestClient is the ASGI app itself): every route walked
from ``app.routes`` answers 401 without, with an expired, a revoked, a disabled user's and a
deleted user's token, 403 to a viewer when it changes state and 403 to a viewer and an
operator under the admin prefixes (users, signing keys); expiry, log-out and password change
revoke; the log-in limiter; CORS and the page's security headers; the WebSocket's token and
Origin rules; the companion API's bearer token and the GCS side that sends it."""

from __future__ import annotations

import asyncio
import hashlib
import re
import stat
import time
from pathlib import Path

import httpx
import pytest
from fastapi.routing import APIRoute, iter_route_contexts
from fastapi.testclient import TestClient
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.websockets import WebSocketDisconnect

from gcs.api.deps import ADMIN_PREFIXES, PUBLIC_MOUNTS, PUBLIC_ROUTES, VIEWER_POSTS
from gcs.api.routes.ws import ws_subprotocols
from gcs.app import create_app
from gcs.auth import authenticate, issue_token
from gcs.core.config import Settings
from gcs.db.models import User
from gcs.login_limit import LimitConfig, LoginLimiter, LoginLocked

pytestmark = pytest.mark.unit
PASSWORD = "admin-pass-123"
API = "/api/v1"
PUBLIC = PUBLIC_ROUTES
MUTATING = {"POST", "PUT", "PATCH", "DELETE"}


def bearer(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def make_client(tmp_path: Path, database_url: str = "", **settings: object) -> TestClient:
    """The GCS in process on ``database_url`` ("" = SQLite in tmp_path; the ``database_url``
    fixture gives SQLite and PostgreSQL in turn)."""
    return TestClient(create_app(Settings(state_dir=tmp_path, links=[], tile_url="",
                                          database_url=database_url,
                                          **settings)))  # type: ignore[arg-type]


def login(c: TestClient, user: str, password: str) -> str:
    r = c.post(f"{API}/auth/login", json={"username": user, "password": password})
    assert r.status_code == 200, r.text
    return r.json()["access_token"]


def first_admin(c: TestClient) -> str:
    token = login(c, "admin", "admin")
    r = c.post(f"{API}/auth/password", headers=bearer(token),
               json={"old_password": "admin", "new_password": PASSWORD})
    assert r.status_code == 200, r.text
    return token


def add_user(c: TestClient, admin: str, name: str, role: str) -> str:
    r = c.post(f"{API}/users", headers=bearer(admin),
               json={"username": name, "password": f"{name}-pass-1", "role": role})
    assert r.status_code == 201, r.text
    return login(c, name, f"{name}-pass-1")


@pytest.fixture
def client(tmp_path: Path, database_url: str):
    with make_client(tmp_path, database_url) as c:
        yield c


def concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


def walk(app) -> tuple[list[tuple[str, str]], list[str]]:  # noqa: ANN001
    """(method, path) of every HTTP route and the WebSocket paths, through included routers;
    fails on a route kind it does not know."""
    http, ws = [], []
    for ctx in iter_route_contexts(app.routes):
        r = ctx.original_route
        if isinstance(r, WebSocketRoute):
            ws.append(ctx.path)
        elif isinstance(r, APIRoute | Route):
            http += [(m, ctx.path) for m in sorted(ctx.methods - {"HEAD"})]
        elif isinstance(r, Mount):
            assert ctx.path in PUBLIC_MOUNTS, f"unexpected mount {ctx.path}"
        else:
            raise AssertionError(f"route {r!r} of an unknown kind: classify it here")
    return http, ws


def http_routes(app) -> list[tuple[str, str]]:  # noqa: ANN001
    return walk(app)[0]


def ws_routes(app) -> list[str]:  # noqa: ANN001
    return walk(app)[1]


def ws_close_code(c: TestClient, path: str, **kw: object) -> int:
    try:
        with c.websocket_connect(path, **kw) as ws:  # type: ignore[arg-type]
            ws.receive_text()
    except WebSocketDisconnect as exc:
        return exc.code
    return 0


def test_every_route_needs_a_live_token_and_viewers_cannot_change_state(
        client: TestClient) -> None:
    admin = first_admin(client)
    viewer = add_user(client, admin, "vera", "viewer")
    operator = add_user(client, admin, "otto", "operator")
    revoked = login(client, "admin", PASSWORD)
    assert client.post(f"{API}/auth/logout", headers=bearer(revoked)).status_code == 204
    disabled = add_user(client, admin, "dora", "admin")
    deleted = add_user(client, admin, "dave", "operator")
    assert client.patch(f"{API}/users/dora", headers=bearer(admin),
                        json={"disabled": True}).status_code == 200
    assert client.delete(f"{API}/users/dave", headers=bearer(admin)).status_code == 204
    sessions = client.app.state.sessions  # type: ignore[attr-defined]
    with sessions() as s:
        user = s.query(User).filter_by(username="admin").one()
        expired = issue_token(s, user, ttl_s=-1.0)  # a real row, already past its expiry
    routes = http_routes(client.app)
    guarded = [(m, p) for m, p in routes if (m, p) not in PUBLIC]
    assert len(guarded) >= 25, routes  # the walk really walks the API
    assert {(m, p) for m, p in routes} >= PUBLIC - {("GET", "/")}
    admin_only = [(m, p) for m, p in guarded if p.startswith(ADMIN_PREFIXES)]
    assert {("PATCH", f"{API}/users/{{username}}"), ("DELETE", f"{API}/users/{{username}}"),
            ("POST", f"{API}/users/{{username}}/password"), ("GET", f"{API}/users"),
            ("POST", f"{API}/users")} <= set(admin_only), admin_only
    for method, path in guarded:
        url = concrete(path)
        for label, headers in (("no token", {}), ("garbage", bearer("x" * 43)),
                               ("expired", bearer(expired)), ("revoked", bearer(revoked)),
                               ("disabled user", bearer(disabled)),
                               ("deleted user", bearer(deleted)),
                               ("basic auth", {"Authorization": "Basic YWRtaW46YWRtaW4="})):
            r = client.request(method, url, headers=headers)
            assert r.status_code == 401, (method, path, label, r.status_code, r.text)
            assert r.json()["cause"] == "unauthorized"
        if method in MUTATING and path not in VIEWER_POSTS:
            r = client.request(method, url, headers=bearer(viewer))
            assert r.status_code == 403, (method, path, "viewer", r.status_code, r.text)
        if (method, path) in admin_only:
            for label, token in (("viewer", viewer), ("operator", operator)):
                r = client.request(method, url, headers=bearer(token))
                assert r.status_code == 403, (method, path, label, r.status_code, r.text)
        # and a live admin token is not refused by the auth layer (fresh: log-out revokes)
        with sessions() as s:
            live = bearer(issue_token(s, user, ttl_s=600.0))
        assert client.request(method, url, headers=live).status_code not in (401, 403), path
    for method, path in PUBLIC:
        if (method, path) in routes:
            assert client.request(method, path).status_code != 401, path
    assert ws_routes(client.app) == [f"{API}/ws/telemetry"]
    for path in ws_routes(client.app):
        assert ws_close_code(client, path) == 4401
        for bad in ("x" * 43, expired, revoked, disabled, deleted):
            assert ws_close_code(client, path, subprotocols=ws_subprotocols(bad)) == 4401
            assert ws_close_code(client, path, headers=bearer(bad)) == 4401
        assert ws_close_code(client, f"{path}?token={admin}") == 4401  # not in the URL


def test_websocket_takes_the_token_from_the_subprotocol_or_the_header(
        client: TestClient) -> None:
    fresh = login(client, "admin", "admin")
    path = f"{API}/ws/telemetry"
    assert ws_close_code(client, path, subprotocols=ws_subprotocols(fresh)) == 4403
    admin = login(client, "admin", "admin")
    client.post(f"{API}/auth/password", headers=bearer(admin),
                json={"old_password": "admin", "new_password": PASSWORD})
    with client.websocket_connect(path, subprotocols=ws_subprotocols(admin)) as ws:
        assert ws.accepted_subprotocol == "ecoswarm.telemetry"  # never the token
    with client.websocket_connect(path, headers=bearer(admin)) as ws:
        assert ws.accepted_subprotocol is None


def test_open_websocket_is_closed_when_its_token_is_revoked(tmp_path: Path,
                                                            database_url: str) -> None:
    with make_client(tmp_path, database_url, ws_token_check_s=0.2) as c:
        admin = first_admin(c)
        with c.websocket_connect(f"{API}/ws/telemetry",
                                 subprotocols=ws_subprotocols(admin)) as ws:
            assert c.post(f"{API}/auth/logout", headers=bearer(admin)).status_code == 204
            with pytest.raises(WebSocketDisconnect) as exc:
                ws.receive_text()  # no vehicles: the next frame is the close
            assert exc.value.code == 4401


def test_token_expires_after_its_ttl(tmp_path: Path, database_url: str) -> None:
    ttl_s = 3.0
    with make_client(tmp_path, database_url, token_ttl_s=ttl_s) as c:
        issued = time.monotonic()
        token = login(c, "admin", "admin")
        assert c.get(f"{API}/auth/me", headers=bearer(token)).status_code == 200
        deadline = issued + 60.0
        while c.get(f"{API}/auth/me", headers=bearer(token)).status_code == 200:
            assert time.monotonic() < deadline, "the token never expired"
            time.sleep(0.2)
        assert time.monotonic() - issued >= ttl_s  # not refused before its time
        assert c.get(f"{API}/auth/me", headers=bearer(token)).json()["cause"] == "unauthorized"
        assert c.get(f"{API}/auth/me", headers=bearer(login(c, "admin", "admin"))
                     ).status_code == 200


def test_logout_revokes_and_password_change_revokes_the_other_tokens(
        client: TestClient) -> None:
    first_admin(client)
    a, b, c = (login(client, "admin", PASSWORD) for _ in range(3))
    assert client.post(f"{API}/auth/logout", headers=bearer(c)).status_code == 204
    assert client.get(f"{API}/auth/me", headers=bearer(c)).status_code == 401
    assert client.get(f"{API}/auth/me", headers=bearer(b)).status_code == 200
    r = client.post(f"{API}/auth/password", headers=bearer(a),
                    json={"old_password": PASSWORD, "new_password": "another-pass-9"})
    assert r.status_code == 200
    assert client.get(f"{API}/auth/me", headers=bearer(a)).status_code == 200  # this one stays
    assert client.get(f"{API}/auth/me", headers=bearer(b)).status_code == 401
    assert ws_close_code(client, f"{API}/ws/telemetry", subprotocols=ws_subprotocols(b)) == 4401


def test_login_locks_a_user_name_after_5_failures_not_other_users(tmp_path: Path,
                                                                 database_url: str) -> None:
    with make_client(tmp_path, database_url) as c:
        admin = first_admin(c)
        add_user(c, admin, "bob", "operator")
        add_user(c, admin, "alice", "operator")
        for _ in range(5):
            r = c.post(f"{API}/auth/login", json={"username": "alice", "password": "wrong"})
            assert r.status_code == 401
        r = c.post(f"{API}/auth/login", json={"username": "alice", "password": "alice-pass-1"})
        assert r.status_code == 429, r.text  # locked even with the right password
        assert r.json()["cause"] == "too_many_attempts"
        assert 1 <= int(r.headers["Retry-After"]) <= 60
        assert login(c, "bob", "bob-pass-1")  # same address, other user: unaffected
        audit = c.get(f"{API}/audit", headers=bearer(admin)).json()
        locks = [e for e in audit if e["action"] == "auth.lockout"]
        assert [(e["username"], e["target"], e["outcome"]) for e in locks] == [
            ("alice", "user name", "locked")]
        assert all("wrong" not in str(e) for e in audit)  # the password tried is nowhere


def test_login_locks_an_address_and_unlocks_after_the_window(tmp_path: Path,
                                                            database_url: str) -> None:
    window_s = 2.0
    with make_client(tmp_path, database_url, login_window_s=window_s,
                     login_max_failures_per_address=4) as c:
        first_admin(c)
        for i in range(4):  # a password typed as the user name is not audited
            c.post(f"{API}/auth/login", json={"username": f"Secret{i}!", "password": "x"})
        r = c.post(f"{API}/auth/login", json={"username": "admin", "password": PASSWORD})
        assert r.status_code == 429 and int(r.headers["Retry-After"]) <= window_s
        locked_at = time.monotonic()
        deadline = locked_at + 60.0
        while (r := c.post(f"{API}/auth/login",
                           json={"username": "admin", "password": PASSWORD})).status_code == 429:
            assert time.monotonic() < deadline, "the address never unlocked"
            time.sleep(0.2)
        assert r.status_code == 200
        audit = c.get(f"{API}/audit", headers=bearer(r.json()["access_token"])).json()
        locks = [e for e in audit if e["action"] == "auth.lockout"]
        assert [(e["username"], e["target"]) for e in locks] == [
            ("(unknown user)", "address testclient")]
        assert "Secret" not in str(audit)


def test_limiter_window_and_memory_bound() -> None:
    now = [0.0]
    lim = LoginLimiter(LimitConfig(3, 100, window_s=60.0, max_keys=50), clock=lambda: now[0])
    for t in (0.0, 10.0):
        now[0] = t
        assert lim.fail("u", "a") == []
    now[0] = 20.0
    assert lim.fail("u", "a") == ["user:u"]
    with pytest.raises(LoginLocked) as exc:
        lim.check("u", "a")
    assert exc.value.retry_after_s == pytest.approx(40.0)  # the oldest failure leaves at 60
    lim.check("v", "a")  # another name from the same address
    now[0] = 60.5
    lim.check("u", "a")  # one failure left the window
    lim.succeed("u")
    for i in range(10_000):
        lim.fail(f"name{i}", f"10.0.{i // 256}.{i % 256}")
    assert len(lim) <= 50


def test_unknown_user_costs_one_scrypt_like_a_known_one(client: TestClient,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    sessions = client.app.state.sessions  # type: ignore[attr-defined]
    calls: list[int] = []
    real = hashlib.scrypt

    def counting(*a, **kw):  # noqa: ANN002, ANN003, ANN202
        calls.append(1)
        return real(*a, **kw)

    with sessions() as s:
        authenticate(s, "nobody", "x")  # the dummy hash is made once, on first use
        monkeypatch.setattr(hashlib, "scrypt", counting)
        for name in ("admin", "nobody"):
            calls.clear()
            assert authenticate(s, name, "wrong") is None
            assert len(calls) == 1, name


def test_cors_allows_only_the_configured_origin(tmp_path: Path) -> None:
    app_origin, evil = "http://gcs.example:8080", "http://evil.example"
    preflight = {"Access-Control-Request-Method": "POST",
                 "Access-Control-Request-Headers": "authorization,content-type"}
    with make_client(tmp_path, cors_origins=[app_origin]) as c:
        for origin, allowed in ((evil, False), (app_origin, True)):
            r = c.options(f"{API}/missions", headers={"Origin": origin, **preflight})
            assert (r.headers.get("access-control-allow-origin") == origin) is allowed
            assert ("access-control-allow-origin" in r.headers) is allowed
            r = c.post(f"{API}/auth/login", headers={"Origin": origin},
                       json={"username": "admin", "password": "admin"})
            assert r.status_code == 200
            assert ("access-control-allow-origin" in r.headers) is allowed
        assert "access-control-allow-credentials" not in r.headers  # bearer, no cookies
        token = r.json()["access_token"]
        assert ws_close_code(c, f"{API}/ws/telemetry", headers={"Origin": evil},
                             subprotocols=ws_subprotocols(token)) == 1008  # 403 handshake
        assert ws_close_code(c, f"{API}/ws/telemetry", headers={"Origin": app_origin},
                             subprotocols=ws_subprotocols(token)) == 4403  # got past Origin
    with make_client(tmp_path / "default") as c:  # default: same origin only
        r = c.options(f"{API}/missions", headers={"Origin": app_origin, **preflight})
        assert "access-control-allow-origin" not in r.headers
        token = login(c, "admin", "admin")
        same = ws_close_code(c, f"{API}/ws/telemetry", headers={"Origin": "http://testserver"},
                             subprotocols=ws_subprotocols(token))
        assert same == 4403  # its own origin passes (then: change the first-run password)
        assert ws_close_code(c, f"{API}/ws/telemetry", headers={"Origin": app_origin},
                             subprotocols=ws_subprotocols(token)) == 1008


def test_security_headers_on_the_page_and_the_api(tmp_path: Path) -> None:
    tiles = "https://{s}.tile.example.org/{z}/{x}/{y}.png"
    app = create_app(Settings(state_dir=tmp_path, links=[], tile_url=tiles))
    with TestClient(app) as c:
        for path in ("/", f"{API}/health", f"{API}/vehicles", "/static/js/main.js"):
            r = c.get(path)
            assert r.headers["x-content-type-options"] == "nosniff", path
            assert r.headers["x-frame-options"] == "DENY"
            assert r.headers["referrer-policy"] == "no-referrer"
            csp = dict(d.strip().split(" ", 1) for d in r.headers["content-security-policy"]
                       .split(";"))
            assert csp["script-src"] == "'self'" and csp["frame-ancestors"] == "'none'"
            assert "https://*.tile.example.org" in csp["img-src"].split()
            assert csp["connect-src"] == "'self'" and csp["object-src"] == "'none'"


# -- the companion's API token -------------------------------------------------------------

def companion_app(tmp_path: Path, **settings: object):  # noqa: ANN201
    from companion.api import create_app as companion_create_app
    from companion.service import CompanionService
    from companion.settings import CompanionSettings

    cs = CompanionSettings(autopilots=[], state_dir=tmp_path, **settings)  # type: ignore[arg-type]
    return companion_create_app(CompanionService(cs))


def test_companion_api_needs_its_token_on_every_route_but_health(tmp_path: Path) -> None:
    app = companion_app(tmp_path)
    token_file = tmp_path / "api_token"
    assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
    token = token_file.read_text().strip()
    assert token == app.state.api_token and len(token) >= 40
    assert companion_app(tmp_path).state.api_token == token  # reused after a restart
    from companion.api.auth import PUBLIC_ROUTES as public

    routes = http_routes(app)
    guarded = [(m, p) for m, p in routes if (m, p) not in public]
    assert len(guarded) >= 10, routes
    with TestClient(app) as c:
        for method, path in guarded:
            for headers in ({}, bearer("wrong"), bearer(token + "x")):
                r = c.request(method, concrete(path), headers=headers)
                assert r.status_code == 401, (method, path, r.status_code)
                assert r.headers["www-authenticate"] == "Bearer"
            assert c.request(method, concrete(path), headers=bearer(token)).status_code != 401
        assert c.get("/api/v1/health").status_code == 200


def test_companion_token_from_env_or_file_and_bad_files_named(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from companion.api.auth import ApiTokenError

    monkeypatch.setenv("ECOSWARM_COMPANION_API_TOKEN", "from-the-env")
    assert companion_app(tmp_path / "a").state.api_token == "from-the-env"
    assert not (tmp_path / "a" / "api_token").exists()
    monkeypatch.delenv("ECOSWARM_COMPANION_API_TOKEN")
    f = tmp_path / "given"
    f.write_text("from-a-file\n")
    assert companion_app(tmp_path / "b", api_token_file=f).state.api_token == "from-a-file"
    for bad, why in ((tmp_path / "missing", "No such file"), (tmp_path / "empty", "is empty")):
        if why == "is empty":
            bad.write_text("\n")
        with pytest.raises(ApiTokenError, match=why) as exc:
            companion_app(tmp_path / "c", api_token_file=bad)
        assert str(bad) in str(exc.value)


def test_gcs_executor_sends_the_companion_token(tmp_path: Path) -> None:
    """A real companion API (uvicorn on loopback) and the GCS's own Executor client."""
    from companion.server import ApiThread
    from companion.service import CompanionService
    from companion.settings import CompanionSettings
    from gcs.execution import Executor
    from gcs.telemetry.commands import Commander
    from gcs.telemetry.hub import TelemetryHub

    (tmp_path / "token").write_text("shared-secret-token\n")
    settings = Settings(state_dir=tmp_path, links=[], companion_token_file=tmp_path / "token")
    assert settings.resolved_companion_token() == "shared-secret-token"
    with pytest.raises(ValueError, match="missing"):
        Settings(state_dir=tmp_path, companion_token_file=tmp_path / "missing"
                 ).resolved_companion_token()
    service = CompanionService(CompanionSettings(autopilots=[], state_dir=None))
    api = ApiThread(service, api_token="shared-secret-token").start()

    async def statuses() -> list[int]:
        hub = TelemetryHub([], 255, 190, 0.0, 1.0)
        out = []
        for token in ("shared-secret-token", ""):
            ex = Executor(hub, Commander(hub), api.url, companion_token=token)
            out.append((await ex.client.get(f"{api.url}/api/v1/missions")).status_code)
            out.append(int(await ex.companion_available()))
            await ex.close()
        return out

    try:
        assert asyncio.run(statuses()) == [200, 1, 401, 1]
        assert httpx.get(f"{api.url}/api/v1/vehicles").status_code == 401
    finally:
        api.stop()


def test_log_filter_masks_tokens_and_keeps_uvicorn_access_lines_formattable() -> None:
    import logging

    from uvicorn.logging import AccessFormatter

    from ecoswarm_common.log_redact import RedactSecrets, redact

    for line, kept in (("< authorization: Bearer abc.DEF-1_x", "< authorization: Bearer ***"),
                       ("< sec-websocket-protocol: ecoswarm.telemetry, bearer.tok-1_X",
                        "< sec-websocket-protocol: ecoswarm.telemetry, bearer.***"),
                       ("{'Authorization': 'Basic YWRtaW46YWRtaW4='}",
                        "{'Authorization': 'Basic ***'}"),
                       ("GET /x?token=s3cr3t&n=1", "GET /x?token=***&n=1"),
                       ("GET /api/v1/health 200", "GET /api/v1/health 200")):
        assert redact(line) == kept
    record = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1,
                               '%s - "%s %s HTTP/%s" %d', ("127.0.0.1:5", "GET",
                                                           "/ws?token=s3cr3t", "1.1", 200), None)
    assert RedactSecrets().filter(record)
    out = AccessFormatter("%(client_addr)s %(request_line)s", use_colors=False).format(record)
    assert out == "127.0.0.1:5 GET /ws?token=*** HTTP/1.1"


def test_settings_reprs_hide_the_secrets(tmp_path: Path) -> None:
    from companion.settings import CompanionSettings

    gcs = Settings(state_dir=tmp_path, companion_token="ct-s3cr3t",
                   first_admin_password="pw-s3cr3t")
    comp = CompanionSettings(state_dir=None, api_token="api-s3cr3t")
    assert "s3cr3t" not in repr(gcs) + str(gcs) + repr(comp) + str(comp)
