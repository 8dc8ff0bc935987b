"""Web security, measured against real `ecoswarm gcs` and `ecoswarm companion` processes.

Figures: operations walked and unauthenticated (or viewer; or, on admin routes, viewer and
operator) successes (goal 0), expired-token acceptance (goal 0), how soon a disabled, deleted
or reset user's token is refused and their WebSocket closed (goal within 1 s), log-in failures
before lock-out and time to unlock, CORS allows for a foreign origin (goal 0), secrets found in
the DEBUG logs and audit rows (goal 0), scrypt verify cost (ms). ``quick``: token TTL 2 s (full
5 s), log-in window 5 s (full: the default 60 s), 20 scrypt verifications timed (full 100).
About 1 minute quick, 3 minutes full.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ecoswarm.reliability import Section
from ecoswarm.reliability.security_probes import (
    CorsResult,
    LockoutResult,
    RevocationResult,
    WalkResult,
    api,
    audit_rows,
    cors,
    exercise,
    expiry,
    find_secrets,
    lockout,
    revocation,
    secret,
    start_companion,
    start_gcs,
    token_of,
    walk_companion,
    walk_gcs,
)

APP_ORIGIN = "http://gcs.example:8000"
REVOKE_GOAL_S = 1.0
FOREIGN = ["http://evil.example", "null", "http://127.0.0.1:9999"]


def scrypt_cost_ms(n: int) -> tuple[float, float]:
    """Median and p95 of ``verify_password`` (the GCS's log-in cost), ms."""
    from gcs.auth import hash_password, verify_password

    stored = hash_password("bench-password")
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        verify_password("bench-password", stored)
        times.append(1000 * (time.perf_counter() - t0))
    times.sort()
    return statistics.median(times), times[min(n - 1, int(0.95 * n))]


@dataclass(frozen=True)
class GcsFigures:
    walk: WalkResult
    cors: CorsResult
    lock: LockoutResult
    window_s: float  # the log-in window the GCS ran with
    revocations: tuple[RevocationResult, ...]
    secrets_searched: int
    log_bytes: int
    found: list[str]  # "secret in where": goal empty


def _gcs_figures(root: Path, quick: bool) -> GcsFigures:
    """One GCS at DEBUG with signing keys, a CORS origin and a companion token: the operator
    flow with secrets, the route walk, CORS, the lock-out; then its log and audit grepped."""
    from ecoswarm_common.keys import KeyStore

    keys = root / "keys"
    KeyStore(keys).generate(1)
    first, ct = secret("first-"), secret("ct-")
    window_s = 5.0 if quick else 60.0
    # an hour between the WebSockets' own token checks: only the admin's change closes them
    gcs = start_gcs(root / "gcs", first, signing_keys=str(keys), cors_origins=[APP_ORIGIN],
                    companion_url="http://127.0.0.1:9", companion_token=ct,
                    login_window_s=str(window_s), ws_token_check_s="3600")
    try:
        used, _ = exercise(gcs, first, keys)
        used["companion token"] = ct
        admin = token_of(gcs.url, "admin", used["admin password"])
        users = (("vera", "viewer"), ("lock", "operator"), ("otto", "operator"),
                 ("dora", "operator"), ("rita", "viewer"), ("dave", "operator"))
        for name, role in users:
            api(gcs.url, admin).post("/users", json={"username": name, "role": role,
                                                     "password": f"{name}-pass-123"}
                                     ).raise_for_status()
        viewer = token_of(gcs.url, "vera", "vera-pass-123")
        revoked = token_of(gcs.url, "admin", used["admin password"])
        api(gcs.url, revoked).post("/auth/logout").raise_for_status()
        walked = walk_gcs(gcs.url, viewer, revoked, token_of(gcs.url, "otto", "otto-pass-123"))
        revocations = tuple(revocation(gcs.url, admin, name, f"{name}-pass-123", change)
                            for name, change in (("dora", "disable"), ("rita", "password reset"),
                                                 ("dave", "delete")))
        used |= {f"{r.change} password": r.password_set for r in revocations if r.password_set}
        corsr = cors(gcs.url, admin, APP_ORIGIN, FOREIGN)
        lock = lockout(gcs.url, admin, "lock", "lock-pass-123", ("vera", "vera-pass-123"))
    finally:
        gcs.stop()
    log = gcs.log_text()
    found = find_secrets(used, {"GCS log": log,
                                "audit rows": audit_rows(root / "gcs" / "gcs.sqlite3")})
    return GcsFigures(walked, corsr, lock, window_s, revocations, len(used), len(log), found)


def run(quick: bool) -> Section:
    with tempfile.TemporaryDirectory(prefix="ecoswarm-security-") as tmp:
        root = Path(tmp)
        g = _gcs_figures(root, quick)
        found = list(g.found)
        ttl_s = 2.0 if quick else 5.0
        first = secret("first-")
        with start_gcs(root / "ttl", first, token_ttl_s=str(ttl_s)) as short:
            t = token_of(short.url, "admin", first)
            api(short.url, t).post("/auth/password", json={"old_password": first,
                                                           "new_password": "ttl-pass-123"})
            exp = expiry(short.url, "ttl-pass-123", ttl_s)
        with start_companion(root / "companion") as comp:
            cw = walk_companion(comp.url)
            token = (root / "companion" / "api_token").read_text().strip()
        found += find_secrets({"companion token": token}, {"companion log": comp.log_text()})
    med, p95 = scrypt_cost_ms(20 if quick else 100)
    w, c, lock = g.walk, g.cors, g.lock
    unauth = len(w.accepted_without_token) + len(cw.accepted_without_token)
    rv = g.revocations
    late = [f"{r.change}: next request {r.status_after} after {r.refused_after_s:.3f} s, "
            f"WebSocket {r.ws} after {r.ws_closed_after_s:.3f} s" for r in rv
            if r.status_before != 200 or r.status_after != 401 or r.ws != "close 4401"
            or max(r.refused_after_s, r.ws_closed_after_s) > REVOKE_GOAL_S]
    figures: dict[str, float | int | str] = {
        "gcs_routes_checked": w.routes, "companion_routes_checked": cw.routes,
        "unauthenticated_successes": unauth, "viewer_state_changes_allowed": len(w.viewer_allowed),
        "admin_routes_allowed_to_viewer_or_operator": len(w.admin_allowed),
        "revoked_user_refused_s_max": round(max(r.refused_after_s for r in rv), 3),
        "revoked_user_ws_closed_s_max": round(max(r.ws_closed_after_s for r in rv), 3),
        "expired_token_acceptances": len(exp.accepted_after_ttl),
        "login_failures_before_lockout": lock.failures_before_lock,
        "unlock_s": round(lock.unlock_s, 1), "cors_foreign_allows": len(c.foreign_allowed),
        "secrets_found_in_logs": len(found), "scrypt_verify_ms_median": round(med, 1),
        "scrypt_verify_ms_p95": round(p95, 1)}
    checks = [
        ("GCS operations without a valid token (no token, garbage, revoked) answered "
         "other than 401", len(w.accepted_without_token), f"{w.routes} operations, "
         f"{w.requests} requests"),
        ("companion operations without its token answered other than 401",
         len(cw.accepted_without_token), f"{cw.routes} operations, {cw.requests} requests"),
        ("state-changing GCS operations a viewer got past 403", len(w.viewer_allowed),
         f"{w.viewer_checked} operations"),
        ("admin-only GCS operations (users, signing keys) a viewer or operator got past 403",
         len(w.admin_allowed), f"{w.admin_checked} operations × 2 roles"),
        (f"users disabled, deleted or reset whose token or WebSocket still worked, or was "
         f"refused later than {REVOKE_GOAL_S:g} s", len(late),
         "; ".join(f"{r.change}: refused after {1000 * r.refused_after_s:.0f} ms, WebSocket "
                   f"{r.ws} after {1000 * r.ws_closed_after_s:.0f} ms" for r in rv)),
        (f"operations accepting a token {exp.ttl_s:g} s past its TTL",
         len(exp.accepted_after_ttl), f"{exp.routes} operations; WebSocket: {exp.ws_after_ttl}"),
        ("CORS responses allowing a foreign origin", len(c.foreign_allowed),
         f"{c.foreign_requests} responses from {len(FOREIGN)} origins; WebSocket from a "
         f"foreign origin: {c.ws_foreign}"),
        ("secrets found in the DEBUG logs or audit rows", len(found),
         f"{g.secrets_searched + 1} secrets (passwords, tokens, signing keys) searched in "
         f"{g.log_bytes} bytes of GCS log, the audit table and the companion log"),
    ]
    goals_met = all(n == 0 for _, n, _ in checks) and exp.accepted_before_ttl \
        and exp.ws_after_ttl == "close 4401" and c.ws_foreign == "refused 403" \
        and c.app_allowed == c.app_requests and lock.other_user_status == 200 \
        and lock.locked_correct_password == 429 and lock.audited >= 1
    lines = ["Real `ecoswarm gcs` processes at DEBUG log level (one with signing keys, CORS "
             f"origin {APP_ORIGIN} and a companion token; one with a {exp.ttl_s:g} s token TTL) "
             "and an `ecoswarm companion`, driven over loopback with httpx and websockets.", "",
             "| check | count (goal 0) | over |", "|---|---|---|"]
    lines += [f"| {what} | {n if n == 0 else f'**{n}**'} | {over} |" for what, n, over in checks]
    lines += ["", "| log-in limit | value |", "|---|---|",
              f"| failed log-ins answered 401 before the first 429 | "
              f"{lock.failures_before_lock} |",
              f"| Retry-After of the first 429 (s) | {lock.retry_after_s} |",
              f"| right password while locked | {lock.locked_correct_password} |",
              f"| another user's log-in meanwhile | {lock.other_user_status} |",
              f"| lock-out to the right password accepted (s; window {g.window_s:g} s) | "
              f"{lock.unlock_s:.1f} |",
              f"| audit rows `auth.lockout` | {lock.audited} |",
              "", f"CORS for the configured origin: {c.app_allowed}/{c.app_requests} responses "
              f"allowed it; its WebSocket: {c.ws_app}.",
              f"scrypt verify (the log-in cost, n=2^14 r=8 p=1): median {med:.1f} ms, "
              f"p95 {p95:.1f} ms ({20 if quick else 100} verifications, this process).", ""]
    misses = [*w.accepted_without_token, *cw.accepted_without_token, *w.viewer_allowed,
              *w.admin_allowed, *late,
              *exp.accepted_after_ttl, *c.foreign_allowed, *found]
    if not exp.accepted_before_ttl:
        misses.append("the short-TTL token was refused right after log-in")
    if goals_met:
        lines.append("All goals met.")
    else:
        lines.append("**Goals missed:**")
        lines += [f"- {m}" for m in misses[:30]] or ["- see the figures above"]
    return Section("Web security", "\n".join(lines) + "\n", goals_met, figures)
