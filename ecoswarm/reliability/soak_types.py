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
    # the GCS's flight logs (gcs.recorder): budget for all of them (None: the GCS default),
    # size at which a file is rotated, wall seconds of silence that close a flight
    tlog_max_total_mb: float | None = 20.0
    tlog_max_file_mb: float = 1.0
    silence_timeout_s: float = 5.0
    # the GCS's per-client cap (ws_rate_hz): above the position stream, so that the latency
    # and delivery figures measure the fan-out, not the cap (tests/integration/test_gcs_ws_rate)
    ws_cap_hz_wall: float = 20.0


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
    tlog_files: int = 0
    tlog_open: int = 0  # the GCS's descriptors into the log directory
    tlog_peak_mb: float = 0.0  # the recorder's largest total so far (GET /flights/storage)


@dataclass(frozen=True, slots=True)
class VanishCheck:
    """After the SITL was killed with every vehicle armed (soak_storage.vanish_check)."""

    open_before: int  # flights open when the vehicles vanished
    wait_s: float  # wall seconds until the GCS had none open
    open_fds_after: int  # its descriptors into the log directory then
    open_flights_after: int  # rows with no end
    silent_closed: int  # rows ended "vehicle silent …"
    disk_mb_after: float
    files_after: int
    peak_mb: float  # the recorder's largest total over the whole run
    deleted_files: int  # by retention over the whole run
    budget_short: int


@dataclass(frozen=True, slots=True)
class SoakResult:
    config: SoakConfig
    speedup_measured: float  # flat-out SITL factor, 10 vehicles, no telemetry
    speedup_set: float
    samples: tuple[Sample, ...]
    clients: tuple[dict, ...]  # soak_clients summaries
    start_wall_s: float  # wall seconds from launch until the flight window opened
    problems: tuple[str, ...]  # processes that died, client errors
    vanish: VanishCheck | None = None  # None: the run stopped before it


def flying(v: dict) -> bool:
    """A vehicle snapshot (GCS REST) that is flying its mission: armed, AUTO, past take-off."""
    return (v["armed"] and v["mode"] == "AUTO" and (v["mission_seq"] or 0) >= 3
            and (v["relative_alt_m"] or 0.0) > 2.0)
