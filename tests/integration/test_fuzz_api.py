"""Schemathesis over the companion's HTTP API (the GCS's is in test_gcs_schemathesis.py):
no 5xx for any generated request, schema-valid or not, against the real app on loopback.
Counts (requests, 5xx, other failures) are printed; the bench runs both APIs with more.

The companion has no vehicle here, so planning routes answer 422 (unknown sysid) fast.
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.integration
pytest.importorskip("schemathesis")


def test_companion_api_no_server_errors() -> None:
    from ecoswarm.reliability import fuzz_api

    with fuzz_api.companion_server() as (url, headers):
        counts = fuzz_api.fuzz_api("companion", url, headers, examples=6)
    print("\n".join(fuzz_api.table([counts])))
    assert counts.server_errors == 0, counts.first
    assert counts.requests >= 80  # every operation, both modes
    assert counts.statuses.get("401", 0) < counts.requests / 2  # our token was taken
