"""Flight-log bounds: rotation by size, retention by age and total size (oldest closed first,
never an open log), unique file names, a flight closed when its vehicle goes silent. The real
hub, link parser, recorder and SQLite database; frames fed as a link reads them."""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from sqlalchemy import select

from gcs.db.models import AuditEntry, Flight
from gcs.db.session import init_db, make_engine
from gcs.recorder import FlightRecorder
from gcs.telemetry.hub import TelemetryHub
from gcs.telemetry.link import MavLink
from gcs.tlog import scan_tlog
from gcs.tlog_retention import LogFile, TlogLimits, select_expired

pytestmark = pytest.mark.unit
NO_LIMIT = TlogLimits(10**9, None, None, 60.0)


def heartbeat(mav: M.MAVLink, armed: bool) -> bytes:
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, flags, 3,
                                M.MAV_STATE_ACTIVE).pack(mav)


def position(mav: M.MAVLink, k: int) -> bytes:
    return mav.global_position_int_encode(100 * k, 444_000_000 + k, 260_000_000, 90_000,
                                          10_000, 0, 0, 0, 0).pack(mav)


class Bench:
    """A hub with one parsing link, the recorder on its hooks, a SQLite database."""

    def __init__(self, tmp: Path, limits: TlogLimits) -> None:
        self.engine = make_engine(f"sqlite:///{tmp / 'gcs.sqlite3'}")
        self.sessions = init_db(self.engine, "admin")
        self.hub = TelemetryHub([], request_rate_hz=0)
        self.link = MavLink("udpin:127.0.0.1:9", 255, 190, self.hub._on_message,
                            self.hub._on_frame)
        self.dir = tmp / "tlogs"
        self.rec = FlightRecorder(self.hub, self.dir, self.sessions, limits)
        self.mavs = {s: M.MAVLink(None, srcSystem=s, srcComponent=1) for s in range(1, 11)}

    def feed(self, sysid: int, raw_of) -> None:  # noqa: ANN001
        self.link.feed(raw_of(self.mavs[sysid]))

    def flights(self) -> list[Flight]:
        with self.sessions() as s:
            return list(s.scalars(select(Flight).order_by(Flight.id)))

    def disk_bytes(self) -> int:
        for entry in self.rec.open.values():  # what the buffers hold counts: on disk soon
            entry.file.flush()
        return sum(p.stat().st_size for p in self.dir.glob("*.tlog"))

    def close(self) -> None:
        self.rec.close_all()
        self.engine.dispose()


def open_tlogs(directory: Path) -> list[str]:
    """The files of ``directory`` this process has open (/proc/self/fd)."""
    out = []
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith(str(directory)):
            out.append(target)
    return out


def test_select_expired_keeps_room_for_the_open_logs_oldest_first() -> None:
    now = 1e9
    closed = [LogFile(Path(f"/t/{k}.tlog"), 100, now - 100 + k) for k in range(8)]
    limits = TlogLimits(150, 700, 500.0, 60.0)
    out, short = select_expired(closed, 2, limits, now)
    # room for closed logs: 700 - 2 open x 150 = 400 B of the 800 B; oldest first
    assert [e.path.name for e in out] == ["0.tlog", "1.tlog", "2.tlog", "3.tlog"]
    assert {e.reason for e in out} == {"total size"} and not short
    old = [LogFile(f.path, f.size_bytes, f.mtime_s - 600) for f in closed]  # past 500 s
    out, _ = select_expired(old[:6] + closed[6:], 2, limits, now)
    assert [e.reason for e in out] == ["age"] * 6 and len(out) == 6  # 200 B left: in budget
    out, short = select_expired(closed, 2, TlogLimits(500, 700, None, 60.0), now)
    assert short and len(out) == 8  # 2 x 500 > 700: every closed log goes, and it says so
    assert select_expired(closed, 2, TlogLimits(150, None, None, 60.0), now) == ([], False)


def test_rotation_splits_a_flight_into_files_under_the_size_and_loses_no_frame(
        tmp_path: Path) -> None:
    b = Bench(tmp_path, TlogLimits(1000, None, None, 60.0))
    try:
        b.feed(3, lambda m: heartbeat(m, True))
        for k in range(200):
            b.feed(3, lambda m, k=k: position(m, k))
        b.feed(3, lambda m: heartbeat(m, False))
        b.rec.wait_idle()
        rows = b.flights()
        assert len(rows) >= 8 and all(r.ended_at is not None for r in rows)
        sizes = [Path(r.path).stat().st_size for r in rows]
        assert max(sizes) <= 1000 and len(set(r.path for r in rows)) == len(rows)
        for r, nxt in zip(rows, rows[1:], strict=False):  # each part names the next one
            assert r.end_reason == f"rotated: continues in {Path(nxt.path).name}"
        assert rows[-1].end_reason == "disarmed"
        frames = [scan_tlog(Path(r.path).read_bytes()).frames for r in rows]
        # 200 positions and the disarming HEARTBEAT; the arming one precedes the flight
        assert frames == [r.frames for r in rows] and sum(frames) == 201
        assert b.rec.usage().bytes == b.disk_bytes()
    finally:
        b.close()


