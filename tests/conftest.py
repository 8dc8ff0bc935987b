"""Shared pytest configuration: the SITL fixtures (`sitl_factory`, `sitl_vehicle`), the
databases (`pg_cluster`, `database_url`: each database test runs on SQLite and on a real
PostgreSQL), and the grouping of files for parallel runs (pytest-xdist).

MAVLINK20 is set before anything imports pymavlink, so `mavutil` speaks MAVLink 2 (and uses
the v2 dialect for `mavutil.mavlink`) from the first byte, as our vehicles do.
"""

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest  # pytest itself imports no pymavlink

os.environ.setdefault("MAVLINK20", "1")

pytest_plugins = ["firmware_sitl.testing"]


@pytest.fixture(scope="session")
def pg_cluster():  # noqa: ANN201 - a gcs.db.pgcluster.PgCluster
    """One PostgreSQL server per test session (per xdist worker), in a temporary directory:
    Debian's binaries, initdb + pg_ctl on a free loopback port, stopped and removed at the end.
    Without PostgreSQL installed the PostgreSQL tests fail under CI=true (tools/test.sh
    installs it: tools/setup_postgres.sh) and are skipped, saying why, elsewhere."""
    from gcs.db.pgcluster import PgCluster, PgUnavailable

    try:
        cluster = PgCluster.start()
    except PgUnavailable as exc:
        if os.environ.get("CI") == "true":
            pytest.fail(f"PostgreSQL is required in CI: {exc}", pytrace=False)
        pytest.skip(f"no PostgreSQL here ({exc}); CI=true makes this a failure")
    with cluster:
        yield cluster


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh, empty GCS database: a SQLite file in tmp_path, then a new database on the
    session's PostgreSQL (dropped after the test, sessions left by a killed GCS too)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'gcs.sqlite3'}"
        return
    pg = request.getfixturevalue("pg_cluster")
    name = f"t_{uuid.uuid4().hex[:16]}"
    url = pg.create_database(name)
    try:
        yield url
    finally:
        pg.drop_database(name)


# Under pytest-xdist (`tools/test.sh`: -n 2 --dist loadgroup) these files run one after the
# other on one worker, and first: tests whose outcome needs the wall clock to keep up (the
# companion's setpoint stream against the vehicle's 3 s GUIDED timeout, 1x streaming at 50 Hz,
# heartbeat gaps under fuzzing, tracking RMS at 1.5x) and the multi-process loads that would
# starve them (the soak's ten vehicles, the signing, crash and demo stacks, the energy bench).
# Every other file runs whole on whichever worker is free (its module fixtures once).
WALL_CLOCK_FILES = frozenset({
    "tests/browser/test_gcs_flight.py",
    "tests/integration/test_bench_energy.py",
    "tests/integration/test_campaign_dask.py",
    "tests/integration/test_companion_control.py",
    "tests/integration/test_companion_formation.py",
    "tests/integration/test_companion_links.py",
    "tests/integration/test_companion_mavproxy.py",
    "tests/integration/test_companion_routing.py",
    "tests/integration/test_companion_wp4.py",
    "tests/integration/test_crash_recovery.py",
    "tests/integration/test_demo.py",
    "tests/integration/test_fault_links.py",
    "tests/integration/test_gcs_execution.py",
    "tests/integration/test_gcs_formation.py",
    "tests/integration/test_gcs_postgres.py",
    "tests/integration/test_signing_end_to_end.py",
    "tests/integration/test_sitl_guided.py",
    "tests/integration/test_sitl_robustness.py",
    "tests/integration/test_soak_short.py",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not hasattr(config, "workerinput"):  # not an xdist worker: plain serial order
        return
    for item in items:
        path = item.nodeid.split("::")[0]
        group = "wall-clock" if path in WALL_CLOCK_FILES else path
        item.add_marker(pytest.mark.xdist_group(group))
    # the wall-clock group is the longest unit of work: start it at once (stable sort, so
    # every file keeps its own order and the browser tests stay last among the rest)
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in WALL_CLOCK_FILES)
