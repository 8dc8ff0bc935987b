"""The MAVLink mission protocol, vehicle side, for missions, fences and rally points.

Upload: MISSION_COUNT → MISSION_REQUEST_INT(seq) … MISSION_ITEM_INT(seq) … → MISSION_ACK.
An item from the future (one was lost) is answered by re-requesting the expected one; a
duplicate of an item already stored is ignored. A silent peer is re-asked every 0.25 s (wall
clock: link timeouts, not flight timeouts), well inside what clients wait before giving up
(QGC 1.5 s, MAVSDK 4 x 0.5 s), so the vehicle recovers a lost item (at 20% loss each way,
several times over) before the client abandons the transfer; after 20 unanswered requests
(5 s) the upload is cancelled with MAV_MISSION_OPERATION_CANCELLED. A resent last item
after the ACK (the ACK was lost) gets the ACK again. COUNT 0 clears.
Download: MISSION_REQUEST_LIST → MISSION_COUNT; MISSION_REQUEST_INT → MISSION_ITEM_INT and
the legacy MISSION_REQUEST → MISSION_ITEM (float degrees). Seq 0 of a mission is home.
Which items a mission may hold is the vehicle's verdict (firmware_sitl.mission.validate_items:
waypoints, spline waypoints, loiter unlimited/turns/time, delay, take-off, land, RTL and the
DO_/CONDITION_ items); a refusal becomes MAV_MISSION_UNSUPPORTED ("not supported" in the
reason), MAV_MISSION_UNSUPPORTED_FRAME ("frame") or MAV_MISSION_INVALID, with a STATUSTEXT.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink.fence import fence_from_items, items_from_fence
from firmware_sitl.types import CommandResult, MissionItem

M = mavlink2
Message = mavlink2.MAVLink_message
TIMEOUT_S = 0.25
RETRIES = 20
MAX_ITEMS = 700
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # x/y are latitude/longitude

Reply = Callable[[Message], None]


@dataclass(slots=True)
class _Upload:
    channel: object
    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_request_wall: float = 0.0
    retries: int = 0
    legacy: bool = False  # the peer sends MISSION_ITEM: ask with MISSION_REQUEST

    def request(self, seq: int) -> Message:
        if self.legacy:
            return M.MAVLink_mission_request_message(
                self.peer[0], self.peer[1], seq, self.mission_type)
        return M.MAVLink_mission_request_int_message(
            self.peer[0], self.peer[1], seq, self.mission_type)


@dataclass(slots=True)
class _Finished:
    channel: object
    peer: tuple[int, int]
    mission_type: int
    count: int
    ack: int
    wall: float


def _ack_for(result: CommandResult) -> int:
    """MAV_MISSION_RESULT for the store's verdict on a complete upload."""
    if result.accepted:
        return M.MAV_MISSION_ACCEPTED
    reason = result.reason.lower()
    if "frame" in reason:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if "not supported" in reason or "unsupported" in reason:
        return M.MAV_MISSION_UNSUPPORTED
    return M.MAV_MISSION_INVALID


class MissionStore:
    """Where one mission type lives: a getter of the full item list and a setter."""

    def __init__(
        self,
        get: Callable[[], tuple[MissionItem, ...]],
        put: Callable[[list[MissionItem]], CommandResult],
    ) -> None:
        self.get, self.put = get, put


