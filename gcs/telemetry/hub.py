"""The telemetry hub: owns the links, the latest-state cache and the WebSocket subscribers.

Fan-out: a vehicle's snapshot is serialised once and put in every subscriber's outbox (one
slot per vehicle, the latest replacing one not yet sent, at most ``ws_rate_hz`` a second per
vehicle: gcs.telemetry.subscriber), on HEARTBEAT, GLOBAL_POSITION_INT and status changes.
Message waiters (``wait_for``) let the command layer await COMMAND_ACK and mission replies.
Signing (``signing_keys``, one key per vehicle sysid): each link signs and verifies with them
(gcs.telemetry.link, link id = the link's index); rejected frames are counted here per
vehicle and reason (``signing_view``) and never reach the state cache or the waiters. With
``keyed_only``, frames from a sysid without a key are dropped as well and counted per sysid
(``unknown_view``); subscribers get ``{"type": "rejected_sysid", "sysid", "rejected",
"total"}`` for each such sysid at most every ``UNKNOWN_PUBLISH_S`` while its count grows.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from ecoswarm_common.keys import KeyStore
from ecoswarm_common.signing import NO_KEY_REASONS, REASONS, fingerprint
from gcs.telemetry.link import MavLink
from gcs.telemetry.state import VehicleState
from gcs.telemetry.subscriber import SUBSCRIBER_QUEUE, Subscriber

__all__ = ["SUBSCRIBER_QUEUE", "Subscriber", "TelemetryHub", "load_signing_keys"]

UNKNOWN_PUBLISH_S = 0.5  # rejected-sysid counts go to the page at most this often
STREAMS_HZ = {M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 1.0,
              M.MAVLINK_MSG_ID_VFR_HUD: 0.5, M.MAVLINK_MSG_ID_SYS_STATUS: 0.2,
              M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.2, M.MAVLINK_MSG_ID_MISSION_CURRENT: 0.2}


def load_signing_keys(directory: Path | None) -> dict[int, bytes]:
    """The key store's keys by sysid ({} when signing is off); KeyStoreError if unusable."""
    return KeyStore(directory).load_all() if directory is not None else {}


class Waiter:
    def __init__(self, sysid: int, types: set[str], cond: Callable | None) -> None:
        self.sysid, self.types, self.cond = sysid, types, cond
        self.future: asyncio.Future = asyncio.get_running_loop().create_future()


