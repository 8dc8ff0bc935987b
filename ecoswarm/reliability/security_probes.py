"""Web-security probes against real `ecoswarm gcs` / `ecoswarm companion` processes on loopback.

Each probe drives the process with real clients (httpx, websockets) and returns a frozen
result; ``ecoswarm.reliability.security`` prints them, tests/integration/
test_gcs_security_process.py asserts on them. Wall times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import secrets
import sqlite3
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from companion.api.auth import PUBLIC_ROUTES as COMPANION_PUBLIC
from ecoswarm.reliability.stack import (
    REPO,
    StackError,
    free_tcp_port,
    free_udp_port,
    stop_process,
    wait_until,
)
from gcs.api.deps import ADMIN_PREFIXES, PUBLIC_ROUTES, VIEWER_POSTS
from gcs.api.routes.ws import ws_subprotocols

MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
WS_PATH = "/api/v1/ws/telemetry"


def secret(prefix: str) -> str:
    """A random, greppable secret: ``prefix`` + 24 url-safe characters."""
    return f"{prefix}{secrets.token_urlsafe(18)}"


class Process:
    """One `ecoswarm <part>` subprocess at DEBUG log level; stdout+stderr in ``log``."""

    def __init__(self, part: str, args: list[str], state_dir: Path, url: str,
                 env: dict[str, str]) -> None:
        state_dir.mkdir(parents=True, exist_ok=True)
        self.url, self.log = url, state_dir / f"{part}.log"
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "ecoswarm.cli", part, *args, "--log-level", "debug"],
                stdout=log, stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True,
                env=dict(os.environ, PYTHONUNBUFFERED="1", **env))
        deadline = time.monotonic() + 60.0
        while True:
            if self.proc.poll() is not None:
                raise StackError(f"{part} exited {self.proc.returncode}:\n"
                                 f"{self.log_text()[-3000:]}")
            try:
                if httpx.get(f"{url}/api/v1/health", timeout=1.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                self.stop()
                raise StackError(f"{part} did not answer:\n{self.log_text()[-3000:]}")
            time.sleep(0.1)

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")

    def stop(self) -> None:
        stop_process(self.proc)

    def __enter__(self) -> Process:
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()


def start_gcs(state_dir: Path, first_password: str, **settings: object) -> Process:
    """The GCS with a MAVLink UDP link nobody talks to; ``settings`` as ECOSWARM_GCS_* env."""
    port = free_tcp_port()
    env = {"ECOSWARM_GCS_FIRST_ADMIN_PASSWORD": first_password}
    env |= {f"ECOSWARM_GCS_{k.upper()}": v if isinstance(v, str) else json.dumps(v)
            for k, v in settings.items()}
    args = ["--port", str(port), "--state-dir", str(state_dir), "--tile-url", "",
            "--link", f"udpin:127.0.0.1:{free_udp_port()}"]
    return Process("gcs", args, state_dir, f"http://127.0.0.1:{port}", env)


def start_companion(state_dir: Path) -> Process:
    """The companion with no vehicle (an autopilot link that only listens); token generated
    into ``state_dir/api_token``."""
    port = free_tcp_port()
    args = ["--autopilot", f"udpin:127.0.0.1:{free_udp_port()}", "--api", f"127.0.0.1:{port}",
            "--state-dir", str(state_dir)]
    return Process("companion", args, state_dir, f"http://127.0.0.1:{port}", {})


# -- clients -----------------------------------------------------------------------------------
def login(url: str, user: str, password: str) -> httpx.Response:
    return httpx.post(f"{url}/api/v1/auth/login", json={"username": user, "password": password},
                      timeout=20.0)


def token_of(url: str, user: str, password: str) -> str:
    r = login(url, user, password)
    if r.status_code != 200:
        raise StackError(f"log-in of {user!r} refused ({r.status_code}): {r.text[:300]}")
    return r.json()["access_token"]


def api(url: str, token: str) -> httpx.Client:
    return httpx.Client(base_url=f"{url}/api/v1", timeout=20.0,
                        headers={"Authorization": f"Bearer {token}"})


def ws_outcome(url: str, token: str | None = None, origin: str | None = None,
               header: bool = False) -> str:
    """``"open"`` (a frame or 2 s of silence on an accepted socket), ``"close <code>"`` or
    ``"refused <status>"`` at the handshake."""
    import websockets

    async def go() -> str:
        kw: dict = {"open_timeout": 10}
        headers = {"Origin": origin} if origin else {}
        if token and header:
            headers["Authorization"] = f"Bearer {token}"
        elif token:
            kw["subprotocols"] = ws_subprotocols(token)
        try:
            async with websockets.connect(url.replace("http", "ws", 1) + WS_PATH,
                                          additional_headers=headers, **kw) as ws:
                try:
                    await asyncio.wait_for(ws.recv(), 2.0)
                except TimeoutError:
                    return "open"
                except websockets.ConnectionClosed as exc:
                    return f"close {exc.rcvd.code if exc.rcvd else 0}"
                return "open"
        except websockets.InvalidStatus as exc:
            return f"refused {exc.response.status_code}"
    return asyncio.run(go())


def operations(url: str) -> list[tuple[str, str]]:
    """(method, path) of every operation in the process's OpenAPI document."""
    spec = httpx.get(f"{url}/openapi.json", timeout=10.0).json()
    return [(m.upper(), p) for p, ops in spec["paths"].items() for m in ops
            if m.upper() in {"GET", "POST", "PUT", "PATCH", "DELETE"}]


def concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


# -- probes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WalkResult:
    routes: int  # guarded operations walked (the public ones excluded)
    requests: int  # requests sent without a valid token
    accepted_without_token: list[str]  # "METHOD path (why)": goal empty
    viewer_checked: int  # state-changing operations tried with a viewer token
    viewer_allowed: list[str]  # goal empty
    admin_checked: int = 0  # admin-only operations tried with a viewer and an operator token
    admin_allowed: tuple[str, ...] = ()  # goal empty


def walk(url: str, public: frozenset, bad_tokens: dict[str, str],
         viewer: str | None = None, viewer_posts: frozenset = frozenset(),
         operator: str | None = None) -> WalkResult:
    """Every operation not in ``public``: with no token and each of ``bad_tokens`` (label ->
    token) it must answer 401; with ``viewer`` every state-changing one must answer 403, and
    with ``viewer`` and ``operator`` every one under ``ADMIN_PREFIXES``."""
    ops = [(m, p) for m, p in operations(url) if (m, p) not in public]
    accepted, allowed, sent, checked = [], [], 0, 0
    admin_checked, admin_allowed = 0, []
    with httpx.Client(base_url=url, timeout=20.0) as c:
        for method, path in ops:
            for label, token in {"no token": "", **bad_tokens}.items():
                headers = {"Authorization": f"Bearer {token}"} if token else {}
                r = c.request(method, concrete(path), headers=headers)
                sent += 1
                if r.status_code != 401:
                    accepted.append(f"{method} {path} ({label}: {r.status_code})")
            if viewer and method in MUTATING and path not in viewer_posts:
                checked += 1
                r = c.request(method, concrete(path), headers={"Authorization":
                                                                f"Bearer {viewer}"})
                if r.status_code != 403:
                    allowed.append(f"{method} {path} (viewer: {r.status_code})")
            if operator and path.startswith(ADMIN_PREFIXES):
                admin_checked += 1
                for label, token in (("viewer", viewer), ("operator", operator)):
                    r = c.request(method, concrete(path),
                                  headers={"Authorization": f"Bearer {token}"})
                    if r.status_code != 403:
                        admin_allowed.append(f"{method} {path} ({label}: {r.status_code})")
    return WalkResult(len(ops), sent, accepted, checked, allowed, admin_checked,
                      tuple(admin_allowed))


def walk_gcs(url: str, viewer: str, revoked: str, operator: str | None = None,
             **bad_tokens: str) -> WalkResult:
    """``bad_tokens``: more tokens that must be refused (a disabled user's, ...)."""
    return walk(url, PUBLIC_ROUTES, {"garbage": secret("g"), "revoked": revoked, **bad_tokens},
                viewer, VIEWER_POSTS, operator)


@dataclass(frozen=True)
class RevocationResult:
    change: str  # "disable", "delete", "password reset"
    status_before: int  # the user's request before the change (goal 200)
    status_after: int  # their first request after the admin's change returned (goal 401)
    refused_after_s: float  # admin's answer -> that refusal, wall seconds
    ws: str  # their open WebSocket afterwards: goal "close 4401"
    ws_closed_after_s: float  # admin's answer -> the close, wall seconds
    password_set: str = field(default="", repr=False)  # by a reset: to grep the logs for