def item_from_message(msg: Message) -> MissionItem:
    """A MissionItem from MISSION_ITEM_INT or MISSION_ITEM (int or float coordinates)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        if msg.frame in GLOBAL_FRAMES:
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        else:
            lat, lon = msg.x * 1e-4, msg.y * 1e-4  # local frames carry metres * 1e4
    else:
        lat, lon = float(msg.x), float(msg.y)
    return MissionItem(
        seq=msg.seq, command=msg.command, frame=msg.frame,
        params=(msg.param1, msg.param2, msg.param3, msg.param4),
        latitude_deg=lat, longitude_deg=lon, altitude_m=float(msg.z),
        autocontinue=bool(msg.autocontinue),
    )


def _finite_or_zero(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def message_from_item(
    item: MissionItem, target: tuple[int, int], mission_type: int, as_int: bool, current: int
) -> Message:
    """MISSION_ITEM_INT (as_int) or MISSION_ITEM for an item."""
    p = item.params
    common = (target[0], target[1], item.seq, item.frame, item.command,
              1 if item.seq == current else 0, int(item.autocontinue), p[0], p[1], p[2], p[3])
    if as_int:
        scale = 1e7 if item.frame in GLOBAL_FRAMES else 1e4
        x = int(round(_finite_or_zero(item.latitude_deg) * scale))
        y = int(round(_finite_or_zero(item.longitude_deg) * scale))
        return M.MAVLink_mission_item_int_message(*common, x, y, item.altitude_m, mission_type)
    return M.MAVLink_mission_item_message(
        *common, item.latitude_deg, item.longitude_deg, item.altitude_m, mission_type
    )


class MissionService:
    """Serves the mission protocol for one vehicle over any number of channels."""

    def __init__(
        self,
        stores: dict[int, MissionStore],
        current_seq: Callable[[], int],
        set_current: Callable[[int], CommandResult],
        say: Callable[[object, str], None],
    ) -> None:
        self.stores = stores
        self._current_seq = current_seq
        self._set_current = set_current
        self._say = say  # (channel, reason) -> STATUSTEXT to that channel
        self._uploads: dict[int, _Upload] = {}
        self._finished: dict[int, _Finished] = {}

    # -- dispatch ----------------------------------------------------------------------------
    def handle(self, channel: object, msg: Message, reply: Reply) -> None:
        kind = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if mtype not in self.stores and kind != "MISSION_SET_CURRENT":
            reply(self._ack(peer, M.MAV_MISSION_UNSUPPORTED, mtype))
            return
        if kind == "MISSION_COUNT":
            self._on_count(channel, peer, msg.count, mtype, reply)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(channel, peer, msg, reply)
        elif kind == "MISSION_REQUEST_LIST":
            reply(M.MAVLink_mission_count_message(peer[0], peer[1], len(self._items(mtype)), mtype))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(peer, msg.seq, mtype, kind == "MISSION_REQUEST_INT", reply)
        elif kind == "MISSION_CLEAR_ALL":
            result = self.stores[mtype].put([])
            self._uploads.pop(mtype, None)
            reply(self._ack(peer, M.MAV_MISSION_ACCEPTED if result.accepted else
                            M.MAV_MISSION_ERROR, mtype))
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)  # a refusal is said by the vehicle
            reply(M.MAVLink_mission_current_message(self._current_seq()))
        elif kind == "MISSION_ACK":
            up = self._uploads.get(mtype)
            if up is not None and up.peer == peer:  # the peer gave up on its upload
                del self._uploads[mtype]

    def _items(self, mtype: int) -> tuple[MissionItem, ...]:
        return self.stores[mtype].get()

    @staticmethod
    def _ack(peer: tuple[int, int], result: int, mtype: int) -> Message:
        return M.MAVLink_mission_ack_message(peer[0], peer[1], result, mtype)

    # -- upload -------------------------------------------------------------------------------
    def _on_count(self, channel: object, peer: tuple[int, int], count: int, mtype: int,
                  reply: Reply) -> None:
        now = time.monotonic()
        busy = self._uploads.get(mtype)
        if busy is not None and busy.peer != peer and busy.channel is not channel:
            reply(self._ack(peer, M.MAV_MISSION_DENIED, mtype))
            self._say(channel, "Mission upload refused: another upload is in progress")
            return
        self._finished.pop(mtype, None)
        if count == 0:
            self._uploads.pop(mtype, None)
            result = self.stores[mtype].put([])
            reply(self._ack(peer, M.MAV_MISSION_ACCEPTED if result.accepted else
                            M.MAV_MISSION_ERROR, mtype))
            return
        if count > MAX_ITEMS:
            reply(self._ack(peer, M.MAV_MISSION_NO_SPACE, mtype))
            self._say(channel, f"Mission upload refused: {count} items, at most {MAX_ITEMS}")
            return
        up = _Upload(channel, peer, mtype, count, last_request_wall=now)
        self._uploads[mtype] = up
        reply(up.request(0))

    def _on_item(self, channel: object, peer: tuple[int, int], msg: Message,
                 reply: Reply) -> None:
        mtype = msg.mission_type
        up = self._uploads.get(mtype)
        if up is None or up.peer != peer:
            done = self._finished.get(mtype)
            if done is not None and done.peer == peer and msg.seq == done.count - 1:
                reply(self._ack(peer, done.ack, mtype))  # our ACK was lost: say it again
            return
        up.legacy = msg.get_type() == "MISSION_ITEM"
        expected = len(up.items)
        if msg.seq < expected:
            return  # a duplicate of an item we have; our request for `expected` stands
        if msg.seq > expected:  # one went missing: ask for it again now
            reply(up.request(expected))
            up.last_request_wall = time.monotonic()
            return
        up.items.append(item_from_message(msg))
        up.retries = 0
        if len(up.items) < up.count:
            reply(up.request(expected + 1))
            up.last_request_wall = time.monotonic()
            return
        del self._uploads[mtype]
        result = self.stores[mtype].put(up.items)
        ack = _ack_for(result)  # a refusal: the store (the vehicle) has said why already
        self._finished[mtype] = _Finished(channel, peer, mtype, up.count, ack, time.monotonic())
        reply(self._ack(peer, ack, mtype))

    def tick(self, send: Callable[[object, Message], None]) -> None:
        """Re-request overdue items; cancel uploads whose peer went silent."""
        now = time.monotonic()
        for mtype, up in list(self._uploads.items()):
            if now - up.last_request_wall < TIMEOUT_S:
                continue
            if up.retries >= RETRIES or getattr(up.channel, "closed", False):
                del self._uploads[mtype]
                send(up.channel, self._ack(up.peer, M.MAV_MISSION_OPERATION_CANCELLED, mtype))
                self._say(up.channel, f"Mission upload cancelled: no item {len(up.items)} "
                                      f"after {RETRIES} requests")
                continue
            up.retries += 1
            up.last_request_wall = now
            send(up.channel, up.request(len(up.items)))

    # -- download -----------------------------------------------------------------------------
    def _on_request(self, peer: tuple[int, int], seq: int, mtype: int, as_int: bool,
                    reply: Reply) -> None:
        items = self._items(mtype)
        if not 0 <= seq < len(items):
            reply(self._ack(peer, M.MAV_MISSION_INVALID_SEQUENCE, mtype))
            return
        current = self._current_seq() if mtype == M.MAV_MISSION_TYPE_MISSION else -1
        reply(message_from_item(items[seq], peer, mtype, as_int, current))


def fence_store(get_fence: Callable[[], object], set_fence: Callable[[object], CommandResult],
                say: Callable[[str], None]) -> MissionStore:
    """A MissionStore that turns fence items into a Fence and back."""

    def put(items: list[MissionItem]) -> CommandResult:
        try:
            fence = fence_from_items(items)
        except ValueError as exc:
            say(f"Fence refused: {exc}")
            return CommandResult.refused(str(exc))
        return set_fence(fence)

    return MissionStore(lambda: items_from_fence(get_fence()), put)  # type: ignore[arg-type]
