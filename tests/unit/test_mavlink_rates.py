"""Stream rates: defaults, SET_MESSAGE_INTERVAL semantics, REQUEST_DATA_STREAM groups."""

from __future__ import annotations

import pytest

from firmware_sitl.mavlink import rates as R
from firmware_sitl.mavlink.telemetry import STREAMABLE

pytestmark = pytest.mark.unit


def due_count(table: R.RateTable, msg_id: int, seconds: float, tick: float = 0.02) -> int:
    n, t = 0, 100.0
    while t < 100.0 + seconds - 1e-9:
        t += tick
        n += table.due(t).count(msg_id)
    return n


def test_defaults_stream_at_their_rates() -> None:
    table = R.RateTable(STREAMABLE)
    assert due_count(table, R.HEARTBEAT, 10.0) == 10
    table = R.RateTable(STREAMABLE)
    assert due_count(table, R.ATTITUDE, 10.0) == 100


def test_set_interval_none_default_zero_stop_and_cap() -> None:
    table = R.RateTable(STREAMABLE)
    table.set_interval(R.ATTITUDE, 0.025, 100.0)
    assert 39 <= due_count(table, R.ATTITUDE, 1.0) <= 41
    table.set_interval(R.ATTITUDE, 0.0, 100.0)
    assert table.interval_s(R.ATTITUDE) is None and due_count(table, R.ATTITUDE, 1.0) == 0
    table.set_interval(R.ATTITUDE, None, 100.0)
    assert table.interval_s(R.ATTITUDE) == pytest.approx(0.1)
    table.set_interval(R.ATTITUDE, 0.001, 100.0)  # 1 kHz asked: 50 Hz, one per 20 ms tick
    assert table.interval_s(R.ATTITUDE) == pytest.approx(1 / R.MAX_RATE_HZ)


def test_request_data_stream_groups() -> None:
    table = R.RateTable(STREAMABLE)
    assert table.set_stream(0, 0, False, 100.0)  # ALL off
    assert all(table.interval_s(m) is None for m in R.STREAM_GROUPS[0])
    assert table.interval_s(R.HEARTBEAT) == 1.0  # the heartbeat is not a stream
    assert table.set_stream(10, 4, True, 100.0)  # EXTRA1: ATTITUDE at 4 Hz
    assert table.interval_s(R.ATTITUDE) == pytest.approx(0.25)
    assert not table.set_stream(99, 4, True, 100.0)


def test_streams_share_instants() -> None:
    """Aligned to a common grid, the 10, 5, 2 and 1 Hz streams fall on the same ticks."""
    table = R.RateTable(STREAMABLE)
    instants = set()
    t = 100.0
    for _ in range(500):
        t += 0.02
        if table.due(t):
            instants.add(round(t, 3))
    assert len(instants) <= 10 * 10 + 1  # 10 s: no more snapshot instants than the 10 Hz one
