"""SITL + companion + GCS as three real processes on loopback, one state dir, kill/restart any.

    with Stack(tmp_path, speedup=5.0) as stack:        # starts all three, in that order
        c = stack.client()                            # httpx client to the GCS API, logged in
        stack.kill("companion")                       # SIGKILL, as `kill -9`
        stack.start_companion()                       # same ports, same state dir

Wiring: SITL instance 0 (TCP, free port) ← companion (``--autopilot tcp:…``, ``--gcs
udp:127.0.0.1:U``, API on a free port) → GCS (``--link udpin:127.0.0.1:U``, ``--companion``).
Ports are chosen once per Stack, so a restarted part is found where it was; the GCS uses the
SQLite file in its state dir unless ``database_url`` is given (PostgreSQL, shared by several
stacks; ``start_gcs`` alone runs a GCS without SITL or companion); the companion's
API token is one random string per Stack given to both (environment). The GCS sends
heartbeats at ``gcs_heartbeat_hz`` wall (the companion's and SITL's GCS-loss timers run on
simulated time, ``speedup`` times faster). ``Observer`` is a passive pymavlink client on the
SITL's TCP port that records what the vehicle does, whatever happens to the other two.
Used by tests/integration/test_crash_recovery.py, ecoswarm.reliability.crash and .soak (a
subclass may override ``start``/``start_gcs`` and start its processes with ``_spawn``).
"""

from __future__ import annotations

import math
import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import httpx

from firmware_sitl.testing import SitlProcess, start_sitl

REPO = Path(__file__).resolve().parents[2]
ADMIN_PASSWORD = "crash-test-pass-1"  # set at first log-in (the first-run password is "admin")


class StackError(RuntimeError):
    """A part did not come up (the message carries the end of its log) or a wait timed out."""


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Terminate ``proc`` if it runs, wait ``timeout_s``, then kill it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(cond: Callable[[], object], timeout_s: float, what: str,
               poll_s: float = 0.1) -> object:
    """Poll ``cond`` until it returns something truthy (HTTP errors count as not yet)."""
    deadline = time.monotonic() + timeout_s
    last: object = None
    while time.monotonic() < deadline:
        try:
            last = cond()
        except (httpx.HTTPError, ValueError, KeyError) as exc:
            last = exc
        else:
            if last:
                return last
        time.sleep(poll_s)
    raise StackError(f"timed out after {timeout_s:.0f} s waiting for {what} (last: {last!r})")


