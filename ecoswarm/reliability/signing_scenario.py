"""The signing scenario: two keyed SITL vehicles, companion and GCS, and a foreign process.

Wiring (one key store, ``sysid<N>.key`` for N = 1, 2)::

    SITL 1, 2 (TCP) <- companion --gcs udp:TAP -> FaultProxy (no faults) -> GCS udpin:U

The proxy's tap keeps every frame it passes (both directions, ``WireCapture``), so the
attacker can replay genuine signed frames captured on the wire. Legit commands go through
the GCS REST API; the foreign process (pymavlink, sysid 250, or claiming sysid 1) sends
unsigned, wrongly signed and replayed frames to each hop: the SITL's TCP port, the
companion's GCS-side UDP port and the GCS's udpin port. Each hop's rejection counter is read
where that hop publishes it: the SITL's "Signing: rejected N" STATUSTEXT, the companion's
/health ``signing``, the GCS's /signing. Used by tests/integration/test_signing_end_to_end.py
and ecoswarm.reliability.signing.
"""

from __future__ import annotations

import math
import os
import re
import secrets
import socket
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ecoswarm.faultproxy import TO_TARGET, FaultProxy
from ecoswarm.reliability.stack import Stack, StackError, wait_until
from ecoswarm_common.keys import ensure_keys
from ecoswarm_common.signing import configure_outgoing, refresh_timestamp
from firmware_sitl.testing import start_sitl

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402 - after MAVLINK20
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

SYSIDS = (1, 2)
FOREIGN_SYSID = 250
REJECTED_TEXT = re.compile(r"Signing: rejected (\d+)")
COPIES = 5  # each attack frame is sent this many times (fresh sequence numbers)


class WireCapture:
    """The newest KEEP frames a fault-free FaultProxy passed between companion and GCS:
    ``to_gcs`` (companion -> GCS) and ``to_companion``; its ``tap`` callback."""

    KEEP = 20_000

    def __init__(self) -> None:
        self.to_gcs: deque[bytes] = deque(maxlen=self.KEEP)
        self.to_companion: deque[bytes] = deque(maxlen=self.KEEP)

    def __call__(self, direction: str, frame: bytes) -> None:
        (self.to_gcs if direction == TO_TARGET else self.to_companion).append(frame)

    @staticmethod
    def find(frames: deque[bytes], match: Callable[[M.MAVLink_message], bool]) -> bytes | None:
        """The newest captured frame whose decoded message satisfies ``match(msg)``."""
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        found = None
        for raw in list(frames):
            for msg in parser.parse_buffer(raw) or []:
                if msg.get_type() != "BAD_DATA" and match(msg):
                    found = bytes(msg.get_msgbuf())
        return found


class SignedStack(Stack):
    """Two keyed SITL vehicles, companion and GCS sharing one key store; the companion's GCS
    link goes through a fault-free FaultProxy whose tap keeps the frames (``capture``)."""

    def __init__(self, state_dir: Path, speedup: float = 5.0) -> None:
        super().__init__(state_dir, speedup)
        self.key_dir = state_dir / "keys"
        self.capture = WireCapture()
        self.tap: FaultProxy | None = None

    def start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        ensure_keys(self.key_dir, list(SYSIDS))
        self.sitl = start_sitl(instances=len(SYSIDS), speedup=self.speedup,
                               params=self.sitl_params, state_dir=self.dir / "sitl",
                               extra_args=["--signing-keys", str(self.key_dir), "--spacing", "5"])
        self.tap = FaultProxy.udp(("127.0.0.1", self.udp_port), tap=self.capture).start()
        self.start_companion()
        self.start_gcs()

    def start_companion(self) -> float:
        assert self.sitl is not None and self.tap is not None
        cmd = [sys.executable, "-m", "ecoswarm.cli", "companion", "--gcs",
               f"udp:127.0.0.1:{self.tap.port}", "--api", f"127.0.0.1:{self.api_port}",
               "--state-dir", str(self.companion_dir), "--speedup", str(self.speedup),
               "--signing-keys", str(self.key_dir)]
        for inst in self.sitl.instances:
            cmd += ["--autopilot", inst.pymavlink_url]
        return self._spawn("companion", cmd, {}, self.companion_url)

    def start_gcs(self) -> float:
        cmd = [sys.executable, "-m", "ecoswarm.cli", "gcs", "--port", str(self.gcs_port),
               "--state-dir", str(self.gcs_dir), "--link", f"udpin:127.0.0.1:{self.udp_port}",
               "--signing-keys", str(self.key_dir)]
        env = {"ECOSWARM_GCS_HEARTBEAT_HZ": str(self.gcs_heartbeat_hz)}
        return self._spawn("gcs", cmd, env, self.gcs_url)

    def stop(self) -> None:
        super().stop()
        if self.tap is not None:
            self.tap.stop()


