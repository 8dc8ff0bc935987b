"""Which GCS owns what, when several GCS processes share one database (PostgreSQL).

Each GCS has a name, ``gcs_id``: the ``gcs_id`` setting, else ``<host>-<8 hex>`` made once and
kept in ``<state_dir>/gcs_id``. Flights carry the GCS that recorded them (``recorded_by``) and
missions the GCS executing them (``run_by``): start-up recovery touches only its own rows
(gcs.db.recovery), and a mission one GCS executes cannot be started by another.

``claim_mission`` is one conditional UPDATE: on PostgreSQL two GCSs claiming at once serialise
on the row lock and the second re-reads the row (READ COMMITTED) and finds it taken; on
SQLite writes are serialised by the database lock. Blocking: from a worker thread.
"""

from __future__ import annotations

import os
import secrets
import socket
from pathlib import Path

from sqlalchemy import and_, not_, or_, update
from sqlalchemy.orm import Session, sessionmaker

from gcs.core.errors import Conflict, NotFound
from gcs.db.models import Mission

# states in which a mission is being executed by the GCS named in run_by (recovery
# interrupts these in its own missions after a crash)
ACTIVE_MISSION_STATES = ("uploading", "running", "paused", "returning", "lost")
ID_FILE = "gcs_id"


def gcs_id(state_dir: Path, configured: str = "") -> str:
    """This GCS's name in a shared database: ``configured``, else the one kept in
    ``state_dir/gcs_id`` (made on first use: host name and 8 random hex digits)."""
    if configured:
        return configured[:64]
    path = state_dir / ID_FILE
    try:
        name = path.read_text().strip()
    except FileNotFoundError:
        name = ""
    if name:
        return name[:64]
    name = f"{socket.gethostname()[:40]}-{secrets.token_hex(4)}"
    state_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(name + "\n")
    os.replace(tmp, path)
    return name


def claim_mission(sessions: sessionmaker[Session], mission_id: int, owner: str) -> str:
    """Mark the mission ``uploading`` by ``owner``; its state before. Conflict when another GCS
    executes it, NotFound when there is no such mission."""
    with sessions() as s:
        before = s.get(Mission, mission_id)
        if before is None:
            raise NotFound(f"no mission {mission_id}", field="id")
        previous = before.state
        taken = and_(Mission.state.in_(ACTIVE_MISSION_STATES), Mission.run_by.is_not(None),
                     Mission.run_by != owner)
        result = s.execute(update(Mission).where(Mission.id == mission_id, not_(taken))
                           .values(state="uploading", run_by=owner)
                           .execution_options(synchronize_session=False))
        if result.rowcount != 1:  # type: ignore[attr-defined]
            s.rollback()
            row = s.get(Mission, mission_id)
            if row is None:
                raise NotFound(f"no mission {mission_id}", field="id")
            raise Conflict(f"mission {mission_id} is {row.state} on GCS {row.run_by}: stop it "
                           "there first", field="id")
        s.commit()
    return previous


def release_mission(sessions: sessionmaker[Session], mission_id: int, owner: str,
                    state: str) -> None:
    """Undo a claim whose start failed: back to ``state`` if it is still ours, uploading."""
    with sessions() as s:
        s.execute(update(Mission).where(Mission.id == mission_id, Mission.run_by == owner,
                                        Mission.state == "uploading").values(state=state)
                  .execution_options(synchronize_session=False))
        s.commit()


def owned_by(column, owner: str):  # noqa: ANN001, ANN201
    """SQL condition: the row belongs to ``owner`` (or to nobody recorded: rows from before
    revision 0002, when one GCS had the database to itself)."""
    return or_(column == owner, column.is_(None))
