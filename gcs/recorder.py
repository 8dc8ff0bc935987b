"""The flight recorder: one .tlog per flight and vehicle (gcs.tlog's format), within bounds.

- A flight opens when its vehicle arms (or, armed, is heard again after a silence) and closes
  when it disarms, when it has been silent for ``silence_timeout_s`` (it vanished while armed:
  ``end_reason`` "vehicle silent …"), or when the GCS stops.
- File names are ``<UTC start>_sys<N>.tlog``, created exclusively (O_EXCL): a second file of
  the same vehicle in the same second is ``…_sys<N>-2.tlog``, and so on; nothing is ever
  appended to another flight's file.
- A file reaching ``max_file_bytes`` is closed ("rotated: continues in <name>") and the flight
  goes on in a new file, a new row of ``flights``.
- Retention (gcs.tlog_retention) before every new file, at start and every
  RETENTION_PERIOD_S: closed logs past ``max_age_s``, then the oldest closed ones beyond the
  budget, are deleted with their rows, one audit entry per pass ("flights.retention"). It runs
  on the recorder's own index of the directory (listed once at start, then kept as files
  open and close), before the new file is opened: the bound holds at every frame, not only
  once a background pass catches up.
- ``usage()``: bytes, files, open logs and the largest total seen (``GET /flights/storage``).

Everything but the slow work runs on the event loop (the hub's hooks): frames go into a 256 KiB
buffer, flushed to the OS at least every FLUSH_PERIOD_S; files are created there (O_EXCL) and
expired ones unlinked there (metadata operations, as the buffered writes are). Closing a file
(flush, fsync) and the database writes run in one worker thread of the recorder's own, in the
order they were asked for (a flight's row exists before it is closed or deleted).
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO

from sqlalchemy import delete, select
from sqlalchemy.orm import Session, sessionmaker

from gcs.db.models import AuditEntry, Flight
from gcs.telemetry.hub import TelemetryHub
from gcs.telemetry.state import VehicleState
from gcs.tlog import FLUSH_PERIOD_S, STAMP
from gcs.tlog_retention import LogFile, TlogLimits, list_logs, select_expired

log = logging.getLogger(__name__)
BUFFER_BYTES = 256 * 1024
RETENTION_PERIOD_S = 60.0  # age-based deletion runs at least this often (wall seconds)
DEFAULT_LIMITS = TlogLimits(16_000_000, 2_000_000_000, 30 * 86400.0, 60.0)


@dataclass
class OpenLog:
    """A log being written (a live handle, mutable by design)."""

    sysid: int
    path: Path
    file: BinaryIO
    frames: int = 0
    size_bytes: int = 0
    flushed_s: float = 0.0  # time.monotonic() of its last flush


@dataclass(frozen=True, slots=True)
class TlogUsage:
    bytes: int  # every log in the directory, as written (buffered bytes included)
    peak_bytes: int  # the largest ``bytes`` since this recorder started
    files: int
    open_files: int
    budget_bytes: int | None
    deleted_files: int  # by retention since start
    budget_short: int  # passes where the open logs alone could exceed the budget
    last_error: str | None  # the last file or database error of the worker, if any


class FlightRecorder:
    def __init__(self, hub: TelemetryHub, directory: Path, sessions: sessionmaker[Session],
                 limits: TlogLimits = DEFAULT_LIMITS, owner: str | None = None) -> None:
        self.dir, self.sessions, self.limits, self.hub = directory, sessions, limits, hub
        self.owner = owner  # this GCS's gcs_id: the flights' recorded_by (gcs.db.ownership)
        self.open: dict[int, OpenLog] = {}
        self._closed: dict[Path, LogFile] = {}  # closed logs on disk, oldest first
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="tlog")
        self._bytes = self._peak = self._deleted = self._short = 0
        self._last_error: str | None = None
        self._task: asyncio.Task | None = None
        hub.frame_hooks.append(self.on_frame)
        hub.state_hooks.append(self.on_state)

    # -- lifecycle ----
    async def start(self) -> None:
        """List the directory (in a thread), a first retention pass, the silence and age
        watchdog (a task on the running loop)."""
        listed = await asyncio.to_thread(list_logs, self.dir)
        open_paths = {e.path for e in self.open.values()}
        for f in listed:
            if f.path not in self._closed and f.path not in open_paths:
                self._closed[f.path] = f
                self._add_bytes(f.size_bytes)
        self._closed = dict(sorted(self._closed.items(), key=lambda kv: (kv[1].mtime_s, kv[0])))
        self.enforce_retention()
        self._task = asyncio.get_running_loop().create_task(self._watch())

    def close_all(self) -> None:
        """Close every open flight ("gcs stopped") once the queued work is done; blocking."""
        if self._task is not None:
            self._task.cancel()
        self._pool.shutdown(wait=True)
        for sysid in list(self.open):
            entry = self.open.pop(sysid)
            self._finish(entry, "gcs stopped")
            self._closed[entry.path] = LogFile(entry.path, entry.size_bytes, time.time())

    async def _watch(self) -> None:
        period_s = min(1.0, self.limits.silence_timeout_s / 4)
        next_retention = time.monotonic() + RETENTION_PERIOD_S
        while True:
            await asyncio.sleep(period_s)
            now = time.monotonic()
            try:
                for sysid in list(self.open):
                    state = self.hub.vehicles.get(sysid)
                    silent_s = now - state.last_seen if state is not None else 0.0
                    if silent_s > self.limits.silence_timeout_s:
                        self._close(sysid, f"vehicle silent for {silent_s:.1f} s while armed")
                if now >= next_retention:
                    next_retention = now + RETENTION_PERIOD_S
                    self.enforce_retention()
            except OSError as exc:  # e.g. the directory unwritable: said, and tried again
                self._last_error = f"watchdog: {exc}"
                log.warning("flight recorder watchdog: %s", exc)

    # -- hub hooks (event loop) ----
    def on_frame(self, sysid: int, raw: bytes, incoming: bool) -> None:
        entry = self.open.get(sysid)
        if entry is None:
            return
        n = STAMP.size + len(raw)
        if entry.size_bytes and entry.size_bytes + n > self.limits.max_file_bytes:
            try:
                entry = self._rotate(entry)
            except OSError as exc:
                self._failed("rotate", exc)
                return
        entry.file.write(STAMP.pack(int(time.time() * 1e6)) + raw)
        entry.frames += 1
        entry.size_bytes += n
        self._add_bytes(n)
        now = time.monotonic()
        if now - entry.flushed_s >= FLUSH_PERIOD_S:
            entry.file.flush()  # into the OS page cache: survives a kill of this process
            entry.flushed_s = now

    def on_state(self, state: VehicleState, event: str) -> None:
        """``armed``/``disarmed`` transitions, and each ``heartbeat`` (an armed vehicle heard
        again after its flight was closed for silence opens a new one)."""
        if state.sysid not in self.open and (event == "armed"
                                             or (event == "heartbeat" and state.armed)):
            try:
                self._open(state.sysid)
            except OSError as exc:  # tried again at the vehicle's next HEARTBEAT
                self._failed("open", exc)
        elif event == "disarmed" and state.sysid in self.open:
            self._close(state.sysid, "disarmed")

    def flush(self, path: str) -> None:
        """Make what an open log holds so far readable (the download and replay routes)."""
        for entry in list(self.open.values()):  # called from the threadpool
            if str(entry.path) == path:
                entry.file.flush()

    def wait_idle(self) -> None:
        """Block until the work queued so far (closes, rows, deletions) is done."""
        self._pool.submit(lambda: None).result()

    def usage(self) -> TlogUsage:
        return TlogUsage(self._bytes, self._peak, len(self._closed) + len(self.open),
                         len(self.open), self.limits.max_total_bytes, self._deleted,
                         self._short, self._last_error)

    # -- files (event loop) ----
    def _add_bytes(self, n: int) -> None:
        self._bytes += n
        self._peak = max(self._peak, self._bytes)

    def _new_file(self, sysid: int, after: OpenLog | None = None) -> OpenLog:
        """Open the vehicle's next log; ``after``: the log it continues (rotation), closed in
        the same worker step that registers the new one."""
        self.enforce_retention(opening=1)  # room for the new file first
        self.dir.mkdir(parents=True, exist_ok=True)
        stem = f"{datetime.now(UTC).strftime('%Y%m%dT%H%M%S')}_sys{sysid}"
        for k in range(1, 10_000):
            path = self.dir / (f"{stem}.tlog" if k == 1 else f"{stem}-{k}.tlog")
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                continue
            entry = OpenLog(sysid, path, os.fdopen(fd, "wb", buffering=BUFFER_BYTES))
            if after is None:
                self._in_thread(self._create_row, sysid, path)
            else:
                self._in_thread(self._rotated, after, path)
            return entry
        raise FileExistsError(f"{stem}: 9999 logs of this vehicle in one second")

    def _open(self, sysid: int) -> None:
        self.open[sysid] = self._new_file(sysid)

    def _rotate(self, entry: OpenLog) -> OpenLog:
        del self.open[entry.sysid]
        self._closed[entry.path] = LogFile(entry.path, entry.size_bytes, time.time())
        try:
            new = self.open[entry.sysid] = self._new_file(entry.sysid, after=entry)
        except OSError as exc:
            self._in_thread(self._finish, entry, f"rotated, but the next file failed: {exc}")
            raise
        return new

    def _failed(self, what: str, exc: OSError) -> None:
        """A log that cannot be created (disk full, directory gone): said, not raised into
        the link that carried the frame; the vehicle's next HEARTBEAT tries again."""
        self._last_error = f"{what}: {exc}"
        log.warning("flight recorder: cannot %s a log: %s", what, exc)

    def _close(self, sysid: int, reason: str) -> None:
        entry = self.open.pop(sysid)
        self._closed[entry.path] = LogFile(entry.path, entry.size_bytes, time.time())
        self._in_thread(self._finish, entry, reason)

    def enforce_retention(self, opening: int = 0) -> None:
        """Delete what the limits say must go, with ``opening`` more logs about to open
        (module docstring); their rows and an audit entry follow in the worker."""
        n_open = len(self.open) + opening
        expired, short = select_expired(list(self._closed.values()), n_open, self.limits,
                                        time.time())
        removed: list[tuple[str, int, str]] = []
        for e in expired:
            del self._closed[e.path]
            self._bytes -= e.size_bytes
            try:
                e.path.unlink()
            except FileNotFoundError:
                continue
            except OSError as exc:
                self._last_error = f"{e.path.name}: {exc.strerror or exc}"
                continue
            removed.append((str(e.path), e.size_bytes, e.reason))
        self._deleted += len(removed)
        self._short += short
        if short:
            log.warning("tlog budget %s bytes cannot hold %d open logs of up to %d bytes",
                        self.limits.max_total_bytes, n_open, self.limits.max_file_bytes)
        if removed:
            self._in_thread(self._forget, removed)

    def _in_thread(self, fn, *args) -> None:  # noqa: ANN001
        def run() -> None:
            try:
                fn(*args)
            except Exception as exc:  # logged and shown in usage(); the next flights record
                self._last_error = f"{fn.__name__}: {exc}"
                log.exception("flight recorder: %s failed", fn.__name__)

        self._pool.submit(run)

    # -- worker thread ----
    def _create_row(self, sysid: int, path: Path) -> None:
        with self.sessions() as s:
            s.add(Flight(sysid=sysid, path=str(path), recorded_by=self.owner))
            s.commit()

    def _row(self, s: Session, path: Path) -> Flight | None:
        return s.scalars(select(Flight).where(Flight.path == str(path))).one_or_none()

    @staticmethod
    def _close_file(entry: OpenLog) -> None:
        try:
            entry.file.flush()
            os.fsync(entry.file.fileno())
        finally:
            entry.file.close()

    def _end_row(self, s: Session, entry: OpenLog, reason: str) -> None:
        row = self._row(s, entry.path)
        if row is not None:
            row.ended_at = datetime.now(UTC)
            row.frames = entry.frames
            row.end_reason = reason[:128]

    def _finish(self, entry: OpenLog, reason: str) -> None:
        try:
            self._close_file(entry)
        finally:
            with self.sessions() as s:
                self._end_row(s, entry, reason)
                s.commit()

    def _rotated(self, entry: OpenLog, new_path: Path) -> None:
        """The old part closed and the new one registered: one transaction."""
        try:
            self._close_file(entry)
        finally:
            with self.sessions() as s:
                self._end_row(s, entry, f"rotated: continues in {new_path.name}")
                s.add(Flight(sysid=entry.sysid, path=str(new_path), recorded_by=self.owner))
                s.commit()

    def _forget(self, removed: list[tuple[str, int, str]]) -> None:
        paths = [p for p, _, _ in removed]
        with self.sessions() as s:
            ids = list(s.scalars(select(Flight.id).where(Flight.path.in_(paths))))
            s.execute(delete(Flight).where(Flight.path.in_(paths)))
            reasons = sorted({r for _, _, r in removed})
            s.add(AuditEntry(
                username="gcs", action="flights.retention", target="tlogs",
                detail={"flights": ids, "files": [Path(p).name for p in paths],
                        "bytes": sum(n for _, n, _ in removed), "reasons": reasons},
                message=f"{len(paths)} flight logs deleted ({', '.join(reasons)} limit)"))
            s.commit()