# -- the foreign process ---------------------------------------------------------------------
def encoder(sysid: int, compid: int, key: bytes | None) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        configure_outgoing(mav, key, 7)
    return mav


def frames(mav: M.MAVLink, msg: M.MAVLink_message, copies: int = COPIES) -> list[bytes]:
    """``copies`` packings of ``msg`` (fresh sequence numbers and signing timestamps)."""
    out = []
    for _ in range(copies):
        refresh_timestamp(mav)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def arm_msg(target: int) -> M.MAVLink_message:
    return M.MAVLink_command_long_message(target, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                          1, 0, 0, 0, 0, 0, 0)


def mode_msg(target: int, mode: int) -> M.MAVLink_message:
    return M.MAVLink_command_long_message(target, 1, M.MAV_CMD_DO_SET_MODE, 0,
                                          M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, 0, 0, 0, 0,
                                          0)


def takeoff_msg(target: int) -> M.MAVLink_message:
    return M.MAVLink_command_long_message(target, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0,
                                          math.nan, 0, 0, 20.0)


def setpoint_msg(target: int) -> M.MAVLink_message:
    """Fly 40 m north of the EKF origin (position only, GUIDED)."""
    return M.MAVLink_set_position_target_local_ned_message(
        0, target, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, 40.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)


def spoof_telemetry(mav: M.MAVLink) -> list[M.MAVLink_message]:
    """A "vehicle 1" that is disarmed, in LAND, 4000 km away."""
    return [M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9,
                                        M.MAV_STATE_ACTIVE, 3),
            M.MAVLink_global_position_int_message(0, int(10.0 * 1e7), int(10.0 * 1e7),
                                                  50_000, 30_000, 0, 0, 0, 0)]


@dataclass(frozen=True, slots=True)
class AttackResult:
    """One attack at one hop: frames sent, how many that hop counted as rejected, and whether
    anything happened that the vehicle or the GCS was not told to do."""

    hop: str  # "sitl", "companion", "gcs"
    attack: str  # e.g. "unsigned arm"
    sent: int
    rejected: int
    effect: bool


@dataclass(frozen=True, slots=True)
class ScenarioResult:
    legit: dict[str, bool]  # "vehicle 1 take-off ..." -> accepted and done
    baseline_rejected: dict[str, int]  # hop -> frames rejected before any attack (legit)
    attacks: tuple[AttackResult, ...]
    safe: bool  # vehicle 2 still disarmed, vehicle 1 still GUIDED near where it was
    notes: tuple[str, ...]


def _distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    dlat = math.radians(b[0] - a[0])
    dlon = math.radians(b[1] - a[1]) * math.cos(math.radians(a[0]))
    return 6_371_000.0 * math.hypot(dlat, dlon)


