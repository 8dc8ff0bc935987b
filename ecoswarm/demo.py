"""`ecoswarm demo`: two SITL vehicles, the companion and the GCS on localhost, stopped on Ctrl-C.

Each part runs as its own process with its own CLI (exactly what a user would start by hand),
so the demo shows the real wiring: SITL TCP 5760/5770 <- companion -> GCS over UDP 14550 and
HTTP 8100; the browser GCS on http://127.0.0.1:8000.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import secrets
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

DEMO_KEYS = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local/state")) / \
    "ecoswarm" / "demo" / "keys"


@dataclass(frozen=True)
class Part:
    name: str
    module: str
    args: tuple[str, ...]


def parts(instances: int, speedup: float, gcs_port: int,
          signing_keys: Path | None = None, tls: bool = False) -> list[Part]:
    autopilots: list[str] = []
    for i in range(instances):
        autopilots += ["--autopilot", f"tcp:127.0.0.1:{5760 + 10 * i}"]
    # the same key store for all three; HTTPS with the GCS's kept self-signed certificate
    signing = ("--signing-keys", str(signing_keys)) if signing_keys is not None else ()
    https = ("--tls-self-signed",) if tls else ()
    return [
        Part("sitl", "firmware_sitl.cli",
             ("--instances", str(instances), "--speedup", str(speedup), "--spacing", "5",
              *signing)),
        Part("companion", "companion.cli",
             (*autopilots, "--gcs", "udp:127.0.0.1:14550", "--api", "127.0.0.1:8100",
              *signing)),
        Part("gcs", "gcs.cli", ("--host", "127.0.0.1", "--port", str(gcs_port),
                                "--link", "udpin:127.0.0.1:14550",
                                "--companion", "http://127.0.0.1:8100", *signing, *https)),
    ]


def _signing_keys(instances: int) -> Path:
    """The demo's key store, a key per vehicle generated on first run (fingerprints shown)."""
    from ecoswarm_common.keys import ensure_keys

    fingerprints = ensure_keys(DEMO_KEYS, list(range(1, instances + 1)))
    print("signing keys in " + str(DEMO_KEYS) + ": "
          + ", ".join(f"sysid {s} {fp}" for s, fp in fingerprints.items()), flush=True)
    return DEMO_KEYS


def _available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ecoswarm demo", description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=2, help="SITL vehicles (2)")
    ap.add_argument("--speedup", type=float, default=1.0, help="SITL speed-up (1 = real time)")
    ap.add_argument("--port", type=int, default=8000, help="GCS HTTP port (8000)")
    ap.add_argument("--signing", action="store_true",
                    help=f"MAVLink 2 signing: one key per vehicle in {DEMO_KEYS} (made on "
                         "first run), shared by SITL, companion and GCS")
    ap.add_argument("--tls", action="store_true",
                    help="the GCS on https with its self-signed certificate (made once in "
                         "its state dir; the SHA-256 fingerprint is printed)")
    args = ap.parse_args(argv)
    procs: list[tuple[Part, subprocess.Popen]] = []
    # one fresh companion API token for this run, shared by companion and GCS through the
    # environment (argv is readable by every local user, /proc/<pid>/environ is not)
    token = secrets.token_urlsafe(32)
    env = dict(os.environ, ECOSWARM_COMPANION_API_TOKEN=token, ECOSWARM_GCS_COMPANION_TOKEN=token)
    keys = _signing_keys(args.instances) if args.signing else None
    for part in parts(args.instances, args.speedup, args.port, keys, args.tls):
        if not _available(part.module):
            print(f"ecoswarm demo: {part.name} is not built yet ({part.module}); skipping",
                  file=sys.stderr)
            continue
        cmd = [sys.executable, "-m", part.module, *part.args]
        # own session: Ctrl-C reaches only the demo, which stops the parts in order
        procs.append((part, subprocess.Popen(cmd, start_new_session=True, env=env)))
        time.sleep(1.0)  # let each part bind its ports before the next connects
    if not procs:
        return 2
    names = ", ".join(p.name for p, _ in procs)
    print(f"\necoswarm demo running ({names}).")
    if any(p.name == "gcs" for p, _ in procs):
        print(f"  Ground station: {'https' if args.tls else 'http'}://127.0.0.1:{args.port}/"
              "  (first log-in: admin / admin,"
              " you will be asked to change it)")
    for i in range(args.instances):
        print(f"  SITL vehicle {i + 1}: MAVLink TCP 127.0.0.1:{5760 + 10 * i}"
              f" (e.g. mavproxy.py --master tcp:127.0.0.1:{5760 + 10 * i})")
    print("Press Ctrl-C to stop.", flush=True)
    stopping = False

    def _stop(signum: int, frame: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    code = 0
    while not stopping:
        for part, proc in procs:
            if proc.poll() is not None:
                print(f"ecoswarm demo: {part.name} exited with {proc.returncode}; stopping",
                      file=sys.stderr)
                stopping, code = True, 1
        time.sleep(0.2)
    for _, proc in reversed(procs):
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    for part, proc in reversed(procs):
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            print(f"ecoswarm demo: {part.name} did not stop; killing it", file=sys.stderr)
            proc.kill()
    print("ecoswarm demo stopped.")
    return code
