"""Shared pytest configuration: the SITL fixtures (`sitl_factory`, `sitl_vehicle`), and the
grouping of files for parallel runs (pytest-xdist).

MAVLINK20 is set before anything imports pymavlink, so `mavutil` speaks MAVLink 2 (and uses
the v2 dialect for `mavutil.mavlink`) from the first byte, as our vehicles do.
"""

import os

import pytest  # pytest itself imports no pymavlink

os.environ.setdefault("MAVLINK20", "1")

pytest_plugins = ["firmware_sitl.testing"]


# Under pytest-xdist (`tools/test.sh`: -n 2 --dist loadgroup) these files run one after the
# other on one worker, and first: tests whose outcome needs the wall clock to keep up (the
# companion's setpoint stream against the vehicle's 3 s GUIDED timeout, 1x streaming at 50 Hz,
# heartbeat gaps under fuzzing, tracking RMS at 1.5x) and the multi-process loads that would
# starve them (the soak's ten vehicles, the signing, crash and demo stacks, the energy bench).
# Every other file runs whole on whichever worker is free (its module fixtures once).
WALL_CLOCK_FILES = frozenset({
    "tests/browser/test_gcs_flight.py",
    "tests/integration/test_bench_energy.py",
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
