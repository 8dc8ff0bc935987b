"""Load and soak: 10 SITL vehicles flying AUTO missions, the GCS, 50 WebSocket clients, for one
simulated hour (``quick``: five simulated minutes) at a speed-up; memory and latency per window.

Wiring (all real processes on loopback): one ``firmware_sitl.cli --instances 10 --speedup S``
process; the GCS with one TCP link per vehicle (no companion: on two shared cores the SITL at
S x real time, the GCS and 50 clients already fill the machine, and the companion's links are
exercised by the ``links`` and ``crash`` sections); the clients in two processes
(``soak_clients``). Processes start through :class:`ecoswarm.reliability.stack.Stack`.

Time: S is chosen from a short in-process measurement of the SITL (``firmware_sitl.bench``);
the figures give the factor achieved. Because the vehicles' timers run on simulated time, the
GCS heartbeats at 10 Hz wall, the GCS-loss failsafe stays on with FS_GCS_TIMEOUT = 5 s x S
(5 s of wall time, as an operator experiences it), and the GCS asks for telemetry at 10/S Hz
simulated = 10 Hz wall, the load of a real-time flight. BATT_CAPACITY is raised so that one
pack lasts the simulated hour (failsafes stay on).

Every ``sample_period_s`` of wall time: RSS (VmRSS) and CPU time of each process, open file
descriptors, the SQLite file, WAL and tlog sizes, and each vehicle's state via the REST API.
The flight logs run under a budget (full: 20 MB in 1 MB files, quick: 2 MB in 0.1 MB files);
at the end the SITL is killed with every vehicle flying and the GCS must close every flight on
its silence timeout and hold no log open (``soak_storage``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import pymap3d

from ecoswarm.reliability import Section
from ecoswarm.reliability.soak_storage import open_fds_into, vanish_check
from ecoswarm.reliability.soak_types import ProcSample, Sample, SoakConfig, SoakResult, flying
from ecoswarm.reliability.stack import REPO, Stack, StackError, wait_until
from firmware_sitl.testing import start_sitl

SPACING_M = 5.0  # vehicle i starts i x 5 m east of the first


def read_proc(pid: int) -> ProcSample | None:
    """RSS (MB), user+system CPU (s) and open descriptors of ``pid`` from /proc."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None
    rss_kb = next(int(line.split()[1]) for line in status.splitlines()
                  if line.startswith("VmRSS:"))
    return ProcSample(rss_kb / 1024.0, (int(stat[11]) + int(stat[12]))
                      / os.sysconf("SC_CLK_TCK"), fds)


def choose_speedup() -> tuple[float, float]:
    """(flat-out factor of 10 SITL vehicles measured now, the speed-up to run at: half of it,
    leaving the rest of the cores to the GCS and the clients, within 2..8)."""
    from firmware_sitl.bench import real_time_factor

    measured = statistics.median(real_time_factor(10, 4.0, 2))
    return measured, max(2.0, min(8.0, round(measured) / 2))


class SoakStack(Stack):
    """The SITL with N instances and the GCS with a TCP link to each; no companion."""

    def __init__(self, state_dir: Path, cfg: SoakConfig, speedup: float) -> None:
        params = {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": min(120.0, 5.0 * speedup),
                  "BATT_CAPACITY": cfg.battery_mah}
        super().__init__(state_dir, speedup, sitl_params=params, gcs_heartbeat_hz=10.0)
        self.cfg = cfg

    def start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self.sitl = start_sitl(instances=self.cfg.vehicles, speedup=self.speedup,
                               params=self.sitl_params, state_dir=self.dir / "sitl",
                               extra_args=("--spacing", str(SPACING_M)))
        self.start_gcs()

    def start_gcs(self) -> float:
        assert self.sitl is not None
        cmd = [sys.executable, "-m", "ecoswarm.cli", "gcs", "--port", str(self.gcs_port),
               "--state-dir", str(self.gcs_dir)]
        for inst in self.sitl.instances:
            cmd += ["--link", inst.pymavlink_url]
        env = {"ECOSWARM_GCS_HEARTBEAT_HZ": str(self.gcs_heartbeat_hz),
               "ECOSWARM_GCS_REQUEST_RATE_HZ": str(self.cfg.ws_rate_hz_wall / self.speedup),
               "ECOSWARM_GCS_WS_RATE_HZ": str(self.cfg.ws_cap_hz_wall),
               "ECOSWARM_GCS_TLOG_MAX_FILE_MB": str(self.cfg.tlog_max_file_mb),
               "ECOSWARM_GCS_FLIGHT_SILENCE_TIMEOUT_S": str(self.cfg.silence_timeout_s)}
        if self.cfg.tlog_max_total_mb is not None:
            env["ECOSWARM_GCS_TLOG_MAX_TOTAL_MB"] = str(self.cfg.tlog_max_total_mb)
        return self._spawn("gcs", cmd, env, self.gcs_url)