def test_retention_holds_the_total_under_budget_oldest_closed_first(tmp_path: Path) -> None:
    limits = TlogLimits(3000, 12_000, None, 60.0)  # 2 open x 3000 reserved: 6000 for closed
    b = Bench(tmp_path, limits)
    try:
        for sysid in (1, 2):
            b.feed(sysid, lambda m: heartbeat(m, True))
        peak = 0
        for k in range(1500):
            for sysid in (1, 2):
                b.feed(sysid, lambda m, k=k: position(m, k))
            if k % 50 == 0:
                b.rec.wait_idle()
                peak = max(peak, b.disk_bytes())
        b.rec.wait_idle()
        usage = b.rec.usage()
        assert usage.deleted_files > 0 and usage.budget_short == 0
        assert usage.peak_bytes <= 12_000 and peak <= 12_000, (usage, peak)
        assert usage.bytes == b.disk_bytes() <= 12_000
        rows = b.flights()  # deleted logs took their rows with them; the open ones are there
        assert {r.path for r in rows} == {str(p) for p in b.dir.glob("*.tlog")}
        assert [r for r in rows if r.ended_at is None] and len(open_tlogs(b.dir)) == 2
        with b.sessions() as s:
            audits = list(s.scalars(select(AuditEntry).where(
                AuditEntry.action == "flights.retention")))
        assert sum(len(a.detail["files"]) for a in audits) == usage.deleted_files
        assert all(a.detail["reasons"] == ["total size"] for a in audits)
    finally:
        b.close()
    assert open_tlogs(b.dir) == []


def test_old_closed_logs_go_at_start_and_a_name_in_use_is_never_reused(tmp_path: Path) -> None:
    tlogs = tmp_path / "tlogs"
    tlogs.mkdir()
    old, recent = tlogs / "20200101T000000_sys1.tlog", tlogs / "20200102T000000_sys1.tlog"
    old.write_bytes(b"x" * 100)
    recent.write_bytes(b"y" * 100)
    os.utime(old, (time.time() - 40 * 86400,) * 2)

    async def run() -> None:
        b = Bench(tmp_path, TlogLimits(10**6, None, 30 * 86400.0, 60.0))
        try:
            await b.rec.start()
            b.rec.wait_idle()
            assert not old.exists() and recent.exists()
            # two flights of one vehicle in the same second, the first name already taken
            stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
            taken = tlogs / f"{stamp}_sys4.tlog"
            taken.write_bytes(b"someone else's")
            for armed in (True, False, True, False):
                b.feed(4, lambda m, a=armed: heartbeat(m, a))
            b.rec.wait_idle()
            names = [Path(r.path).name for r in b.flights()]
            assert len(names) == 2 and len(set(names)) == 2 and taken.name not in names
            assert taken.read_bytes() == b"someone else's"
        finally:
            b.close()

    asyncio.run(run())


def test_a_silent_vehicle_closes_its_flight_and_a_new_one_opens_when_it_returns(
        tmp_path: Path) -> None:
    async def run() -> None:
        b = Bench(tmp_path, TlogLimits(10**6, None, None, 0.4))
        try:
            await b.rec.start()
            b.feed(5, lambda m: heartbeat(m, True))
            b.feed(5, lambda m: position(m, 1))
            assert len(open_tlogs(b.dir)) == 1
            deadline = time.monotonic() + 30
            while b.rec.open and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            b.rec.wait_idle()
            (row,) = b.flights()
            # the arming HEARTBEAT itself comes before the flight opens: the position only
            assert row.end_reason.startswith("vehicle silent for") and row.frames == 1
            assert open_tlogs(b.dir) == []
            b.feed(5, lambda m: position(m, 2))  # heard again: waits for a HEARTBEAT
            assert not b.rec.open
            b.feed(5, lambda m: heartbeat(m, True))  # still armed: the flight goes on
            assert 5 in b.rec.open
        finally:
            b.close()
        rows = b.flights()
        assert len(rows) == 2 and rows[1].end_reason == "gcs stopped"

    asyncio.run(run())


def test_a_log_that_cannot_be_created_is_said_not_raised_and_tried_again(
        tmp_path: Path) -> None:
    b = Bench(tmp_path, NO_LIMIT)
    try:
        b.dir.write_text("a file where the log directory should be")
        b.feed(6, lambda m: heartbeat(m, True))  # the link goes on: nothing raised into it
        assert not b.rec.open and "open" in (b.rec.usage().last_error or "")
        assert 6 in b.hub.vehicles and b.hub.vehicles[6].armed
        b.dir.unlink()
        b.feed(6, lambda m: heartbeat(m, True))  # the next HEARTBEAT, still armed
        assert 6 in b.rec.open and b.rec.open[6].path.parent == b.dir
    finally:
        b.close()
