"""The soak's figures as data: its configuration, one sample of the stack, the result; shared
by the run (``soak.py``) and its report (``soak_report.py``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SoakConfig:
    """What to run: durations are simulated seconds unless they say wall."""

    vehicles: int = 10
    clients: int = 50
    client_procs: int = 2
    sim_duration_s: float = 3600.0
    window_s: float = 600.0  # simulated seconds per reported window
    sample_period_s: float = 10.0  # wall
    speedup: float | None = None  # None: from a short measurement
    ws_rate_hz_wall: float = 10.0  # position stream per vehicle, Hz of wall time
    leg_m: float = 60.0  # side of each vehicle's square circuit
    v_max_m_s: float = 5.0
    battery_mah: int = 60000


@dataclass(frozen=True, slots=True)
class ProcSample:
    """One process (or the sum over the client processes) at one instant."""

    rss_mb: float  # VmRSS
    cpu_s: float  # user + system since start
    fds: int  # open file descriptors


@dataclass(frozen=True, slots=True)
class Sample:
    wall_s: float  # time.monotonic()
    sim_s: float  # the vehicles' simulated time since the flight window opened (min over all)
    procs: dict[str, ProcSample]
    db_mb: float  # SQLite main file
    wal_mb: float  # its write-ahead log
    tlog_mb: float  # all flight logs
    vehicles: tuple[dict, ...]  # GET /vehicles


@dataclass(frozen=True, slots=True)
class SoakResult:
    config: SoakConfig
    speedup_measured: float  # flat-out SITL factor, 10 vehicles, no telemetry
    speedup_set: float
    samples: tuple[Sample, ...]
    clients: tuple[dict, ...]  # soak_clients summaries
    start_wall_s: float  # wall seconds from launch until the flight window opened
    problems: tuple[str, ...]  # processes that died, client errors


def flying(v: dict) -> bool:
    """A vehicle snapshot (GCS REST) that is flying its mission: armed, AUTO, past take-off."""
    return (v["armed"] and v["mode"] == "AUTO" and (v["mission_seq"] or 0) >= 3
            and (v["relative_alt_m"] or 0.0) > 2.0)