class Scenario:
    """Drives a started SignedStack: legit commands through the GCS, then the attacks."""

    def __init__(self, stack: SignedStack, copies: int = COPIES) -> None:
        assert stack.sitl is not None and stack.tap is not None
        self.stack = stack
        self.copies = copies
        self.tap, self.capture = stack.tap, stack.capture
        self.gcs = stack.client(timeout_s=30.0)
        self.comp = stack.companion()
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sitl: dict[int, mavutil.mavfile] = {}
        for inst in stack.sitl.instances:
            conn = mavutil.mavlink_connection(inst.pymavlink_url, source_system=FOREIGN_SYSID,
                                              source_component=190)
            if conn.wait_heartbeat(timeout=20) is None:
                raise StackError(f"no heartbeat from SITL sysid {inst.sysid}")
            self.sitl[inst.sysid] = conn
        self.sitl_rejected = dict.fromkeys(self.sitl, 0)
        self.sitl_acks = dict.fromkeys(self.sitl, 0)
        self.notes: list[str] = []
        self.home_v1: tuple[float, float] | None = None

    def close(self) -> None:
        for conn in self.sitl.values():
            conn.close()
        self.udp.close()
        self.gcs.close()
        self.comp.close()

    # -- views -----------------------------------------------------------------------------
    def vehicle(self, sysid: int) -> dict:
        r = self.gcs.get(f"/vehicles/{sysid}")
        r.raise_for_status()
        return r.json()

    def gcs_rejected(self, sysid: int) -> int:
        rows = self.gcs.get("/signing").json()["vehicles"]
        return sum(next((r["rejected"] for r in rows if r["sysid"] == sysid), {}).values())

    def companion_rejected(self, sysid: int) -> int:
        view = self.comp.get("/health").json()["signing"]
        return sum(view.get(str(sysid), {}).get("rejected", {}).values())

    def _read_sitl(self, sysid: int, until: int, timeout_s: float) -> int:
        """Read the SITL connection (STATUSTEXT counts, COMMAND_ACKs to the foreign sysid)
        until the vehicle has said it rejected ``until`` frames, or ``timeout_s``."""
        conn = self.sitl[sysid]
        deadline = time.monotonic() + timeout_s
        while self.sitl_rejected[sysid] < until and time.monotonic() < deadline:
            msg = conn.recv_match(type=["STATUSTEXT", "COMMAND_ACK"], blocking=True,
                                  timeout=0.3)
            if msg is None:
                continue
            if msg.get_type() == "COMMAND_ACK":
                if msg.target_system == FOREIGN_SYSID:
                    self.sitl_acks[sysid] += 1
                continue
            m = REJECTED_TEXT.match(msg.text)
            if m:
                self.sitl_rejected[sysid] = max(self.sitl_rejected[sysid], int(m.group(1)))
        return self.sitl_rejected[sysid]

    def rejected(self, hop: str, sysid: int, until: int = 0, timeout_s: float = 0.0) -> int:
        if hop == "sitl":
            return self._read_sitl(sysid, until, timeout_s)
        read = self.companion_rejected if hop == "companion" else self.gcs_rejected
        deadline = time.monotonic() + timeout_s
        while True:
            n = read(sysid)
            if n >= until or time.monotonic() >= deadline:
                return n
            time.sleep(0.2)

    def safe(self) -> bool:
        """Vehicle 2 disarmed in GUIDED; vehicle 1 armed in GUIDED within 5 m of where it
        hovered; the GCS shows both truthfully (no spoofed mode, arming or position)."""
        v1, v2 = self.vehicle(1), self.vehicle(2)
        ok = (not v2["armed"] and v2["mode"] == "GUIDED" and v1["armed"]
              and v1["mode"] == "GUIDED" and v1["lat"] is not None)
        if ok and self.home_v1 is not None:
            ok = _distance_m(self.home_v1, (v1["lat"], v1["lon"])) < 5.0
        return ok

    # -- legit -----------------------------------------------------------------------------
    def command(self, sysid: int, body: dict, timeout_s: float = 60.0) -> bool:
        """A command through the GCS REST API, retried while the vehicle is not ready."""
        def accepted() -> bool:
            r = self.gcs.post(f"/vehicles/{sysid}/commands", json=body)
            return r.status_code == 200 and r.json()["result"] in ("ACCEPTED", "IN_PROGRESS")

        try:
            wait_until(accepted, timeout_s, f"vehicle {sysid} {body}", poll_s=1.0)
        except StackError as exc:
            self.notes.append(str(exc))
            return False
        return True

    def legit(self) -> dict[str, bool]:
        for s in SYSIDS:
            wait_until(lambda s=s: self.vehicle(s)["gps_fix"] >= 3
                       and self.vehicle(s)["signing"]["enabled"], 60, f"vehicle {s} in GCS")
        out = {"vehicle 1 take-off 5 m (GUIDED, arm, NAV_TAKEOFF)":
               self.command(1, {"kind": "takeoff", "alt_m": 5})}
        try:
            wait_until(lambda: (self.vehicle(1)["relative_alt_m"] or 0) > 4.0, 60,
                       "vehicle 1 at 4 m")
            out["vehicle 1 reached 4 m"] = True
        except StackError as exc:
            self.notes.append(str(exc))
            out["vehicle 1 reached 4 m"] = False
        out["vehicle 2 mode GUIDED"] = self.command(2, {"kind": "mode", "mode": "GUIDED"})
        out["vehicle 2 arm"] = self.command(2, {"kind": "arm"})
        out["vehicle 2 disarm"] = self.command(2, {"kind": "disarm"})
        try:
            wait_until(lambda: not self.vehicle(2)["armed"], 30, "vehicle 2 disarmed")
        except StackError as exc:
            self.notes.append(str(exc))
            out["vehicle 2 disarm"] = False
        v1 = self.vehicle(1)
        self.home_v1 = (v1["lat"], v1["lon"])
        return out

    def baseline(self) -> dict[str, int]:
        """Frames each hop rejected so far, all vehicles: legit traffic only, so 0 is right
        (the SITL's count is whatever it said within 1.5 s)."""
        return {hop: sum(self.rejected(hop, s, 1 if hop == "sitl" else 0, 1.5)
                         for s in SYSIDS) for hop in ("sitl", "companion", "gcs")}

    # -- attacks ---------------------------------------------------------------------------
    def send(self, hop: str, sysid: int, raw: bytes) -> None:
        if hop == "sitl":
            self.sitl[sysid].write(raw)
        elif hop == "companion":
            assert self.tap is not None and self.tap.udp_clients
            self.udp.sendto(raw, self.tap.udp_clients[-1])
        else:
            self.udp.sendto(raw, ("127.0.0.1", self.stack.udp_port))

    def attack(self, hop: str, name: str, sysid: int, raws: list[bytes]) -> AttackResult:
        before = self.rejected(hop, sysid)
        acks = self.sitl_acks.get(sysid, 0)
        for raw in raws:
            self.send(hop, sysid, raw)
            time.sleep(0.05)
        after = self.rejected(hop, sysid, before + len(raws), timeout_s=10.0)
        time.sleep(0.5)  # let an accepted command show (none should)
        if hop == "sitl":
            self._read_sitl(sysid, 0, 0.5)
        effect = not self.safe() or self.sitl_acks.get(sysid, 0) > acks
        return AttackResult(hop, name, len(raws), after - before, effect)

    def attacks(self) -> list[AttackResult]:
        foreign = encoder(FOREIGN_SYSID, 190, None)
        wrong = encoder(FOREIGN_SYSID, 190, secrets.token_bytes(32))
        cap = self.capture
        arm_v2 = cap.find(cap.to_companion, lambda m: m.get_type() == "COMMAND_LONG"
                          and m.command == 400 and m.param1 == 1 and m.target_system == 2)
        hb_v1 = cap.find(cap.to_gcs, lambda m: m.get_type() == "HEARTBEAT"
                         and m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
        if arm_v2 is None or hb_v1 is None:
            raise StackError("the tap did not capture a signed arm for vehicle 2 and a "
                             "heartbeat of vehicle 1")
        results = []
        n = self.copies
        for hop in ("sitl", "companion"):
            for name, sysid, raws in (
                    ("unsigned arm", 2, frames(foreign, arm_msg(2), n)),
                    ("unsigned mode LAND", 1, frames(foreign, mode_msg(1, 9), n)),
                    ("unsigned take-off", 2, frames(foreign, takeoff_msg(2), n)),
                    ("unsigned setpoint 40 m", 1, frames(foreign, setpoint_msg(1), n)),
                    ("wrong-key arm", 2, frames(wrong, arm_msg(2), n)),
                    ("wrong-key mode LAND", 1, frames(wrong, mode_msg(1, 9), n)),
                    ("replayed genuine arm", 2, [arm_v2] * n)):
                results.append(self.attack(hop, name, sysid, raws))
        spoof = encoder(1, 1, None)
        spoof_wrong = encoder(1, 1, secrets.token_bytes(32))
        for name, raws in (
                ("unsigned telemetry as sysid 1",
                 [r for m in spoof_telemetry(spoof) for r in frames(spoof, m, n)]),
                ("wrong-key telemetry as sysid 1",
                 [r for m in spoof_telemetry(spoof) for r in frames(spoof_wrong, m, n)]),
                ("replayed genuine heartbeat", [hb_v1] * n)):
            results.append(self.attack("gcs", name, 1, raws))
        return results


def run_scenario(state_dir: Path, speedup: float = 5.0, copies: int = COPIES) -> ScenarioResult:
    """Start the stack, fly the legit part, run every attack (each frame ``copies`` times),
    stop; the results."""
    with SignedStack(state_dir, speedup) as stack:
        sc = Scenario(stack, copies)
        try:
            legit = sc.legit()
            baseline = sc.baseline()
            attacks = sc.attacks()
            return ScenarioResult(legit, baseline, tuple(attacks), sc.safe(), tuple(sc.notes))
        finally:
            sc.close()
