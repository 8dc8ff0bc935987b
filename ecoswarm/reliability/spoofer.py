"""A spoofer process: a "vehicle" on a sysid that has no key, sending telemetry over UDP.

    python -m ecoswarm.reliability.spoofer --to 127.0.0.1:14550 --sysid 9 --rounds 40

Each round sends a HEARTBEAT (quadrotor, ArduPilot) and a GLOBAL_POSITION_INT twice: unsigned
and signed with a random key nobody holds; the rounds are ``1 / rate_hz`` apart. At the end it
prints what it sent as JSON, ``{"unsigned": N, "unknown_key": N}`` (frames), for a test to
compare with a receiver's counts. A GCS in keyed-only mode must drop all of them and never
show the sysid as a vehicle (tests/integration/test_gcs_keyed_only_process.py).
"""

from __future__ import annotations

import argparse
import json
import secrets
import socket
import sys
import time

from ecoswarm.reliability.signing_scenario import encoder, frames, spoof_telemetry
from ecoswarm_common.link_uri import parse_host_port
from ecoswarm_common.signing import UNKNOWN_KEY, UNSIGNED


def spoof(to: tuple[str, int], sysid: int, rounds: int, rate_hz: float) -> dict[str, int]:
    senders = {UNSIGNED: encoder(sysid, 1, None),
               UNKNOWN_KEY: encoder(sysid, 1, secrets.token_bytes(32))}
    sent = dict.fromkeys(senders, 0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for _ in range(rounds):
            for kind, mav in senders.items():
                for msg in spoof_telemetry(mav):
                    sock.sendto(frames(mav, msg, 1)[0], to)
                    sent[kind] += 1
            time.sleep(1.0 / rate_hz)
    return sent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ecoswarm.reliability.spoofer",
                                description=__doc__.split("\n")[0])
    p.add_argument("--to", required=True, metavar="HOST:PORT", help="the GCS's udpin address")
    p.add_argument("--sysid", type=int, default=9, help="the sysid to claim (9)")
    p.add_argument("--rounds", type=int, default=40, help="rounds of 4 frames (40)")
    p.add_argument("--rate-hz", type=float, default=10.0, help="rounds per second (10)")
    a = p.parse_args(argv)
    to = parse_host_port(a.to, "--to")
    print(json.dumps(spoof(to, a.sysid, a.rounds, a.rate_hz)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