def mission_body(cfg: SoakConfig, homes: dict[int, tuple[float, float, float]]) -> dict:
    """One mission, each vehicle round its own square (``leg_m`` side, NE of its home) at its
    own altitude, enough laps to outlast the soak even at ``v_max_m_s`` without stops."""
    corners = [(cfg.leg_m, 0.0), (cfg.leg_m, cfg.leg_m), (0.0, cfg.leg_m), (0.0, 0.0)]
    n = min(500, math.ceil(1.2 * cfg.sim_duration_s * cfg.v_max_m_s / cfg.leg_m) + 8)
    vehicles = []
    for i, (sysid, (lat0, lon0, h0)) in enumerate(sorted(homes.items())):
        alt_m = 10.0 + 2.0 * i
        wps = []
        for k in range(n):
            north, east = corners[k % 4]
            lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, lat0, lon0, h0)
            wps.append({"lat": float(lat), "lon": float(lon), "alt_m": alt_m})
        vehicles.append({"sysid": sysid, "waypoints": wps})
    return {"name": "soak", "altitude_m": 10.0, "finish": "rtl", "vehicles": vehicles,
            "limits": {"v_max_m_s": cfg.v_max_m_s, "a_max_m_s2": 2.0}}


def _start_flight(api: httpx.Client, cfg: SoakConfig) -> int:
    """Create and start the mission over MAVLink; the vehicles' time_boot_ms once all fly."""
    def ready() -> list[dict] | None:
        vs = api.get("/vehicles").raise_for_status().json()
        return vs if len(vs) == cfg.vehicles and all(v["home"] for v in vs) else None

    vs = wait_until(ready, 120, f"{cfg.vehicles} vehicles with a home position", 0.5)
    homes = {v["sysid"]: (v["home"]["lat"], v["home"]["lon"], v["home"]["alt_amsl_m"])
             for v in vs}  # type: ignore[union-attr]
    r = api.post("/missions", json=mission_body(cfg, homes))
    if r.status_code != 201:
        raise StackError(f"mission refused ({r.status_code}): {r.text[:300]}")
    r = api.post(f"/missions/{r.json()['id']}/start", json={"via": "mavlink"}, timeout=120)
    if r.status_code != 200:
        raise StackError(f"mission start refused ({r.status_code}): {r.text[:300]}")

    def all_flying() -> list[dict] | None:
        vs = api.get("/vehicles").raise_for_status().json()
        return vs if all(flying(v) for v in vs) else None

    vs = wait_until(all_flying, 180, "every vehicle flying its mission", 0.5)
    return max(v["time_boot_ms"] for v in vs)  # type: ignore[union-attr]


def _sample(stack: SoakStack, api: httpx.Client, pids: dict[str, list[int]],
            t0_ms: int) -> Sample:
    procs = {}
    for name, ps in pids.items():
        got = [s for s in (read_proc(p) for p in ps) if s is not None]
        procs[name] = ProcSample(sum(s.rss_mb for s in got), sum(s.cpu_s for s in got),
                                 sum(s.fds for s in got))
    db = stack.gcs_dir / "gcs.sqlite3"
    wal = db.with_name(db.name + "-wal")
    tlogs = stack.gcs_dir / "tlogs"

    def size_mb(p: Path) -> float:
        return p.stat().st_size / 1e6 if p.exists() else 0.0

    vs = tuple(api.get("/vehicles").raise_for_status().json())
    sim_s = (min(v["time_boot_ms"] or 0 for v in vs) - t0_ms) / 1000.0
    files = list(tlogs.glob("*.tlog")) if tlogs.is_dir() else []
    storage = api.get("/flights/storage").raise_for_status().json()
    return Sample(time.monotonic(), sim_s, procs, size_mb(db), size_mb(wal),
                  sum(size_mb(p) for p in files), vs, len(files),
                  open_fds_into(stack.procs["gcs"].pid, tlogs), storage["peak_bytes"] / 1e6)


