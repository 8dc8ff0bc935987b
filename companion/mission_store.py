"""Missions and their state, persisted as one JSON file per mission, each state change written
durably (``ecoswarm_common.durable``: temporary file, fsync, rename, fsync of the directory), so
a kill or a power cut leaves the previous record or the new one.

States: planned → flying ⇄ paused → done | aborted | failed (with its reason). A companion
that starts and finds a mission it left ``flying`` or ``paused`` marks it ``failed`` with the
reason "companion restarted while …" (also appended to its events) and keeps its record: it
knows what was happening and never resumes flying without an operator (who starts a new
mission; the vehicles meanwhile fell back on their own failsafes: GUIDED stream stale → brake
to a stop, hold, LOITER).
"""

from __future__ import annotations

import json
import logging
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from ecoswarm_common.durable import remove_temporaries, write_durably

log = logging.getLogger(__name__)

STATES = ("planned", "flying", "paused", "done", "aborted", "failed")
ACTIVE = ("flying", "paused")
FINAL = ("done", "aborted", "failed")
MAX_EVENTS = 100  # a record keeps its newest events


@dataclass(frozen=True)
class MissionRecord:
    id: str
    name: str
    request: dict  # the mission as POSTed (input schema, JSON)
    state: str = "planned"
    reason: str | None = None
    phase: str | None = None  # preflight, takeoff, tracking, replanning, finishing, landing,
    #                           returning (RTL), then None when done
    progress: float = 0.0  # 0..1 of trajectory time
    tracking_rms_m: float | None = None
    tracking_max_m: float | None = None
    tracking_rms_unstalled_m: float | None = None
    streamer_stalls: int = 0
    min_separation_m: float | None = None
    min_clearance_m: float | None = None
    replans: int = 0
    vehicles: tuple[dict, ...] = ()  # planned figures per vehicle (API output schema)
    measured: dict = field(default_factory=dict)  # per sysid: energy, duration, rms
    events: tuple[str, ...] = ()
    previous_state: str | None = None
    created_at: float = field(default_factory=time.time)
    updated_at: float = field(default_factory=time.time)

    def to_json(self) -> dict:
        d = asdict(self)
        d["vehicles"] = list(self.vehicles)
        d["events"] = list(self.events)
        return d

    @staticmethod
    def from_json(d: dict) -> MissionRecord:
        d = dict(d)
        d["vehicles"] = tuple(d.get("vehicles", ()))
        d["events"] = tuple(d.get("events", ()))
        known = MissionRecord.__dataclass_fields__
        return MissionRecord(**{k: v for k, v in d.items() if k in known})


class MissionNotFound(KeyError):
    """No mission with that id."""


class MissionStore:
    def __init__(self, directory: Path | None) -> None:
        self.directory = directory
        self._records: dict[str, MissionRecord] = {}
        self._lock = threading.Lock()
        if directory is not None:
            directory.mkdir(parents=True, exist_ok=True)
            self._load()

    def _load(self) -> None:
        assert self.directory is not None
        remove_temporaries(self.directory)  # writes cut short: never renamed
        for path in sorted(self.directory.glob("*.json")):
            try:
                rec = MissionRecord.from_json(json.loads(path.read_text()))
            except (OSError, ValueError, TypeError) as exc:
                log.warning("mission record %s unreadable, skipped: %s", path, exc)
                continue
            if rec.state in ACTIVE:
                reason = (f"companion restarted while {rec.state} (phase {rec.phase}); not "
                          "resumed: an operator must start a new mission")
                rec = replace(rec, previous_state=rec.state, state="failed", reason=reason,
                              events=(rec.events + (f"failed: {reason}",))[-MAX_EVENTS:],
                              updated_at=time.time())
                self._write(rec)
            self._records[rec.id] = rec

    def _write(self, rec: MissionRecord) -> None:
        if self.directory is None:
            return
        # whole to a temporary file, fsynced, renamed over the record, directory fsynced:
        # a kill or a power cut at any point leaves the old record or the new one
        write_durably(self.directory / f"{rec.id}.json",
                      json.dumps(rec.to_json(), indent=1).encode())

    def create(self, name: str, request: dict, vehicles: tuple[dict, ...]) -> MissionRecord:
        rec = MissionRecord(uuid.uuid4().hex[:12], name, request, vehicles=vehicles)
        with self._lock:
            self._records[rec.id] = rec
            self._write(rec)
        return rec

    def get(self, mission_id: str) -> MissionRecord:
        try:
            return self._records[mission_id]
        except KeyError:
            raise MissionNotFound(mission_id) from None

    def all(self) -> list[MissionRecord]:
        return sorted(self._records.values(), key=lambda r: r.created_at)

    def update(self, mission_id: str, *, event: str | None = None, persist: bool = True,
               **changes: object) -> MissionRecord:
        with self._lock:
            rec = self.get(mission_id)
            if event:
                changes["events"] = (rec.events + (event,))[-MAX_EVENTS:]
            rec = replace(rec, updated_at=time.time(), **changes)  # type: ignore[arg-type]
            self._records[mission_id] = rec
            if persist:
                self._write(rec)
        return rec


class MissionLog:
    """One mission's record as its flight writes it: ``update`` changes fields and appends an
    event (also to the companion's log); ``record`` reads it back."""

    def __init__(self, store: MissionStore, mission_id: str) -> None:
        self._store, self.mission_id = store, mission_id

    def update(self, event: str | None = None, persist: bool = True,
               **changes: object) -> None:
        self._store.update(self.mission_id, event=event, persist=persist, **changes)
        if event:
            log.info("mission %s: %s", self.mission_id, event)

    @property
    def record(self) -> MissionRecord:
        return self._store.get(self.mission_id)
