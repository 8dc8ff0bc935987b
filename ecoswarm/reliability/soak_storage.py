"""The soak's flight-log figures: bytes on disk against the tlog budget, files, the GCS's open
descriptors into the log directory, and what is left open once the vehicles vanish.

During the soak each sample reads the directory (sizes, files), the GCS's ``/proc/<pid>/fd``
(descriptors pointing into it) and ``GET /flights/storage`` (the recorder's own count, with
the largest total it saw: the peak between samples). At the end the SITL is killed while
every vehicle is armed and flying, and ``vanish_check`` waits for the GCS to close every flight
on its silence timeout: then no descriptor into the log directory may be left, no flight row
open, every closed flight ending "vehicle silent".
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import httpx

from ecoswarm.reliability.soak_types import SoakResult, VanishCheck
from ecoswarm.reliability.stack import Stack, wait_until


def open_fds_into(pid: int, directory: Path) -> int:
    """Descriptors of process ``pid`` on files in ``directory`` (0 if it is gone)."""
    prefix, n = str(directory.resolve()) + os.sep, 0
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return 0
    for fd in fds:
        try:
            n += os.readlink(f"/proc/{pid}/fd/{fd}").startswith(prefix)
        except OSError:
            continue
    return n


def vanish_check(stack: Stack, api: httpx.Client, silence_timeout_s: float) -> VanishCheck:
    """Kill the SITL (every vehicle vanishes while armed), wait for the GCS to close every
    flight, then count what it still holds open."""
    tlogs = stack.gcs_dir / "tlogs"
    gcs_pid = stack.procs["gcs"].pid
    before = api.get("/flights/storage").raise_for_status().json()["open_files"]
    t0 = time.monotonic()
    stack.kill("sitl")
    wait_until(lambda: api.get("/flights/storage").raise_for_status().json()["open_files"]
               == 0, silence_timeout_s + 60, "every flight closed after the vehicles vanished",
               0.25)
    wait_s = time.monotonic() - t0

    def settled() -> list[dict] | None:  # rows are closed in the recorder's worker thread
        rows = api.get("/flights").raise_for_status().json()
        return rows if all(r["ended_at"] for r in rows) else None

    try:
        rows = wait_until(settled, 30, "every flight row closed", 0.25)
    except Exception:  # noqa: BLE001 - reported as open flights, not raised
        rows = api.get("/flights").raise_for_status().json()
    storage = api.get("/flights/storage").raise_for_status().json()
    disk = sum(p.stat().st_size for p in tlogs.glob("*.tlog"))
    return VanishCheck(
        open_before=before, wait_s=wait_s, open_fds_after=open_fds_into(gcs_pid, tlogs),
        open_flights_after=sum(not r["ended_at"] for r in rows),  # type: ignore[union-attr]
        silent_closed=sum((r["end_reason"] or "").startswith("vehicle silent")
                          for r in rows),  # type: ignore[union-attr]
        disk_mb_after=disk / 1e6, files_after=len(list(tlogs.glob("*.tlog"))),
        peak_mb=storage["peak_bytes"] / 1e6, deleted_files=storage["deleted_files"],
        budget_short=storage["budget_short"])


# -- report ------------------------------------------------------------------------------------

def storage_lines(r: SoakResult) -> list[str]:
    cfg, v = r.config, r.vanish
    budget = f"{cfg.tlog_max_total_mb:g} MB" if cfg.tlog_max_total_mb else "none"
    lines = ["", f"Flight logs: budget {budget}, files rotated at "
             f"{cfg.tlog_max_file_mb:g} MB, flights closed after {cfg.silence_timeout_s:g} s "
             "(wall) of silence. Bytes on disk (the directory, sampled) and the recorder's "
             "count (the largest total it saw, between samples too):", "",
             "| window (sim min) | tlogs on disk MB (max of samples) | recorder peak MB | "
             "files | GCS descriptors into tlogs |", "|---|---|---|---|---|"]
    for k in range(int(cfg.sim_duration_s // cfg.window_s + 0.999)):
        ss = [s for s in r.samples if k * cfg.window_s <= s.sim_s < (k + 1) * cfg.window_s]
        if not ss:
            continue
        a, b = k * cfg.window_s / 60, (k + 1) * cfg.window_s / 60
        lines.append(f"| {a:g}-{b:g} | {max(s.tlog_mb for s in ss):.2f} | "
                     f"{max(s.tlog_peak_mb for s in ss):.2f} | "
                     f"{min(s.tlog_files for s in ss)}-{max(s.tlog_files for s in ss)} | "
                     f"{max(s.tlog_open for s in ss)} |")
    if v is not None:
        lines += ["", f"Vehicles vanished (SITL killed, {v.open_before} flights open): all "
                  f"closed after {v.wait_s:.1f} s wall, {v.silent_closed} flights ended "
                  f"\"vehicle silent\"; then {v.open_fds_after} GCS descriptors into the log "
                  f"directory, {v.open_flights_after} flight rows open, {v.files_after} files, "
                  f"{v.disk_mb_after:.2f} MB on disk; recorder peak {v.peak_mb:.2f} MB, "
                  f"{v.deleted_files} files deleted by retention, budget short "
                  f"{v.budget_short} times."]
    return lines


def storage_goals(r: SoakResult) -> list[tuple[str, bool, str]]:
    cfg, v = r.config, r.vanish
    out = []
    if cfg.tlog_max_total_mb:
        disk = max((s.tlog_mb for s in r.samples), default=0.0)
        peak = max([s.tlog_peak_mb for s in r.samples] + ([v.peak_mb] if v else []))
        out.append((f"tlogs within the {cfg.tlog_max_total_mb:g} MB budget (every sample, "
                    "the recorder's peak)", disk <= cfg.tlog_max_total_mb
                    and peak <= cfg.tlog_max_total_mb,
                    f"disk max {disk:.2f} MB, recorder peak {peak:.2f} MB"))
    if v is None:
        out.append(("no flight log left open after the vehicles vanished", False,
                    "not checked (the run stopped early)"))
    else:
        out.append(("no flight log left open after the vehicles vanished",
                    v.open_fds_after == 0 and v.open_flights_after == 0
                    and v.silent_closed >= v.open_before > 0,
                    f"{v.open_fds_after} descriptors, {v.open_flights_after} rows open, "
                    f"{v.silent_closed} of {v.open_before} closed as silent"))
    return out


def storage_figures(r: SoakResult) -> dict[str, float | int]:
    v = r.vanish
    out: dict[str, float | int] = {
        "soak_tlog_disk_mb_max": round(max((s.tlog_mb for s in r.samples), default=0.0), 3)}
    if v is not None:
        out |= {"soak_tlog_peak_mb": round(v.peak_mb, 3),
                "soak_tlog_files_deleted": v.deleted_files,
                "soak_tlog_fds_after_vanish": v.open_fds_after}
    return out
