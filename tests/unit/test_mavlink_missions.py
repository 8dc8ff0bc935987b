"""The mission protocol state machine, driven directly (no sockets, no vehicle)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import missions as ms
from firmware_sitl.mavlink.fence import fence_from_items, items_from_fence
from firmware_sitl.types import CommandResult, Fence, FenceCircle, FencePolygon, MissionItem

pytestmark = pytest.mark.unit
M = mavlink2


class Peer:
    """Builds client messages from (sysid 255, compid 190) and records the replies."""

    def __init__(self) -> None:
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.replies: list = []

    def msg(self, m):  # give the message its source ids
        parsed = self.mav.parse_buffer(m.pack(self.mav))
        return parsed[0]

    def last(self):
        return self.replies[-1]


def service(store: list) -> tuple[ms.MissionService, list[str]]:
    said: list[str] = []

    def put(items: list[MissionItem]) -> CommandResult:
        store[:] = items
        return CommandResult.ok()

    svc = ms.MissionService({0: ms.MissionStore(lambda: tuple(store), put)},
                            current_seq=lambda: 0, set_current=lambda s: CommandResult.ok(),
                            say=lambda ch, text: said.append(text))
    return svc, said


def item(seq: int, lat: float = 44.0) -> M.MAVLink_mission_item_int_message:
    return M.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0,
                                              round(lat * 1e7), 260000000, 10.0 + seq, 0)


def test_upload_in_order_then_download_int_and_legacy() -> None:
    store: list = []
    svc, _ = service(store)
    p = Peer()
    svc.handle("ch", p.msg(M.MAVLink_mission_count_message(1, 1, 3, 0)), p.replies.append)
    for seq in range(3):
        assert p.last().get_type() == "MISSION_REQUEST_INT" and p.last().seq == seq
        svc.handle("ch", p.msg(item(seq)), p.replies.append)
    assert p.last().get_type() == "MISSION_ACK" and p.last().type == M.MAV_MISSION_ACCEPTED
    assert [it.altitude_m for it in store] == [10.0, 11.0, 12.0]
    svc.handle("ch", p.msg(M.MAVLink_mission_request_list_message(1, 1, 0)), p.replies.append)
    assert p.last().count == 3
    svc.handle("ch", p.msg(M.MAVLink_mission_request_message(1, 1, 2, 0)), p.replies.append)
    assert p.last().get_type() == "MISSION_ITEM" and p.last().x == pytest.approx(44.0)
    svc.handle("ch", p.msg(M.MAVLink_mission_request_int_message(1, 1, 9, 0)), p.replies.append)
    assert p.last().type == M.MAV_MISSION_INVALID_SEQUENCE


def test_out_of_sequence_and_duplicates_and_lost_ack() -> None:
    store: list = []
    svc, _ = service(store)
    p = Peer()
    svc.handle("ch", p.msg(M.MAVLink_mission_count_message(1, 1, 3, 0)), p.replies.append)
    svc.handle("ch", p.msg(item(0)), p.replies.append)
    svc.handle("ch", p.msg(item(2)), p.replies.append)  # item 1 lost on the way
    assert p.last().get_type() == "MISSION_REQUEST_INT" and p.last().seq == 1
    n = len(p.replies)
    svc.handle("ch", p.msg(item(0)), p.replies.append)  # a late duplicate: ignored
    assert len(p.replies) == n
    svc.handle("ch", p.msg(item(1)), p.replies.append)
    svc.handle("ch", p.msg(item(2)), p.replies.append)
    assert p.last().get_type() == "MISSION_ACK"
    svc.handle("ch", p.msg(item(2)), p.replies.append)  # client missed the ACK: resent
    assert p.last().get_type() == "MISSION_ACK" and len(store) == 3


def test_silent_peer_is_re_asked_then_cancelled(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [1000.0]
    monkeypatch.setattr(ms.time, "monotonic", lambda: now[0])
    store: list = []
    svc, said = service(store)
    p = Peer()
    svc.handle("ch", p.msg(M.MAVLink_mission_count_message(1, 1, 2, 0)), p.replies.append)
    sent: list = []
    for _ in range(ms.RETRIES):
        now[0] += ms.TIMEOUT_S + 0.01
        svc.tick(lambda ch, m: sent.append(m))
    assert [m.get_type() for m in sent] == ["MISSION_REQUEST_INT"] * ms.RETRIES
    now[0] += ms.TIMEOUT_S + 0.01
    svc.tick(lambda ch, m: sent.append(m))
    assert sent[-1].get_type() == "MISSION_ACK"
    assert sent[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    assert said and "cancelled" in said[-1]


def test_count_zero_clears_and_second_uploader_denied() -> None:
    store: list = [MissionItem(0, 16)]
    svc, said = service(store)
    a, b = Peer(), Peer()
    b.mav.srcSystem = 254
    svc.handle("ch-a", a.msg(M.MAVLink_mission_count_message(1, 1, 0, 0)), a.replies.append)
    assert a.last().type == M.MAV_MISSION_ACCEPTED and store == []
    svc.handle("ch-a", a.msg(M.MAVLink_mission_count_message(1, 1, 2, 0)), a.replies.append)
    svc.handle("ch-b", b.msg(M.MAVLink_mission_count_message(1, 1, 2, 0)), b.replies.append)
    assert b.last().type == M.MAV_MISSION_DENIED and "another upload" in said[-1]
    svc.handle("ch-a", a.msg(M.MAVLink_mission_count_message(1, 1, 2, 7)), a.replies.append)
    assert a.last().type == M.MAV_MISSION_UNSUPPORTED  # no such mission type here


def test_fence_items_round_trip_and_errors() -> None:
    fence = Fence(
        inclusion_polygons=(FencePolygon(((44.0, 26.0), (44.0, 26.1), (44.1, 26.1))),),
        exclusion_polygons=(FencePolygon(((44.01, 26.01), (44.01, 26.02), (44.02, 26.02),
                                          (44.02, 26.01))),),
        exclusion_circles=(FenceCircle(44.05, 26.05, 12.5),),
    )
    items = list(items_from_fence(fence))
    assert [it.command for it in items] == [5001] * 3 + [5002] * 4 + [5004]
    assert fence_from_items(items) == fence
    with pytest.raises(ValueError, match="cut short"):
        fence_from_items(items[:2])
    with pytest.raises(ValueError, match="radius"):
        fence_from_items([MissionItem(0, 5004, 6, (0.0, 0, 0, 0), 44.0, 26.0)])
    with pytest.raises(ValueError, match="not a fence item"):
        fence_from_items([MissionItem(0, 16, 6, (0, 0, 0, 0), 44.0, 26.0)])


def test_legacy_upload_is_answered_with_legacy_requests_and_set_current() -> None:
    store: list = []
    current: list[int] = []

    def put(items: list[MissionItem]) -> CommandResult:
        store[:] = items
        return CommandResult.ok()

    def set_current(seq: int) -> CommandResult:
        current.append(seq)
        return CommandResult.ok()

    svc = ms.MissionService({0: ms.MissionStore(lambda: tuple(store), put)},
                            current_seq=lambda: current[-1] if current else 0,
                            set_current=set_current, say=lambda ch, text: None)
    p = Peer()
    svc.handle("ch", p.msg(M.MAVLink_mission_count_message(1, 1, 2, 0)), p.replies.append)
    for seq in range(2):
        svc.handle("ch", p.msg(M.MAVLink_mission_item_message(
            1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, 44.5, 26.5, 20.0, 0)), p.replies.append)
        if seq == 0:
            assert p.last().get_type() == "MISSION_REQUEST"  # the peer speaks MISSION_ITEM
    assert p.last().type == M.MAV_MISSION_ACCEPTED
    assert store[1].latitude_deg == pytest.approx(44.5) and store[1].frame == 3
    svc.handle("ch", p.msg(M.MAVLink_mission_set_current_message(1, 1, 1)), p.replies.append)
    assert current == [1] and p.last().get_type() == "MISSION_CURRENT" and p.last().seq == 1
