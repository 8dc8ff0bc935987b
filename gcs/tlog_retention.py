"""Bounds on the flight logs: how big one file grows, how much they take together, how old
they get. ``TlogLimits`` holds the settings; ``select_expired`` picks the closed logs to delete.

The budget rule: with ``n`` logs open, each may grow to ``max_file_bytes`` before it continues
in a new file, so closed logs are kept to ``max_total_bytes - n x max_file_bytes``: whatever
the open logs write until the next pass, the directory stays within ``max_total_bytes`` (the
logs' bytes, as ``st_size`` counts them). Oldest first (modification time, then name); only
closed logs are candidates, an open one is never deleted. When the open logs alone could fill
the budget (``n x max_file_bytes > max_total_bytes``) every closed log goes and the pass says
it is short.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

MB = 1_000_000
DAY_S = 86400.0


@dataclass(frozen=True, slots=True)
class TlogLimits:
    max_file_bytes: int  # one file; the flight goes on in a new one past this
    max_total_bytes: int | None  # every log in the directory; None: no bound
    max_age_s: float | None  # closed logs last modified longer ago are deleted; None: kept
    silence_timeout_s: float  # a flight whose vehicle has been silent this long is closed

    @classmethod
    def from_settings(cls, settings) -> TlogLimits:  # noqa: ANN001 - gcs.core.config.Settings
        return cls(int(settings.tlog_max_file_mb * MB),
                   int(settings.tlog_max_total_mb * MB) if settings.tlog_max_total_mb else None,
                   settings.tlog_max_age_days * DAY_S if settings.tlog_max_age_days else None,
                   settings.flight_silence_timeout_s)


@dataclass(frozen=True, slots=True)
class LogFile:
    path: Path
    size_bytes: int
    mtime_s: float  # UNIX time of the last write


@dataclass(frozen=True, slots=True)
class Expired:
    path: Path
    size_bytes: int
    reason: str  # "age" | "total size"


def list_logs(directory: Path) -> list[LogFile]:
    """The .tlog files of ``directory``, oldest first; files that vanish meanwhile skipped."""
    out = []
    for p in directory.glob("*.tlog") if directory.is_dir() else ():
        try:
            st = p.stat()
        except FileNotFoundError:
            continue
        out.append(LogFile(p, st.st_size, st.st_mtime))
    return sorted(out, key=lambda f: (f.mtime_s, f.path.name))


def select_expired(closed: list[LogFile], n_open: int, limits: TlogLimits,
                   now_s: float) -> tuple[list[Expired], bool]:
    """(closed logs to delete, oldest first; True when ``n_open`` open logs alone could exceed
    the budget). ``closed`` oldest first, every one closed; ``now_s`` UNIX time."""
    out: list[Expired] = []
    if limits.max_age_s is not None:
        out += [Expired(f.path, f.size_bytes, "age") for f in closed
                if now_s - f.mtime_s > limits.max_age_s]
    short = False
    if limits.max_total_bytes is not None:
        reserve = n_open * limits.max_file_bytes
        short = reserve > limits.max_total_bytes
        room = max(0, limits.max_total_bytes - reserve)
        gone = {e.path for e in out}
        kept = [f for f in closed if f.path not in gone]
        total = sum(f.size_bytes for f in kept)
        for f in kept:
            if total <= room:
                break
            out.append(Expired(f.path, f.size_bytes, "total size"))
            total -= f.size_bytes
    return out, short