def revocation(url: str, admin: str, user: str, password: str, change: str,
               wait_s: float = 30.0) -> RevocationResult:
    """``user`` (logged in, WebSocket open) loses access by an admin's ``change``; how soon."""
    import websockets

    token = token_of(url, user, password)
    before = api(url, token).get("/auth/me").status_code
    ws_url = url.replace("http", "ws", 1) + WS_PATH

    new_password = secret("reset-") if change == "password reset" else ""

    async def go() -> tuple[int, float, str, float]:
        async with websockets.connect(ws_url, subprotocols=ws_subprotocols(token),
                                      open_timeout=10) as ws:
            calls = {"disable": ("PATCH", f"/users/{user}", {"disabled": True}),
                     "delete": ("DELETE", f"/users/{user}", None),
                     "password reset": ("POST", f"/users/{user}/password",
                                        {"new_password": new_password})}
            method, path, body = calls[change]
            async with httpx.AsyncClient(base_url=f"{url}/api/v1", timeout=20.0) as c:
                r = await c.request(method, path, json=body,
                                    headers={"Authorization": f"Bearer {admin}"})
                done = time.monotonic()
                if r.status_code not in (200, 204):
                    raise StackError(f"{change} of {user} refused ({r.status_code}): {r.text}")
                after = await c.get("/auth/me", headers={"Authorization": f"Bearer {token}"})
                refused_s = time.monotonic() - done
            outcome, deadline = "open", done + wait_s
            while time.monotonic() < deadline:  # frames may still come before the close
                try:
                    await asyncio.wait_for(ws.recv(), max(0.01, deadline - time.monotonic()))
                except TimeoutError:
                    break
                except websockets.ConnectionClosed as exc:
                    outcome = f"close {exc.rcvd.code if exc.rcvd else 0}"
                    break
            return after.status_code, refused_s, outcome, time.monotonic() - done

    status, refused_s, outcome, closed_s = asyncio.run(go())
    return RevocationResult(change, before, status, refused_s, outcome, closed_s, new_password)


def walk_companion(url: str) -> WalkResult:
    return walk(url, COMPANION_PUBLIC, {"wrong": secret("w")})


@dataclass(frozen=True)
class ExpiryResult:
    ttl_s: float
    accepted_before_ttl: bool  # the token worked right after log-in
    routes: int
    accepted_after_ttl: list[str]  # goal empty
    ws_after_ttl: str  # goal "close 4401"


def expiry(url: str, password: str, ttl_s: float) -> ExpiryResult:
    """Log in, wait past the TTL, then try every guarded operation with the token."""
    token = token_of(url, "admin", password)
    issued = time.monotonic()
    ok = api(url, token).get("/auth/me").status_code == 200
    time.sleep(max(0.0, issued + ttl_s + 0.5 - time.monotonic()))
    w = walk(url, PUBLIC_ROUTES, {"expired": token})
    late = [a for a in w.accepted_without_token if "(expired" in a]
    return ExpiryResult(ttl_s, ok, w.routes, late, ws_outcome(url, token))


@dataclass(frozen=True)
class LockoutResult:
    failures_before_lock: int  # 401 answers before the first 429
    retry_after_s: int  # the first 429's Retry-After
    locked_correct_password: int  # status of the right password while locked (goal 429)
    other_user_status: int  # another user's log-in meanwhile (goal 200)
    unlock_s: float  # first 429 -> the right password accepted
    audited: int  # auth.lockout rows for this user


def lockout(url: str, admin: str, user: str, password: str, other: tuple[str, str],
            max_attempts: int = 50) -> LockoutResult:
    failures = 0
    r = login(url, user, secret("wrong-"))
    while r.status_code == 401 and failures < max_attempts:
        failures += 1
        r = login(url, user, secret("wrong-"))
    if r.status_code != 429:
        raise StackError(f"no lock-out after {failures} failures ({r.status_code})")
    locked_at = time.monotonic()
    retry_after = int(r.headers.get("Retry-After", "-1"))
    right = login(url, user, password).status_code
    other_status = login(url, *other).status_code
    wait_until(lambda: login(url, user, password).status_code == 200, retry_after + 60.0,
               f"{user} unlocked", poll_s=0.25)
    unlock_s = time.monotonic() - locked_at
    audit = api(url, admin).get("/audit", params={"limit": 1000}).json()
    audited = sum(1 for e in audit if e["action"] == "auth.lockout" and e["username"] == user)
    return LockoutResult(failures, retry_after, right, other_status, unlock_s, audited)


@dataclass(frozen=True)
class CorsResult:
    foreign_requests: int
    foreign_allowed: list[str]  # goal empty
    app_requests: int
    app_allowed: int  # goal = app_requests
    ws_foreign: str  # goal "refused 403"
    ws_app: str  # goal "open"


