"""The router's signing gate: which frames may pass, by MAVLink 2 signature, per vehicle key.

One key per vehicle (sysid N, from the shared key store). A frame from an autopilot link
must verify with the key of its source sysid; a frame from a GCS link addressed to vehicle N
must verify with key N; a broadcast frame may reach each keyed vehicle whose key verifies it
(an unsigned broadcast reaches none of them). Vehicles without a key are not gated at all.
Rejections are counted per vehicle and reason (``unsigned``, ``bad_signature``, ``replay``).
The gate is shared by every reader thread, hence the lock.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from companion.link import Frame
from ecoswarm_common.signing import (
    BAD_SIGNATURE,
    UNSIGNED,
    UNSIGNED_ALLOWED,
    SignatureChecker,
    fingerprint,
    is_signed,
    signature_valid,
)


@dataclass(frozen=True, slots=True)
class Verdict:
    """What a frame from a GCS link may do.

    ``verified``: it passed the check of its target's key (or its target has no key), so the
    companion may act on it; ``keyed_sysids``: the keyed vehicles it may be forwarded to;
    ``broadcast``: it has no target system."""

    verified: bool
    keyed_sysids: frozenset[int]
    broadcast: bool


class SigningGate:
    def __init__(self, keys: dict[int, bytes] | None = None) -> None:
        self.keys = dict(keys or {})
        self._checkers = {s: SignatureChecker(k) for s, k in self.keys.items()}
        self._lock = threading.Lock()

    @property
    def enabled(self) -> bool:
        return bool(self.keys)

    def keyed(self, sysid: int) -> bool:
        return sysid in self.keys

    def from_autopilot(self, frame: Frame) -> bool:
        """Whether a frame an autopilot link delivered is genuine (its source's key)."""
        checker = self._checkers.get(frame.src_system)
        if checker is None:
            return True
        with self._lock:
            return checker.check(frame.raw, frame.msg_id, is_signed(frame.raw)) is None

    def from_gcs(self, frame: Frame) -> Verdict:
        raw, msg = frame.raw, frame.msg
        target = getattr(msg, "target_system", 0) if msg is not None else 0
        signed = is_signed(raw)
        if not signed and frame.msg_id in UNSIGNED_ALLOWED:
            return Verdict(True, frozenset(self.keys), not target)
        with self._lock:
            if target:
                checker = self._checkers.get(target)
                if checker is None:
                    return Verdict(True, frozenset(), False)  # no key: as before
                ok = checker.check(raw, frame.msg_id, signed) is None
                return Verdict(ok, frozenset({target}) if ok else frozenset(), False)
            if not signed:
                for checker in self._checkers.values():
                    checker.reject(UNSIGNED)
                return Verdict(False, frozenset(), True)
            matching = [s for s, k in self.keys.items() if signature_valid(k, raw)]
            if not matching:
                for checker in self._checkers.values():
                    checker.reject(BAD_SIGNATURE)
                return Verdict(False, frozenset(), True)
            fresh = frozenset(s for s in matching if self._checkers[s].check_fresh(raw) is None)
            return Verdict(bool(fresh), fresh, True)

    def view(self) -> dict[str, dict]:
        """Per keyed sysid: fingerprint and rejections by reason (for /health)."""
        with self._lock:
            return {str(s): {"fingerprint": fingerprint(self.keys[s]),
                             "rejected": dict(c.reasons)}
                    for s, c in sorted(self._checkers.items())}