class Stack:
    """The three parts as processes; ``state_dir`` holds gcs/, companion/ and their logs."""

    def __init__(self, state_dir: Path, speedup: float = 5.0,
                 sitl_params: Mapping[str, float] | None = None, gcs_loss_action: str = "rtl",
                 gcs_heartbeat_hz: float = 10.0, database_url: str = "") -> None:
        self.dir = state_dir
        self.database_url = database_url  # "" = the GCS's SQLite file in gcs/
        self.speedup = speedup
        self.sitl_params = dict(sitl_params if sitl_params is not None
                                else {"FS_GCS_ENABLE": 0})
        self.gcs_loss_action = gcs_loss_action
        self.gcs_heartbeat_hz = gcs_heartbeat_hz
        self.gcs_port, self.api_port, self.udp_port = free_tcp_port(), free_tcp_port(), \
            free_udp_port()
        self.gcs_url = f"http://127.0.0.1:{self.gcs_port}"
        self.companion_url = f"http://127.0.0.1:{self.api_port}"
        self.sitl: SitlProcess | None = None
        self.procs: dict[str, subprocess.Popen] = {}
        self._password = "admin"
        self.companion_token = secrets.token_urlsafe(24)  # the companion API's bearer token

    # -- lifecycle ---------------------------------------------------------------------------
    def __enter__(self) -> Stack:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self.sitl = start_sitl(instances=1, speedup=self.speedup, params=self.sitl_params,
                               state_dir=self.dir / "sitl")
        self.start_companion()
        self.start_gcs()

    @property
    def gcs_dir(self) -> Path:
        return self.dir / "gcs"

    @property
    def db_url(self) -> str:
        """The GCS's database: ``database_url``, else its SQLite file."""
        return self.database_url or f"sqlite:///{self.gcs_dir / 'gcs.sqlite3'}"

    @property
    def companion_dir(self) -> Path:
        return self.dir / "companion"

    @property
    def sitl_url(self) -> str:
        assert self.sitl is not None, "start() first"
        return self.sitl[0].pymavlink_url

    def start_companion(self) -> float:
        """Start (or restart) the companion; wall seconds until its health answers."""
        cmd = [sys.executable, "-m", "ecoswarm.cli", "companion", "--autopilot", self.sitl_url,
               "--gcs", f"udp:127.0.0.1:{self.udp_port}", "--api", f"127.0.0.1:{self.api_port}",
               "--state-dir", str(self.companion_dir), "--speedup", str(self.speedup),
               "--gcs-loss", self.gcs_loss_action]
        env = {"ECOSWARM_COMPANION_API_TOKEN": self.companion_token}
        return self._spawn("companion", cmd, env, self.companion_url)

    def start_gcs(self) -> float:
        """Start (or restart) the GCS; wall seconds until its health answers."""
        cmd = [sys.executable, "-m", "ecoswarm.cli", "gcs", "--port", str(self.gcs_port),
               "--state-dir", str(self.gcs_dir), "--link", f"udpin:127.0.0.1:{self.udp_port}",
               "--companion", self.companion_url]
        if self.database_url:
            cmd += ["--database-url", self.database_url]
        env = {"ECOSWARM_GCS_HEARTBEAT_HZ": str(self.gcs_heartbeat_hz),
               "ECOSWARM_GCS_COMPANION_TOKEN": self.companion_token}
        return self._spawn("gcs", cmd, env, self.gcs_url)

    def _spawn(self, name: str, cmd: list[str], env: dict[str, str], url: str,
               timeout_s: float = 60.0) -> float:
        old = self.procs.get(name)
        if old is not None and old.poll() is None:
            raise StackError(f"{name} is still running (pid {old.pid})")
        self.dir.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        with open(self.dir / f"{name}.log", "ab") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                                    env=dict(os.environ, PYTHONUNBUFFERED="1", **env),
                                    start_new_session=True)
        self.procs[name] = proc
        deadline = t0 + timeout_s
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{url}/api/v1/health", timeout=1.0).status_code == 200:
                    return time.monotonic() - t0
            except httpx.HTTPError:
                pass
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        self.kill(name)
        raise StackError(f"{name} did not start:\n{self.log_tail(name)}")

    def kill(self, name: str) -> None:
        """SIGKILL one part ("gcs", "companion" or "sitl") and reap it: a crash, no clean-up."""
        if name == "sitl":
            if self.sitl is not None and self.sitl.alive():
                self.sitl.proc.kill()
                self.sitl.proc.wait(10)
            return
        proc = self.procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)

    def alive(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is not None and proc.poll() is None

    def stop(self) -> None:
        """SIGTERM each part (GCS, companion, SITL), SIGKILL after 10 s."""
        for proc in (self.procs.get("gcs"), self.procs.get("companion")):
            if proc is not None:
                stop_process(proc)
        if self.sitl is not None:
            self.sitl.stop()

    def log_tail(self, name: str, chars: int = 3000) -> str:
        try:
            return (self.dir / f"{name}.log").read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    # -- clients -----------------------------------------------------------------------------
    def client(self, timeout_s: float = 20.0) -> httpx.Client:
        """An httpx client on the GCS API (base /api/v1), logged in as admin.

        The first call changes the first-run password; later calls (also after a GCS restart:
        users live in the database) log in with the new one."""
        c = httpx.Client(base_url=f"{self.gcs_url}/api/v1", timeout=timeout_s)
        r = c.post("/auth/login", json={"username": "admin", "password": self._password})
        if r.status_code != 200:
            raise StackError(f"GCS log-in refused ({r.status_code}): {r.text[:300]}")
        c.headers["Authorization"] = f"Bearer {r.json()['access_token']}"
        if self._password == "admin":
            r = c.post("/auth/password", json={"old_password": "admin",
                                                "new_password": ADMIN_PASSWORD})
            if r.status_code >= 300:
                raise StackError(f"password change refused ({r.status_code}): {r.text[:300]}")
            self._password = ADMIN_PASSWORD
        return c

    def companion(self, timeout_s: float = 10.0) -> httpx.Client:
        """An httpx client on the companion API, with its bearer token."""
        return httpx.Client(base_url=f"{self.companion_url}/api/v1", timeout=timeout_s,
                            headers={"Authorization": f"Bearer {self.companion_token}"})


@dataclass(frozen=True, slots=True)
class Sample:
    """One vehicle state seen by the Observer; ``t_boot_s`` is vehicle (simulated) time."""

    t_wall_s: float  # time.monotonic()
    t_boot_s: float
    mode: str
    armed: bool
    north_m: float  # LOCAL_POSITION_NED, from the vehicle's EKF origin
    east_m: float
    alt_m: float  # up, = -down
    v_north_m_s: float = 0.0  # LOCAL_POSITION_NED velocity
    v_east_m_s: float = 0.0

    @property
    def speed_m_s(self) -> float:
        """Horizontal ground speed."""
        return math.hypot(self.v_north_m_s, self.v_east_m_s)


class Observer:
    """A passive MAVLink client on the SITL (no heartbeats: the vehicle never sees it as a GCS);
    keeps every LOCAL_POSITION_NED with the latest HEARTBEAT's mode and armed flag, and every
    STATUSTEXT (failsafe notices). ``position_hz`` asks for LOCAL_POSITION_NED at that rate
    on the Observer's own link (SET_MESSAGE_INTERVAL: per link, nobody else's stream changes)."""

    def __init__(self, url: str, position_hz: float | None = None) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self._mavutil = mavutil
        self.conn = mavutil.mavlink_connection(url, source_system=251, source_component=191)
        if position_hz is not None:
            ml = mavutil.mavlink
            self.conn.mav.command_long_send(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                            ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                            1e6 / position_hz, 0, 0, 0, 0, 0)
        self.samples: list[Sample] = []
        self.texts: list[tuple[float, str]] = []  # (t_boot_s of the last sample, STATUSTEXT)
        self.mode, self.armed = "UNKNOWN", False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="observer", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        mapping = self._mavutil.mode_mapping_bynumber(2)  # ArduCopter modes
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED", "STATUSTEXT"],
                                         blocking=True, timeout=0.5)
            except (OSError, ValueError):
                time.sleep(0.1)
                continue
            if m is None or m.get_srcComponent() != 1:
                continue
            if m.get_type() == "STATUSTEXT":
                last = self.last()
                self.texts.append((last.t_boot_s if last else 0.0, str(m.text)))
            elif m.get_type() == "HEARTBEAT":
                if m.type in (6, 18):  # a GCS or an onboard controller, not the vehicle
                    continue
                self.mode = mapping.get(m.custom_mode, str(m.custom_mode))
                self.armed = bool(m.base_mode & 128)
            else:
                self.samples.append(Sample(time.monotonic(), m.time_boot_ms / 1000.0,
                                           self.mode, self.armed, m.x, m.y, -m.z, m.vx, m.vy))

    def last(self) -> Sample | None:
        return self.samples[-1] if self.samples else None

    def since(self, t_wall_s: float) -> list[Sample]:
        return [s for s in self.samples if s.t_wall_s >= t_wall_s]

    def wait(self, cond: Callable[[Sample], bool], timeout_s: float, what: str) -> Sample:
        def check() -> Sample | None:
            s = self.last()
            return s if s is not None and cond(s) else None

        return wait_until(check, timeout_s, what)  # type: ignore[return-value]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()
