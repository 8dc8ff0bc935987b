"""Flight tests against SITL vehicles in a separate process, the way ArduPilot's autotest works.

Context manager::

    from firmware_sitl.testing import sitl_vehicles
    with sitl_vehicles(instances=2, speedup=10) as sitl:
        conn = mavutil.mavlink_connection(sitl[0].pymavlink_url)   # tcp:127.0.0.1:PORT
        ...

pytest (``pytest_plugins = ["firmware_sitl.testing"]`` in a conftest.py)::

    def test_my_mission(sitl_factory):
        sitl = sitl_factory(instances=1, speedup=10, params={"FS_GCS_ENABLE": 0})
        ...

Each instance listens on a free TCP port (no clashes between parallel test runs); parameters
live in a temporary directory unless ``state_dir`` is given. Simulated time runs ``speedup``
times the wall clock, so time-based failsafes (GCS heartbeat loss: 5 s simulated) fire
``speedup`` times sooner in wall time: pass ``FS_GCS_ENABLE=0`` when a GCS sends heartbeats
at 1 Hz wall and the speed-up is large.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from firmware_sitl.types import GeoPoint

THESIS_HOME = GeoPoint(44.418163, 26.086555, 80.0)


class SitlStartError(RuntimeError):
    """The SITL process did not come up; the message carries the end of its log."""


@dataclass(frozen=True, slots=True)
class SitlInstance:
    index: int
    sysid: int
    host: str
    tcp_port: int
    home: GeoPoint

    @property
    def pymavlink_url(self) -> str:
        return f"tcp:{self.host}:{self.tcp_port}"

    @property
    def mavsdk_url(self) -> str:
        return f"tcpout://{self.host}:{self.tcp_port}"

    @property
    def mavproxy_master(self) -> str:
        return f"tcp:{self.host}:{self.tcp_port}"


class SitlProcess:
    """A running `ecoswarm sitl` process; index it for the instances."""

    def __init__(self, proc: subprocess.Popen, instances: list[SitlInstance], log_path: Path,
                 speedup: float) -> None:
        self.proc = proc
        self.instances = instances
        self.log_path = log_path
        self.speedup = speedup

    def __getitem__(self, i: int) -> SitlInstance:
        return self.instances[i]

    def __len__(self) -> int:
        return len(self.instances)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_tail(self, chars: int = 4000) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code.

        After a clean exit the temporary directory (log, ready file, default state) is
        removed; after a crash it is kept, and its path is in ``log_path``."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        code = int(self.proc.returncode)
        if code == 0:
            shutil.rmtree(self.log_path.parent, ignore_errors=True)
        return code


def start_sitl(
    instances: int = 1,
    speedup: float = 1.0,
    home: GeoPoint = THESIS_HOME,
    params: Mapping[str, float] | None = None,
    state_dir: Path | None = None,
    signing_key: str | None = None,
    extra_args: Sequence[str] = (),
    timeout_s: float = 30.0,
) -> SitlProcess:
    """Start `ecoswarm sitl` on free ports and wait until every instance is listening."""
    work = Path(tempfile.mkdtemp(prefix="ecoswarm-sitl-"))
    ready_file = work / "ready.json"
    log_path = work / "sitl.log"
    cmd = [sys.executable, "-m", "firmware_sitl.cli", "--instances", str(instances),
           "--speedup", str(speedup), "--tcp-port-base", "0",
           f"--home={home.latitude_deg},{home.longitude_deg},{home.altitude_amsl_m}",
           "--state-dir", str(state_dir or work / "state"), "--ready-file", str(ready_file)]
    for name, value in (params or {}).items():
        cmd += ["--param", f"{name}={value}"]
    if signing_key:
        cmd += ["--signing-key", signing_key]
    cmd += list(extra_args)
    log = open(log_path, "wb")  # noqa: SIM115 - the child owns it until it exits
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)
    log.close()
    deadline = time.monotonic() + timeout_s
    while not ready_file.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            if proc.poll() is None:
                proc.kill()
            tail = log_path.read_text(errors="replace")[-3000:]
            raise SitlStartError(f"SITL did not start (exit {proc.poll()}):\n{tail}")
        time.sleep(0.05)
    ready = json.loads(ready_file.read_text())
    found = []
    for entry in ready:
        host, _, port = entry["tcp"].rpartition(":")
        found.append(SitlInstance(entry["instance"], entry["sysid"], host, int(port), home))
    return SitlProcess(proc, found, log_path, speedup)


@contextlib.contextmanager
def sitl_vehicles(**kwargs: object) -> Iterator[SitlProcess]:
    """Context manager around :func:`start_sitl`; the process is stopped on exit."""
    sitl = start_sitl(**kwargs)  # type: ignore[arg-type]
    try:
        yield sitl
    finally:
        sitl.stop()


# -- pymavlink helpers for flight tests ------------------------------------------------------
def connect(url: str, source_system: int = 255, timeout_s: float = 10.0):
    """A pymavlink connection that has seen the vehicle's heartbeat (MAVLink 2 from the start)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=source_system, source_component=190)
    if conn.wait_heartbeat(timeout=timeout_s) is None:
        conn.close()
        raise TimeoutError(f"no heartbeat from {url} within {timeout_s} s")
    return conn


