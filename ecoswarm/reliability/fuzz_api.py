"""Schemathesis over the HTTP APIs (GCS and companion), counting what it finds.

Every operation of the OpenAPI document gets generated requests, schema-valid (positive) and
schema-violating (negative); each response is checked: a 5xx is a server error; a response
that breaks its documented schema or content type is an "other failure". (schemathesis's
``negative_data_rejection`` is not used: FastAPI ignores unknown query parameters by design,
and our bearer header is added to every request, so "accepted without Authorization" and
"extra query parameter accepted" were all it reported.) Servers are the real apps under
uvicorn on loopback (GCS with a SQLite file in a temporary directory, companion with no
vehicle: its planning routes answer 422).
"""

from __future__ import annotations

import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx

GCS_SKIP = frozenset({"/api/v1/auth/password", "/api/v1/auth/logout"})  # would revoke our token


@dataclass
class ApiCounts:
    """Requests sent to one API and what went wrong (kind -> count, first example each)."""

    api: str
    requests: int = 0
    server_errors: int = 0
    other_failures: int = 0
    kinds: dict[str, int] = field(default_factory=dict)
    first: dict[str, str] = field(default_factory=dict)
    statuses: dict[str, int] = field(default_factory=dict)  # "2xx", "401", ... -> count
    wall_s: float = 0.0

    def add(self, kind: str, example: str) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        self.first.setdefault(kind, example)


def _checks() -> list[Callable]:
    from schemathesis.checks import content_type_conformance, response_schema_conformance

    return [response_schema_conformance, content_type_conformance]


def fuzz_api(api: str, url: str, headers: dict[str, str], examples: int,
             skip: frozenset[str] = frozenset(), fewer: dict[str, int] | None = None,
             negative_examples: int | None = None) -> ApiCounts:
    """Run schemathesis against the live server at ``url`` (its /openapi.json)."""
    import schemathesis
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis.errors import Unsatisfiable
    from schemathesis import GenerationMode

    counts = ApiCounts(api)
    t0 = time.monotonic()
    schema = schemathesis.openapi.from_dict(httpx.get(url + "/openapi.json", timeout=30).json())
    checks = _checks()

    def run(op, mode) -> None:  # noqa: ANN001
        n = (fewer or {}).get(op.path, examples)
        if mode == GenerationMode.NEGATIVE:
            n = min(n, negative_examples or examples)

        @settings(max_examples=n, deadline=None, database=None, derandomize=True,
                  phases=[Phase.explicit, Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(case=op.as_strategy(generation_mode=mode))
        def check(case) -> None:  # noqa: ANN001
            counts.requests += 1
            where = f"{mode.value} {op.method.upper()} {op.path}"
            response = case.call(base_url=url, headers=headers, timeout=60)
            code = response.status_code
            key = str(code) if code in (401, 403, 404, 409, 422, 429) else f"{code // 100}xx"
            counts.statuses[key] = counts.statuses.get(key, 0) + 1
            if response.status_code >= 500:
                counts.server_errors += 1
                counts.add(f"{where} -> {response.status_code}",
                           f"{response.text[:200]} for {case.body!r:.200}")
                return
            try:
                case.validate_response(response, checks=checks, headers=headers)
            except (Exception, BaseExceptionGroup) as exc:  # a group, one per failed check
                counts.other_failures += 1
                subs = getattr(exc, "exceptions", (exc,))
                titles = sorted({getattr(e, "title", type(e).__name__) for e in subs})
                counts.add(f"{where} [{response.status_code}]: {'; '.join(titles)}",
                           " ".join(str(subs[0]).split())[:300])

        try:
            check()
        except Unsatisfiable:  # nothing to violate (no parameters): fine for negative mode
            if mode != GenerationMode.NEGATIVE:
                raise

    for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
        for result in schema.get_all_operations():
            op = result.ok()
            if op.path not in skip:
                run(op, mode)
    counts.wall_s = time.monotonic() - t0
    return counts


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def gcs_server(state_dir: Path) -> Iterator[tuple[str, dict[str, str]]]:
    """The GCS app under uvicorn in a thread; yields (url, admin bearer headers)."""
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    port = _free_port()
    app = create_app(Settings(state_dir=state_dir, links=[], tile_url=""))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while not server.started:
            if time.monotonic() > deadline or not thread.is_alive():
                raise RuntimeError(f"GCS did not start on {url}")
            time.sleep(0.05)
        c = httpx.Client(base_url=url + "/api/v1", timeout=30)
        tok = c.post("/auth/login", json={"username": "admin", "password": "admin"}).json()
        headers = {"Authorization": f"Bearer {tok['access_token']}"}
        c.post("/auth/password", headers=headers,
               json={"old_password": "admin", "new_password": "operator-pass-1"})
        yield url, headers
    finally:
        server.should_exit = True
        thread.join(10)


@contextmanager
def companion_server() -> Iterator[tuple[str, dict[str, str]]]:
    """A companion with no vehicle and its API in a thread; yields (url, bearer headers)."""
    from companion.testing import Companion

    with Companion(autopilots=[], gcs=[]) as c:
        assert c.api is not None
        token = getattr(c.api, "token", None)
        yield c.api.url, ({"Authorization": f"Bearer {token}"} if token else {})


def run_both(quick: bool) -> list[ApiCounts]:
    """Both APIs, ~12 (quick) or ~40 (full) requests per operation and mode."""
    n = 12 if quick else 40
    out = []
    with tempfile.TemporaryDirectory() as tmp, gcs_server(Path(tmp)) as (url, headers):
        print("   fuzz GCS API ...", flush=True)
        out.append(fuzz_api("GCS", url, headers, n, GCS_SKIP,
                            fewer={"/api/v1/plans": max(5, n // 3)}))
    with companion_server() as (url, headers):
        print("   fuzz companion API ...", flush=True)
        out.append(fuzz_api("companion", url, headers, n))
    return out


def table(results: list[ApiCounts]) -> list[str]:
    lines = ["| API | requests | 5xx | other failures | statuses | wall s |",
             "|---|---:|---:|---:|---|---:|"]
    lines += [f"| {r.api} | {r.requests:,} | {r.server_errors} | {r.other_failures} | "
              + ", ".join(f"{k}: {v}" for k, v in sorted(r.statuses.items()))
              + f" | {r.wall_s:.0f} |" for r in results]
    for r in results:
        for kind, count in sorted(r.kinds.items(), key=lambda kv: -kv[1]):
            lines.append(f"- **{r.api}**: {count} × `{kind}`; first: `{r.first[kind]}`")
    return lines
