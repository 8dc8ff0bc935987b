"""Companion state that a peer or time cannot grow or lose: the parameter cache holds only
names being read (a peer flooding PARAM_VALUE over a real TCP link grows nothing), and the
mission store's state changes reach the disk (fsync of the file and of its directory around
the rename, seen in the system calls of a real process)."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.clock import Clock
from companion.link import FrameSplitter
from companion.testing import autopilot_over_tcp, wait_for

pytestmark = pytest.mark.unit
REPO = Path(__file__).resolve().parents[2]


def test_a_flood_of_param_values_grows_no_cache_and_a_read_still_gets_its_answer() -> None:
    with autopilot_over_tcp("flood", Clock(1.0)) as (ap, peer):
        _flood(ap, peer)


def _flood(ap, peer: socket.socket) -> None:  # noqa: ANN001 - companion.autopilot.Autopilot
    vehicle = M.MAVLink(None, srcSystem=7, srcComponent=1)
    stop = threading.Event()
    sent = [0]

    def param(name: str, value: float) -> bytes:
        return M.MAVLink_param_value_message(name.encode(), value, M.MAV_PARAM_TYPE_REAL32,
                                             65535, 0).pack(vehicle)

    def play_vehicle() -> None:  # heartbeats, a flood of new names, answers to reads
        split = FrameSplitter()
        peer.settimeout(0.01)
        k = 0
        while not stop.is_set():
            burst = [M.MAVLink_heartbeat_message(
                M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3).pack(vehicle)]
            for _ in range(200):
                burst.append(param(f"X{k:014d}", float(k)))
                k += 1
            peer.sendall(b"".join(burst))
            sent[0] = k
            try:
                data = peer.recv(65536)
            except TimeoutError:
                continue
            for f in split.feed(data):
                if f.msg is not None and f.msg.get_type() == "PARAM_REQUEST_READ":
                    peer.sendall(param(f.msg.param_id, 42.0))

    t = threading.Thread(target=play_vehicle, daemon=True)
    t.start()
    try:
        wait_for(lambda: ap.sysid == 7, 10, "the vehicle's heartbeat")
        wait_for(lambda: sent[0] >= 20_000, 60, "20,000 distinct PARAM_VALUE names sent")
        assert ap.read_param("FS_GCS_ENABLE", timeout_s=10.0) == 42.0
        assert len(ap._params) == 0 and len(ap._params_wanted) == 0
        received = sent[0]
        time.sleep(0.2)
        assert len(ap._params) == 0 and sent[0] > received  # still flooding, still nothing kept
    finally:
        stop.set()
        t.join(5)


STORE_SCRIPT = """
import sys
from pathlib import Path
from companion.mission_store import MissionStore
store = MissionStore(Path(sys.argv[1]))
rec = store.create("m", {"name": "m"}, ())
store.update(rec.id, state="flying", phase="tracking")
store.update(rec.id, state="done")
print(rec.id)
"""


@pytest.mark.skipif(shutil.which("strace") is None, reason="strace not installed "
                    "(tools/test.sh installs it)")
def test_mission_store_state_changes_are_fsynced_file_then_directory(tmp_path: Path) -> None:
    store_dir = tmp_path.resolve() / "missions"
    trace = tmp_path / "trace.txt"
    out = subprocess.run(
        ["strace", "-f", "-y", "-qq", "-e", "trace=fsync,fdatasync,rename,renameat,renameat2",
         "-o", str(trace), sys.executable, "-c", STORE_SCRIPT, str(store_dir)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert out.returncode == 0, out.stderr
    mission_id = out.stdout.strip()
    record = f"{store_dir}/{mission_id}.json"
    calls = []  # ("fsync", path) / ("rename", target) in the order the kernel saw them
    for line in trace.read_text().splitlines():
        if m := re.search(r"\bf(?:data)?sync\(\d+<([^>]+)>\) = 0", line):
            calls.append(("fsync", m.group(1)))
        elif m := re.search(r'rename(?:at2?)?\(.*"([^"]+)"(?:, \d+)?\) = 0', line):
            calls.append(("rename", m.group(1) if m.group(1).startswith("/")
                          else f"{store_dir}/{m.group(1)}"))
    ours = [c for c in calls if c[1].startswith(str(store_dir))]
    # create, flying, done: each a temporary file fsynced, renamed over the record, the
    # directory fsynced after the rename
    assert len([c for c in ours if c == ("rename", record)]) == 3, calls
    for k, c in enumerate(ours):
        if c == ("rename", record):
            assert ours[k - 1][0] == "fsync" and ours[k - 1][1].endswith(".tmp"), ours
            assert ours[k + 1] == ("fsync", str(store_dir)), ours