def command_long(conn, command: int, *params: float, timeout_s: float = 5.0,
                 confirmation: int = 0) -> int:
    """Send COMMAND_LONG to the autopilot; the MAV_RESULT of its COMMAND_ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, 1, command, confirmation, *p)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout_s,
                          condition=f"COMMAND_ACK.command=={command}")
    if ack is None:
        raise TimeoutError(f"no COMMAND_ACK for command {command}")
    return int(ack.result)


def wait_prearm(conn, timeout_s: float = 20.0) -> None:
    """Wait until SYS_STATUS reports the pre-arm checks healthy (GPS fix, home, battery)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=1)
        if msg is not None and msg.onboard_control_sensors_health & 0x10000000:
            return
    raise TimeoutError("pre-arm checks did not pass")


def takeoff(conn, altitude_m: float, timeout_s: float = 60.0) -> None:
    """GUIDED, arm, NAV_TAKEOFF and wait for the altitude, as ArduCopter wants it."""
    wait_prearm(conn)
    for cmd, params in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, altitude_m))):
        result = command_long(conn, cmd, *params)
        if result != 0:
            raise RuntimeError(f"command {cmd} refused with MAV_RESULT {result}")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1)
        if pos is not None and pos.relative_alt > (altitude_m - 0.5) * 1000:
            return
    raise TimeoutError(f"take-off to {altitude_m} m did not finish")


try:  # the pytest plugin part; importing this module without pytest still works
    import pytest

    @pytest.fixture
    def sitl_factory() -> Iterator:
        """Start SITL processes inside a test; all of them are stopped at teardown."""
        started: list[SitlProcess] = []

        def factory(**kwargs: object) -> SitlProcess:
            sitl = start_sitl(**kwargs)  # type: ignore[arg-type]
            started.append(sitl)
            return sitl

        yield factory
        for sitl in started:
            sitl.stop()

    @pytest.fixture
    def sitl_vehicle(sitl_factory) -> SitlInstance:
        """One SITL vehicle at 5x speed with the GCS-loss failsafe off."""
        return sitl_factory(instances=1, speedup=5.0, params={"FS_GCS_ENABLE": 0})[0]

except ImportError:  # pragma: no cover
    pass


MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))


class MavProxy:
    """mavproxy.py as a subprocess: send console commands, wait for lines it prints."""

    def __init__(self, master: str, cwd: Path, extra_args: Sequence[str] = ()) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, "--master", master, "--nowait", "--streamrate", "4",
             *extra_args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            cwd=cwd, text=True, bufsize=1)
        self.lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.transcript.append(line)
            self.lines.put(line)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 20.0) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            m = rx.search(line)
            if m:
                return m
        tail = "".join(self.transcript[-30:])
        raise AssertionError(f"MAVProxy never printed /{pattern}/; last lines:\n{tail}")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
