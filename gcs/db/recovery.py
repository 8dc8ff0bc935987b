"""Start-up recovery: what a GCS that died (kill -9, power cut) left half-done is closed.

- A flight still open (``ended_at`` NULL: its recorder died with it) is closed as
  interrupted: ``ended_at`` = the time of the last complete frame in its .tlog (UNIX time of
  the record), ``frames`` = complete records in the file, a torn last record ignored.
- A .tlog in the log directory that no flight row names (the GCS died between opening the
  file and committing its row) gets a row, closed the same way: nothing recorded is lost.
- A mission the GCS was executing (uploading, running, paused, returning, lost) is marked
  ``interrupted`` with an audit entry: the new process holds no run for it, and the companion
  or the vehicles went on under their own rules (GCS-loss action, failsafes). Nothing resumes.

Several GCS processes may share one database (PostgreSQL): each recovers only its own rows,
the flights it recorded and the missions it ran (``recorded_by`` / ``run_by`` = its ``gcs_id``,
gcs.db.ownership; rows from before revision 0002 have none and count as its own), so a GCS
starting never closes the flights or interrupts the missions of another one still running.

Blocking (database, file reads): run it in a worker thread from async code.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gcs.db.models import AuditEntry, Flight, Mission
from gcs.db.ownership import ACTIVE_MISSION_STATES, owned_by
from gcs.tlog import scan_tlog


@dataclass(frozen=True, slots=True)
class Recovery:
    """What start-up recovery changed: flight ids closed (adopted ones included), mission ids
    marked interrupted."""

    flights_closed: tuple[int, ...]
    missions_interrupted: tuple[int, ...]


def _close(row: Flight, why: str, adopted: bool = False) -> None:
    try:
        extent = scan_tlog(Path(row.path).read_bytes())
    except OSError as exc:
        row.ended_at, row.frames = row.started_at, 0
        row.end_reason = f"interrupted: tlog unreadable ({exc.strerror or exc})"[:128]
        return
    row.frames = extent.frames
    if adopted and extent.first_t_s is not None:
        row.started_at = datetime.fromtimestamp(extent.first_t_s, UTC)
    row.ended_at = (datetime.fromtimestamp(extent.last_t_s, UTC)
                    if extent.last_t_s is not None else row.started_at)
    row.end_reason = (f"interrupted: {why}" + (f" ({extent.torn_bytes} torn bytes ignored)"
                                               if extent.torn_bytes else ""))[:128]


def close_open_flights(s: Session, tlog_dir: Path | None = None,
                       owner: str | None = None) -> list[int]:
    rows = list(s.scalars(select(Flight).where(Flight.ended_at.is_(None),
                                               owned_by(Flight.recorded_by, owner))
                          .with_for_update()))
    for row in rows:
        _close(row, "the GCS stopped while recording")
    if tlog_dir is not None and tlog_dir.is_dir():
        known = {Path(p).resolve() for p in s.scalars(select(Flight.path))}
        for path in sorted(tlog_dir.glob("*_sys*.tlog")):
            sysid = path.stem.rpartition("_sys")[2].partition("-")[0]  # <t>_sys<N>[-<k>]
            if path.resolve() in known or not sysid.isdigit():
                continue
            row = Flight(sysid=int(sysid), path=str(path), recorded_by=owner,
                         started_at=datetime.fromtimestamp(path.stat().st_mtime, UTC))
            _close(row, "the GCS stopped before registering this log", adopted=True)
            s.add(row)
            rows.append(row)
    s.flush()
    return [row.id for row in rows]


def interrupt_missions(s: Session, owner: str | None = None) -> list[int]:
    ids = []
    for row in s.scalars(select(Mission).where(Mission.state.in_(ACTIVE_MISSION_STATES),
                                               owned_by(Mission.run_by, owner))
                         .order_by(Mission.id).with_for_update()):
        s.add(AuditEntry(username="gcs", action="mission.interrupted", target=f"mission {row.id}",
                         detail={"previous_state": row.state}, outcome="interrupted",
                         message=f"the GCS restarted while the mission was {row.state}; the "
                                 "companion and vehicles went on under their own rules "
                                 "(GCS-loss action, failsafes); not resumed"))
        row.state = "interrupted"
        ids.append(row.id)
    return ids


def recover(sessions: sessionmaker[Session], tlog_dir: Path | None = None,
            owner: str | None = None) -> Recovery:
    """Close the open flights of ``owner`` (and adopt unregistered logs in ``tlog_dir``),
    interrupt its active missions; one transaction. ``owner`` None: rows that name no GCS."""
    with sessions() as s:
        flights = close_open_flights(s, tlog_dir, owner)
        missions = interrupt_missions(s, owner)
        s.commit()
    return Recovery(tuple(flights), tuple(missions))
