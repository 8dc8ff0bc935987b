"""Two `ecoswarm gcs` processes on one real PostgreSQL (tests/conftest.py `pg_cluster`): they
start at once (one schema, one admin), see each other's missions and audit entries, and one
is killed with SIGKILL under write load while the other writes on: every acknowledged write of
either is in the database, no mission without its audit entry, the indexes check out (amcheck).
The scenario is ecoswarm.reliability.shared_db (the bench section tabulates the same facts)."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest

from ecoswarm.reliability.crash import DURABLE
from ecoswarm.reliability.shared_db import two_gcs
from gcs.db.migrate import head_revision

pytestmark = pytest.mark.integration


def test_two_gcs_processes_share_one_postgresql_and_a_kill_loses_nothing(
        pg_cluster, tmp_path: Path) -> None:  # noqa: ANN001
    name = f"shared_{uuid.uuid4().hex[:8]}"
    try:
        f = two_gcs(tmp_path, pg_cluster.create_database(name), rounds=1)
    finally:
        pg_cluster.drop_database(name)
    assert f.admins == 1 and f.revisions == (head_revision(),), f
    assert f.password_seen_by_b and f.a_sees_b_mission and f.b_sees_a_edit, f
    assert f.audit_on_both, f
    assert len(set(f.gcs_ids)) == 2, f  # each GCS its own name: recovery keeps to its rows
    (k,), (b,) = f.kills, f.b_during_kills
    assert k.acked_creates > 0 and k.lost_creates == 0 and k.lost_updates == 0, k
    assert k.half_missions == 0 and k.writer_rows_found >= k.acked_creates, k
    assert k.integrity == "ok" and k.journal_mode in DURABLE, k
    assert b.acked > 0 and b.failed == 0 and b.found == b.acked, b  # B never noticed
    assert f.b_served_after
