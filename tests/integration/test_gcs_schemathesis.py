"""Schemathesis over the GCS OpenAPI spec against a real server: no 5xx for any generated
request, valid (positive) and schema-violating (negative) alike, authenticated as an
operator-capable admin. Bounded: ~500 requests, well under 60 s.

Left out: /auth/password and /auth/logout (they would change or revoke the test's own token).
/plans runs fewer examples: each one is a real planner call.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.integration
schemathesis = pytest.importorskip("schemathesis")
hypothesis = pytest.importorskip("hypothesis")

SKIP = {"/api/v1/auth/password", "/api/v1/auth/logout"}
EXAMPLES = {"/api/v1/plans": 12}
DEFAULT_EXAMPLES = 14
NEGATIVE_EXAMPLES = 8


def _serve(tmp_path: Path):  # noqa: ANN202
    import uvicorn

    from gcs.app import create_app
    from gcs.core.config import Settings

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(Settings(state_dir=tmp_path, links=[], tile_url=""))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    for _ in range(100):
        try:
            httpx.get(url + "/api/v1/health", timeout=0.5)
            break
        except httpx.HTTPError:
            time.sleep(0.05)
    return server, thread, url


def test_no_server_errors(tmp_path: Path) -> None:
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis.errors import Unsatisfiable
    from schemathesis import GenerationMode

    server, thread, url = _serve(tmp_path)
    try:
        c = httpx.Client(base_url=url + "/api/v1", timeout=30)
        tok = c.post("/auth/login", json={"username": "admin", "password": "admin"}).json()
        headers = {"Authorization": f"Bearer {tok['access_token']}"}
        c.post("/auth/password", headers=headers,
               json={"old_password": "admin", "new_password": "operator-pass-1"})
        spec = httpx.get(url + "/openapi.json").json()
        schema = schemathesis.openapi.from_dict(spec)
        failures: list[str] = []
        total = 0
        t0 = time.monotonic()
        def run(op, mode) -> None:  # noqa: ANN001
            n = EXAMPLES.get(op.path, DEFAULT_EXAMPLES) if mode == GenerationMode.POSITIVE \
                else NEGATIVE_EXAMPLES
            @settings(max_examples=n, deadline=None,
                      database=None, derandomize=True, phases=[Phase.explicit, Phase.generate],
                      suppress_health_check=list(HealthCheck))
            @given(case=op.as_strategy(generation_mode=mode))
            def check(case) -> None:  # noqa: ANN001
                nonlocal total
                total += 1
                response = case.call(base_url=url, headers=headers, timeout=40)
                if response.status_code >= 500:
                    failures.append(f"{mode.value} {op.method.upper()} {op.path} -> "
                                    f"{response.status_code}: "
                                    f"{response.text[:300]} for {case.body!r:.300}")

            try:
                check()
            except Unsatisfiable:
                assert mode == GenerationMode.NEGATIVE  # nothing to violate (no parameters)

        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            for result in schema.get_all_operations():
                op = result.ok()
                if op.path not in SKIP:
                    run(op, mode)
        elapsed = time.monotonic() - t0
        print(f"schemathesis: {total} requests in {elapsed:.1f} s")
        assert not failures, "\n".join(failures[:10])
        assert total >= 400
    finally:
        server.should_exit = True
        thread.join(10)