def cors(url: str, token: str, app_origin: str, foreign: list[str]) -> CorsResult:
    """Preflight and real requests on every operation, from each origin."""
    ops = operations(url)
    bad: list[str] = []
    app_ok = n_foreign = n_app = 0
    with httpx.Client(base_url=url, timeout=20.0) as c:
        for origin in [*foreign, app_origin]:
            for method, path in ops:
                pre = c.options(concrete(path), headers={
                    "Origin": origin, "Access-Control-Request-Method": method,
                    "Access-Control-Request-Headers": "authorization,content-type"})
                real = c.request(method, concrete(path), headers={
                    "Origin": origin, "Authorization": f"Bearer {token}"}) \
                    if method == "GET" else None
                for r in (pre, real):
                    if r is None:
                        continue
                    got = r.headers.get("access-control-allow-origin")
                    if origin == app_origin:
                        n_app += 1
                        app_ok += got == app_origin
                    else:
                        n_foreign += 1
                        if got:
                            bad.append(f"{r.request.method} {path} from {origin}: {got}")
    return CorsResult(n_foreign, bad, n_app, app_ok, ws_outcome(url, token, foreign[0]),
                      ws_outcome(url, token, app_origin))


def find_secrets(named: dict[str, str], texts: dict[str, str]) -> list[str]:
    """Each secret (label -> value) searched in each text (where -> text), as sent and
    URL-encoded (a token in a query string)."""
    from urllib.parse import quote

    out = []
    for label, value in named.items():
        for where, text in texts.items():
            if value in text or quote(value, safe="") in text:
                out.append(f"{label} in {where}")
    return out


def audit_rows(database: Path) -> str:
    """Every audit row, straight from the SQLite file (not through the API)."""
    with sqlite3.connect(f"file:{database}?mode=ro", uri=True) as db:
        return "\n".join(repr(row) for row in db.execute("SELECT * FROM audit"))


def exercise(gcs: Process, first_password: str,
             signing_dir: Path | None = None) -> tuple[dict[str, str], int]:
    """What an operator does, with secrets: log in with the first-run password, change it,
    create a user, fail log-ins, open WebSockets (subprotocol and header), call the API,
    generate a MAVLink signing key (when the GCS has the key store ``signing_dir``), change a
    password again, log out.

    Returns the secrets used (label -> value) and how many API calls were made with a token."""
    url = gcs.url
    used: dict[str, str] = {"first-run password": first_password}
    used["first token"] = token_of(url, "admin", first_password)
    used["admin password"] = secret("pw-")
    r = api(url, used["first token"]).post("/auth/password", json={
        "old_password": first_password, "new_password": used["admin password"]})
    if r.status_code != 200:
        raise StackError(f"password change refused ({r.status_code}): {r.text[:300]}")
    admin = used["admin token"] = token_of(url, "admin", used["admin password"])
    used["operator password"] = secret("op-")
    api(url, admin).post("/users", json={"username": "oscar", "role": "operator",
                                         "password": used["operator password"]}
                         ).raise_for_status()
    for i in range(3):
        used[f"wrong password {i}"] = secret("typo-")
        login(url, "oscar", used[f"wrong password {i}"])
    used["password typed as user name"] = secret("Pw-")
    login(url, used["password typed as user name"], secret("x"))
    op = used["operator token"] = token_of(url, "oscar", used["operator password"])
    calls = 0
    with api(url, op) as c:
        for path in ("/vehicles", "/missions", "/flights", "/audit", "/auth/me", "/signing"):
            c.get(path)
            calls += 1
        c.post("/missions", json={"name": "x"})  # 422: the answer echoes no input
        calls += 1
    outcomes = [ws_outcome(url, op), ws_outcome(url, op, header=True)]
    if outcomes != ["open", "open"]:
        raise StackError(f"the WebSocket did not open with a live token: {outcomes}")
    if signing_dir is not None:
        for f in sorted(signing_dir.glob("sysid*.key")):  # written before the GCS started
            used[f"signing key {f.stem}"] = f.read_text().strip()
        r = api(url, admin).post("/signing/keys/7")
        calls += 1
        if r.status_code != 200:
            raise StackError(f"signing key generation refused ({r.status_code}): {r.text}")
        used["signing key sysid7 (generated)"] = (signing_dir / "sysid7.key").read_text().strip()
    used["operator new password"] = secret("op2-")
    api(url, op).post("/auth/password", json={"old_password": used["operator password"],
                                              "new_password": used["operator new password"]}
                      ).raise_for_status()
    api(url, op).post("/auth/logout")
    return used, calls