def _start_clients(stack: SoakStack, api: httpx.Client, cfg: SoakConfig, t0_ms: int,
                   pos_ms: float) -> list[tuple[subprocess.Popen, Path]]:
    token = api.headers["Authorization"].split()[1]
    url = f"ws://127.0.0.1:{stack.gcs_port}/api/v1/ws/telemetry"
    env = dict(os.environ, ECOSWARM_SOAK_TOKEN=token)
    out = []
    for i in range(cfg.client_procs):
        n = cfg.clients // cfg.client_procs + (i < cfg.clients % cfg.client_procs)
        path = stack.dir / f"clients{i}.json"
        log = open(stack.dir / f"clients{i}.log", "wb")  # noqa: SIM115 - the child owns it
        proc = subprocess.Popen(
            [sys.executable, "-m", "ecoswarm.reliability.soak_clients", url, str(n),
             str(t0_ms), str(int(cfg.window_s * 1000)), str(pos_ms), str(path)],
            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        out.append((proc, path))
    return out


def soak(cfg: SoakConfig, state_dir: Path) -> SoakResult:
    """Run the soak in ``state_dir``; raises StackError when the flight cannot start."""
    measured, speedup = choose_speedup() if cfg.speedup is None else (math.nan, cfg.speedup)
    pos_ms = 1000.0 * speedup / cfg.ws_rate_hz_wall  # simulated period of the position stream
    launched = time.monotonic()
    samples: list[Sample] = []
    problems: list[str] = []
    clients: list[tuple[subprocess.Popen, Path]] = []
    with SoakStack(state_dir, cfg, speedup) as stack:
        api = stack.client(timeout_s=30.0)
        boot_ms = _start_flight(api, cfg)
        t0_ms = boot_ms + int(5000 * speedup)  # counting starts once the clients are connected
        clients = _start_clients(stack, api, cfg, t0_ms, pos_ms)
        start_wall_s = time.monotonic() - launched + 5.0
        assert stack.sitl is not None
        pids = {"sitl": [stack.sitl.proc.pid], "gcs": [stack.procs["gcs"].pid],
                "clients": [p.pid for p, _ in clients]}
        deadline = time.monotonic() + 60 + 4 * (cfg.sim_duration_s + 5 * speedup) / speedup
        try:
            while time.monotonic() < deadline:
                time.sleep(cfg.sample_period_s)
                if not stack.sitl.alive() or not stack.alive("gcs"):
                    problems.append("a process died: SITL log:\n" + stack.sitl.log_tail(1500)
                                    + "\nGCS log:\n" + stack.log_tail("gcs", 1500))
                    break
                try:
                    s = _sample(stack, api, pids, t0_ms)
                except httpx.HTTPError as exc:
                    problems.append(f"sample failed: {exc!r}")
                    continue
                if s.sim_s >= 0:
                    samples.append(s)
                if s.sim_s >= cfg.sim_duration_s:
                    break
            else:
                problems.append(f"the simulated {cfg.sim_duration_s:.0f} s did not elapse "
                                "before the wall-clock deadline")
        finally:
            for proc, _ in clients:
                proc.send_signal(signal.SIGTERM)
            for proc, _ in clients:
                try:
                    proc.wait(60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    problems.append("a client process did not stop on SIGTERM")
        vanish = None
        if not problems:
            try:
                vanish = vanish_check(stack, api, cfg.silence_timeout_s)
            except (StackError, httpx.HTTPError) as exc:
                problems.append(f"vanish check failed: {exc!r}")
    summaries: list[dict] = []
    for _, path in clients:
        if path.exists():
            summaries += json.loads(path.read_text())
        else:
            problems.append(f"{path.name} missing (client process failed): "
                            + path.with_suffix(".log").read_text()[-1000:])
    return SoakResult(cfg, measured, speedup, tuple(samples), tuple(summaries), start_wall_s,
                      tuple(problems), vanish)


QUICK = SoakConfig(sim_duration_s=300.0, window_s=60.0, sample_period_s=5.0,
                   tlog_max_total_mb=2.0, tlog_max_file_mb=0.1)
FULL = SoakConfig()


def run(quick: bool) -> Section:
    """The soak (quick: 5 simulated minutes in 1-minute windows; full: 1 hour in 10-minute
    windows) and its report; the state dir is kept, and named, when a goal is missed."""
    from ecoswarm.reliability.soak_report import render  # it imports this module

    state = Path(tempfile.mkdtemp(prefix="ecoswarm-soak-"))
    try:
        section = render(soak(QUICK if quick else FULL, state))
    except StackError as exc:
        return Section("Load and soak", f"The soak could not start: {exc}\n\nLogs: {state}\n",
                       False)
    if section.goals_met:
        shutil.rmtree(state, ignore_errors=True)
        return section
    return Section(section.title, section.markdown + f"\nLogs kept in `{state}`.\n", False,
                   section.figures)