class TelemetryHub:
    def __init__(self, uris: list[str], sysid: int = 255, compid: int = 190,
                 request_rate_hz: float = 10.0, heartbeat_hz: float = 1.0,
                 signing_keys: dict[int, bytes] | None = None,
                 keyed_only: bool = False) -> None:
        self.heartbeat_hz = heartbeat_hz
        self.signing_keys = dict(signing_keys or {})
        self.signing_rejected: dict[int, dict[str, int]] = {
            s: dict.fromkeys(REASONS, 0) for s in self.signing_keys}
        self.keyed_only = keyed_only
        # keyed-only: sysid without a key -> frames dropped by reason (at most 256 sysids)
        self.unknown_rejected: dict[int, dict[str, int]] = {}
        self._unknown_changed: set[int] = set()
        self._publish_pending = False
        self.uris = list(uris)
        self.sysid, self.compid = sysid, compid
        self.request_rate_hz = request_rate_hz
        self.links: list[MavLink] = []
        self.vehicles: dict[int, VehicleState] = {}
        self.vehicle_link: dict[int, MavLink] = {}
        self.subscribers: set[Subscriber] = set()
        self.waiters: list[Waiter] = []
        self.frame_hooks: list[Callable[[int, bytes, bool], None]] = []
        # (state, "armed" | "disarmed" on a change, else "heartbeat" on each HEARTBEAT)
        self.state_hooks: list[Callable[[VehicleState, str], None]] = []

    async def start(self) -> None:
        for i, uri in enumerate(self.uris):
            link = MavLink(uri, self.sysid, self.compid, self._on_message, self._on_frame,
                           self.heartbeat_hz, self.signing_keys, i, self._on_rejected,
                           self.keyed_only)
            link.start()
            self.links.append(link)

    async def stop(self) -> None:
        for link in self.links:
            await link.stop()
        self.links.clear()

    # -- incoming ----
    def _on_frame(self, sysid: int, raw: bytes, incoming: bool) -> None:
        for hook in self.frame_hooks:
            hook(sysid, raw, incoming)

    def _on_rejected(self, sysid: int, reason: str) -> None:
        if sysid not in self.signing_keys:  # keyed-only: a sysid without a key
            counts = self.unknown_rejected.setdefault(sysid, dict.fromkeys(NO_KEY_REASONS, 0))
            counts[reason] = counts.get(reason, 0) + 1
            self._unknown_changed.add(sysid)
            if not self._publish_pending:
                with contextlib.suppress(RuntimeError):  # no loop: nobody to tell
                    asyncio.get_running_loop().call_later(UNKNOWN_PUBLISH_S,
                                                          self._publish_unknown)
                    self._publish_pending = True
            return
        counts = self.signing_rejected.setdefault(sysid, dict.fromkeys(REASONS, 0))
        counts[reason] = counts.get(reason, 0) + 1

    def unknown_view(self) -> list[dict]:
        """Keyed-only rejections of sysids without a key: ``{"sysid", "rejected", "total"}``."""
        return [{"type": "rejected_sysid", "sysid": s, "rejected": dict(c),
                 "total": sum(c.values())} for s, c in sorted(self.unknown_rejected.items())]

    def _publish_unknown(self) -> None:
        self._publish_pending = False
        changed, self._unknown_changed = self._unknown_changed, set()
        for item in self.unknown_view():
            if item["sysid"] in changed:
                self.broadcast(item)

    def signing_view(self, sysid: int) -> dict:
        """The vehicle view's ``signing`` part: on/off, key fingerprint, rejections."""
        key = self.signing_keys.get(sysid)
        return {"enabled": key is not None,
                "fingerprint": fingerprint(key) if key is not None else None,
                "rejected": dict(self.signing_rejected.get(sysid, {}))}

    def _on_message(self, link: MavLink, msg: M.MAVLink_message) -> None:
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        kind = msg.get_type()
        for w in list(self.waiters):
            if (w.sysid == sysid and kind in w.types and not w.future.done()
                    and (w.cond is None or w.cond(msg))):
                w.future.set_result(msg)
        if sysid == 0 or sysid == self.sysid or compid != M.MAV_COMP_ID_AUTOPILOT1:
            return
        if kind == "HEARTBEAT" and msg.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER):
            return
        link.vehicles.add(sysid)
        now = time.monotonic()
        state = self.vehicles.get(sysid)
        if state is None:
            state = self.vehicles[sysid] = VehicleState(sysid, link.uri,
                                                        signing_view=self.signing_view)
            self.vehicle_link[sysid] = link
            self._request_streams(link, sysid)
        was_armed = state.armed
        if state.apply(msg, now):
            self.publish(state, now)
        if state.armed != was_armed or kind == "HEARTBEAT":
            event = "heartbeat" if state.armed == was_armed else \
                "armed" if state.armed else "disarmed"
            for hook in self.state_hooks:
                hook(state, event)

    def _request_streams(self, link: MavLink, sysid: int) -> None:
        if self.request_rate_hz <= 0:
            return
        link.target_sysid = sysid
        for msg_id, share in STREAMS_HZ.items():
            interval_us = 1e6 / (self.request_rate_hz * share)
            link.mav.command_long_send(sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                       interval_us, 0, 0, 0, 0, 0)

    # -- fan-out ----
    def publish(self, state: VehicleState, now: float | None = None) -> None:
        if not self.subscribers:
            return
        snap = state.snapshot(now)
        snap["server_time"] = time.time()
        text = json.dumps({"type": "vehicle", "vehicle": snap}, separators=(",", ":"))
        for sub in self.subscribers:
            sub.put_vehicle(state.sysid, text)

    def broadcast(self, payload: dict) -> None:
        text = json.dumps(payload, separators=(",", ":"))
        for sub in self.subscribers:
            sub.put(text)

    def subscribe(self, rate_hz: float = math.inf) -> Subscriber:
        """A new outbox (gcs.telemetry.subscriber), at most ``rate_hz`` snapshots a second of
        each vehicle, holding the current snapshot of every vehicle known."""
        sub = Subscriber(rate_hz)
        self.subscribers.add(sub)
        for state in self.vehicles.values():
            snap = state.snapshot()
            snap["server_time"] = time.time()
            sub.put_vehicle(state.sysid, json.dumps({"type": "vehicle", "vehicle": snap}))
        for item in self.unknown_view():
            sub.put(json.dumps(item, separators=(",", ":")))
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        self.subscribers.discard(sub)

    # -- waiting for replies ----
    async def wait_for(self, sysid: int, types: set[str], timeout_s: float,
                       cond: Callable | None = None) -> M.MAVLink_message | None:
        w = Waiter(sysid, types, cond)
        self.waiters.append(w)
        try:
            return await asyncio.wait_for(w.future, timeout_s)
        except TimeoutError:
            return None
        finally:
            self.waiters.remove(w)

    def expect(self, sysid: int, types: set[str], cond: Callable | None = None) -> Waiter:
        """Register a waiter before sending (so a fast reply is not missed); await .future."""
        w = Waiter(sysid, types, cond)
        self.waiters.append(w)
        return w

    def release(self, w: Waiter) -> None:
        if w in self.waiters:
            self.waiters.remove(w)
