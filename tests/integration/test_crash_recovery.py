"""Crash recovery with real processes: SITL, companion and GCS each a process on loopback, each
killed with SIGKILL (kill -9) mid-mission or under write load, then restarted on its state dir.

The scenarios live in ecoswarm.reliability.crash (the bench section tabulates the same facts);
here they are asserted. Order: companion kill at 8 m/s (the vehicle brakes along its path,
holds, LOITER), GCS kill (from the air; the companion's RTL lands it), GCS kills under write
load. Plus the .tlog reader on torn files and recovery, without processes (the schema
migrations: tests/unit/test_db_migrations.py; the same kill under writes on a shared
PostgreSQL: tests/integration/test_gcs_postgres.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm.reliability.crash import (
    ALT_LOSS_GOAL_M,
    DRIFT_GOAL_M,
    FLYBACK_GOAL_M,
    HOLD_GOAL_M,
    STOP_MARGIN_M,
    kill_companion,
    kill_gcs,
    kill_gcs_writing,
)
from ecoswarm.reliability.stack import Observer, Stack
from gcs.db.recovery import recover
from gcs.db.session import init_db, make_engine
from gcs.tlog import iter_tlog, read_track, scan_tlog, write_frame

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Stack, Observer]]:
    with Stack(tmp_path_factory.mktemp("crash"), speedup=5.0) as s:
        obs = Observer(s.sitl_url, position_hz=25.0)
        try:
            yield s, obs
        finally:
            obs.close()


def test_companion_killed_at_8_m_s_vehicle_brakes_holds_loiters_and_nothing_resumes(stack,
                                                                                   ) -> None:
    s, obs = stack
    k = kill_companion(s, obs, speed_m_s=8.0)
    stop = k.stop
    assert stop.speed_at_kill_m_s >= 8.0, stop
    # braked to a stop along its path within its braking distance, no fly-back, then held
    assert stop.braking_m - 3.0 < stop.stop_m <= stop.braking_m + STOP_MARGIN_M, stop
    assert stop.flyback_m <= FLYBACK_GOAL_M and stop.hold_m <= HOLD_GOAL_M, stop
    assert stop.cross_m < 1.0, stop
    v = k.vehicle
    assert v.failsafe_mode == "LOITER", v  # GUIDED stream stale -> LOITER, nothing else
    assert v.modes[:2] == ("GUIDED", "LOITER") and not v.disarmed_in_air
    assert v.time_to_failsafe_vehicle_s is not None and v.time_to_failsafe_vehicle_s < 6.0
    assert v.max_drift_m is not None and v.max_drift_m < DRIFT_GOAL_M
    assert v.alt_loss_m is not None and v.alt_loss_m < ALT_LOSS_GOAL_M
    assert k.gcs_state_while_dead == "lost" and "companion" in k.gcs_message_while_dead
    assert k.record_state == "failed" and "restarted while flying" in k.record_reason
    assert k.record_last_event == f"failed: {k.record_reason}"  # the restart is an event
    assert k.restart_start_status == 409  # a failed record cannot be started again
    assert k.mode_before_restart == k.mode_after_restart == "LOITER"  # nothing taken over
    assert k.gcs_row_state == k.audit_last_state == "failed"


def test_gcs_killed_mid_mission_companion_returns_home_and_db_recovers(stack) -> None:
    s, obs = stack
    k = kill_gcs(s, obs)
    v = k.vehicle
    assert v.failsafe_mode == "RTL" and not v.disarmed_in_air, v  # gcs_loss_action=rtl
    assert not v.final_armed and v.final_offset_m < 5.0  # landed and disarmed at home
    assert k.companion_state == "aborted" and "GCS" in k.companion_reason
    assert (k.integrity, k.journal_mode) == ("ok", "wal")
    assert k.rows_missing == {"missions": 0, "audit": 0, "flights": 0}
    assert k.flight_end_reason.startswith("interrupted")
    assert k.flight_frames_db == k.flight_frames_file > 100
    assert k.flight_end_matches_last_frame
    assert k.track_points > 20 and k.reconnected
    assert k.mission_row_state == "interrupted"  # no run survives a restart: says so
    assert k.tlog_gap_s >= 0.0


def test_gcs_killed_while_writing_keeps_every_acknowledged_write(stack) -> None:
    s, _ = stack
    # one kill at a random moment of the load (each kill and GCS restart is ~20 s); the bench
    # (`ecoswarm bench reliability`) repeats it 10 times
    w = kill_gcs_writing(s, 0)
    assert w.acked_creates > 0 and w.ws_messages > 0, w  # load before the kill
    assert (w.integrity, w.journal_mode) == ("ok", "wal"), w
    assert w.lost_creates == 0 and w.lost_updates == 0, w
    assert w.half_missions == 0, w
    assert w.writer_rows_found >= w.acked_creates, w
    engine = make_engine(f"sqlite:///{s.gcs_dir / 'gcs.sqlite3'}")
    try:
        with engine.connect() as conn:  # what every GCS connection runs with
            assert conn.exec_driver_sql("PRAGMA synchronous").scalar() >= 1  # NORMAL or FULL
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    finally:
        engine.dispose()


# -- without processes ---------------------------------------------------------------------------
def _tlog(n: int) -> bytes:
    import io

    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    f = io.BytesIO()
    for i in range(n):
        msg = M.MAVLink_global_position_int_message(i * 100, 444181630, 260865550, 80000,
                                                    5000 + i, 0, 0, 0, 0)
        write_frame(f, msg.pack(mav), 1.7e9 + i * 0.1)
    return f.getvalue()


def test_torn_tlog_is_read_up_to_the_tear() -> None:
    data = _tlog(30)
    whole = scan_tlog(data)
    assert (whole.frames, whole.torn_bytes) == (30, 0)
    last_start = len(_tlog(29))
    for cut in range(last_start + 1, len(data)):  # every way the last record can be torn
        torn = data[:cut]
        ext = scan_tlog(torn)
        assert (ext.frames, ext.torn_bytes) == (29, cut - last_start)
        assert ext.last_t_s == pytest.approx(1.7e9 + 28 * 0.1)
        assert len(list(iter_tlog(torn))) == 29
        assert len(read_track(torn, 1)) == 29
    garbage = data[:100] + b"\x00\xfd\x07" + data[100:]  # a corrupt middle: resync, no crash
    assert 28 <= len(list(iter_tlog(garbage))) <= 30


def test_recorder_flushes_so_a_kill_loses_at_most_the_flush_period(tmp_path: Path) -> None:
    """Frames older than FLUSH_PERIOD_S are in the file (another reader sees them) while the
    recorder still holds it open: what a SIGKILL at that moment would leave."""
    import time

    from gcs.recorder import FlightRecorder
    from gcs.telemetry.hub import TelemetryHub
    from gcs.telemetry.state import VehicleState
    from gcs.tlog import FLUSH_PERIOD_S

    engine = make_engine(f"sqlite:///{tmp_path / 'gcs.sqlite3'}")
    try:
        rec = FlightRecorder(TelemetryHub([]), tmp_path / "tlogs", init_db(engine, "admin"))
        state = VehicleState(1, "test")
        rec.on_state(state, "armed")
        frames = _tlog_frames(40)
        for raw in frames[:20]:
            rec.on_frame(1, raw, True)
        time.sleep(FLUSH_PERIOD_S * 1.5)
        rec.on_frame(1, frames[20], True)  # the first frame after the period flushes
        path = next((tmp_path / "tlogs").glob("*.tlog"))
        assert scan_tlog(path.read_bytes()).frames == 21
        rec.close_all()
        assert scan_tlog(path.read_bytes()).frames == 21
    finally:
        engine.dispose()


def _tlog_frames(n: int) -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    return [M.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3).pack(mav) for _ in range(n)]


def test_recovery_adopts_a_tlog_the_dead_gcs_never_registered(tmp_path: Path) -> None:
    from gcs.db.models import Flight

    tlogs = tmp_path / "tlogs"
    tlogs.mkdir()
    data = _tlog(12)
    (tlogs / "20260101T000000_sys3.tlog").write_bytes(data[:-5])  # and torn
    (tlogs / "notes.txt").write_text("not a log")
    engine = make_engine(f"sqlite:///{tmp_path / 'gcs.sqlite3'}")
    try:
        sessions = init_db(engine, "admin")
        first = recover(sessions, tlogs)
        assert len(first.flights_closed) == 1
        with sessions() as s:
            row = s.get(Flight, first.flights_closed[0])
            assert (row.sysid, row.frames) == (3, 11)
            assert row.end_reason.startswith("interrupted: the GCS stopped before registering")
            assert f"({len(data) - 5 - len(_tlog(11))} torn bytes ignored)" in row.end_reason
            assert row.started_at.timestamp() == pytest.approx(1.7e9)  # SQLite: naive UTC
        assert recover(sessions, tlogs).flights_closed == ()  # adopted once
    finally:
        engine.dispose()


def test_mission_store_drops_a_cut_write_and_fails_what_was_flying(tmp_path: Path) -> None:
    import json

    from companion.mission_store import MissionStore

    store = MissionStore(tmp_path)
    flying = store.create("a", {"name": "a"}, ())
    store.update(flying.id, state="flying", phase="tracking")
    done = store.create("b", {"name": "b"}, ())
    store.update(done.id, state="done")
    (tmp_path / f"{done.id}x.tmp").write_text('{"id": "cut sh')  # killed mid-write
    (tmp_path / "torn.json").write_text('{"id": "torn", "na')
    again = MissionStore(tmp_path)
    assert not list(tmp_path.glob("*.tmp"))
    assert {r.id: r.state for r in again.all()} == {flying.id: "failed", done.id: "done"}
    rec = json.loads((tmp_path / f"{flying.id}.json").read_text())  # persisted, not only held
    assert rec["state"] == "failed" and rec["previous_state"] == "flying"
    assert rec["events"][-1] == f"failed: {rec['reason']}"  # the restart is one of its events
    assert "companion restarted while flying (phase tracking)" in rec["events"][-1]
    assert again.get(done.id).events == ()  # a finished mission is left as it was
    assert MissionStore(tmp_path).get(flying.id).events == again.get(flying.id).events  # once
