"""MAVLink routing between autopilot links and GCS links, as mavlink-router does.

Every frame is forwarded byte for byte from the reader thread that received it (no queue, no
re-encoding: signatures and sequence numbers survive). Rules:

- a frame from a GCS link goes to every other link (autopilots and other GCSs);
- a frame from an autopilot link goes to every GCS link (not to the other autopilots: on a
  57600-baud radio one vehicle's telemetry would starve the other's setpoints);
- a frame with a non-zero ``target_system`` goes only to links where that system was heard
  (to every eligible link while it has not been heard anywhere), so each destination gets one
  copy and replies addressed to the companion (the vehicle's sysid, component 191) stay here;
- frames addressed to the companion's own component (``target_component`` = 191) stop here;
- SETUP_SIGNING is never forwarded (the guide's signing rule: keys do not travel);
- with signing keys (companion.signing_gate), a frame that fails its key check is dropped
  before anything else (no forwarding, no route learning, no local handling), and a keyed
  autopilot gets a GCS frame only if that vehicle's key verified it.
Frames the companion itself needs are handed to ``on_local(link, frame)`` after forwarding.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link import Frame, Link
from companion.signing_gate import SigningGate, Verdict

M = mavlink2
COMPANION_COMPID = M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
NEVER_FORWARD = frozenset({M.MAVLINK_MSG_ID_SETUP_SIGNING})


class Router:
    def __init__(self, on_local: Callable[[Link, Frame], None] | None = None,
                 gate: SigningGate | None = None) -> None:
        self._links: list[Link] = []
        self._seen: dict[int, set[Link]] = {}  # sysid -> links it was heard on
        self._ap_sysids: dict[Link, frozenset[int]] = {}  # autopilot link -> sysids heard
        self.gate = gate or SigningGate()
        self._lock = threading.Lock()
        self._on_local = on_local
        self.forwarded = 0
        self.dropped_signing = 0

    @property
    def links(self) -> list[Link]:
        return list(self._links)

    def add(self, link: Link) -> None:
        with self._lock:
            self._links.append(link)

    def links_of(self, sysid: int) -> list[Link]:
        return list(self._seen.get(sysid, ()))

    def handle(self, src: Link, frame: Frame) -> None:
        """The reader threads' callback: check, learn the route, forward, hand over locally."""
        verdict = None
        local = True
        if self.gate.enabled:
            if src.role == "autopilot":
                if not self.gate.from_autopilot(frame):
                    return
            else:
                verdict = self.gate.from_gcs(frame)
                local = verdict.verified or (verdict.broadcast and self._unkeyed_autopilot())
                if not verdict.verified and self.gate.keyed(frame.src_system):
                    return  # a forged keyed source: no route, nowhere to go
        seen = self._seen.get(frame.src_system)
        if seen is None or src not in seen:
            with self._lock:
                self._seen.setdefault(frame.src_system, set()).add(src)
                if src.role == "autopilot":  # replaced, never mutated: read without the lock
                    self._ap_sysids[src] = self._ap_sysids.get(src, frozenset()) | {
                        frame.src_system}
        self._forward(src, frame, verdict)
        if self._on_local is not None and local:
            self._on_local(src, frame)

    def _unkeyed_autopilot(self) -> bool:
        """Whether some autopilot link carries a vehicle without a key (it takes unsigned)."""
        return any(not any(self.gate.keyed(s) for s in sysids)
                   for sysids in list(self._ap_sysids.values()))

    def _may_reach(self, ln: Link, verdict: Verdict) -> bool:
        """Whether a checked GCS frame may go to link ``ln`` (keyed autopilots: if verified)."""
        if ln.role != "autopilot":
            return True
        sysids = self._ap_sysids.get(ln)
        if not sysids:
            return False  # not heard yet: it may have a key
        keyed = {s for s in sysids if self.gate.keyed(s)}
        return not keyed or bool(keyed & verdict.keyed_sysids)

    def _forward(self, src: Link, frame: Frame, verdict: Verdict | None = None) -> None:
        if frame.msg_id in NEVER_FORWARD:
            self.dropped_signing += 1
            return
        msg = frame.msg
        target = getattr(msg, "target_system", 0) if msg is not None else 0
        comp = getattr(msg, "target_component", 0) if msg is not None else 0
        if comp == COMPANION_COMPID and target not in (0,) and src.role == "gcs":
            return  # for us only
        if src.role == "autopilot":
            eligible = [ln for ln in self._links if ln.role == "gcs"]
            if target:
                eligible += [ln for ln in self._seen.get(target, ()) if ln.role == "autopilot"
                             and ln is not src]
        else:
            eligible = [ln for ln in self._links if ln is not src]
        if target:
            where = self._seen.get(target)
            if where:  # heard somewhere: only there (nothing if only behind ``src``)
                eligible = [ln for ln in eligible if ln in where]
        if verdict is not None:
            eligible = [ln for ln in eligible if self._may_reach(ln, verdict)]
        for ln in eligible:
            ln.send(frame.raw)
            self.forwarded += 1

    def send_to_system(self, sysid: int, raw: bytes) -> bool:
        """A frame the companion made, to the autopilot link(s) of ``sysid``."""
        links = [ln for ln in self._seen.get(sysid, ()) if ln.role == "autopilot"]
        for ln in links:
            ln.send(raw)
        return bool(links)

    def send_to_gcs(self, raw: bytes) -> None:
        for ln in self._links:
            if ln.role == "gcs":
                ln.send(raw)
