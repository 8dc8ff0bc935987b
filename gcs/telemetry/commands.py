"""Commands with acknowledgement (COMMAND_LONG/INT, resent every 0.5 s) and mission upload.

ArduCopter conventions (GUIDE §2): take-off is GUIDED then NAV_TAKEOFF (param7 = relative
altitude); go-to is DO_REPOSITION as COMMAND_INT; a mission is COUNT → REQUEST(_INT) → ITEM_INT
… → ACK with seq 0 = home; start = GUIDED, arm, AUTO.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.core.errors import CommandRejected, VehicleTimeout, VehicleUnavailable
from gcs.telemetry.hub import TelemetryHub

RESEND_S = 0.5
MISSION_TIMEOUT_S = 1.5
MISSION_RETRIES = 5
LEFT_GROUND_S = 2.0  # wall seconds a refused take-off resend waits for the climb to show
RESULTS = {k: v.name.removeprefix("MAV_RESULT_") for k, v in M.enums["MAV_RESULT"].items()}
MISSION_RESULTS = {k: v.name.removeprefix("MAV_MISSION_")
                   for k, v in M.enums["MAV_MISSION_RESULT"].items()}
MODES = {name: number for number, name in mavutil.mode_mapping_acm.items()}


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT: lat/lon degrees, alt metres in ``frame``."""

    command: int
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    autocontinue: int = 1


class Commander:
    def __init__(self, hub: TelemetryHub, timeout_s: float = 1.5) -> None:
        self.hub = hub
        self.timeout_s = timeout_s
        self._locks: dict[int, asyncio.Lock] = {}

    def _link(self, sysid: int):  # noqa: ANN202
        link = self.hub.vehicle_link.get(sysid)
        state = self.hub.vehicles.get(sysid)
        if link is None or state is None or not state.connected() or not link.writable:
            raise VehicleUnavailable(f"vehicle {sysid} is not connected", field="sysid")
        link.target_sysid = sysid
        return link

    async def command(self, sysid: int, command: int, params: tuple = (), *,
                      as_int: bool = False, frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                      name: str = "") -> str:
        """Send until acknowledged; return the result name or raise CommandRejected."""
        link = self._link(sysid)
        p = list(params) + [0.0] * (7 - len(params))
        w = self.hub.expect(sysid, {"COMMAND_ACK"}, lambda m: m.command == command)
        try:
            loop = asyncio.get_running_loop()
            deadline = loop.time() + self.timeout_s
            attempt = 0
            while loop.time() < deadline:
                if as_int:
                    link.mav.command_int_send(sysid, 1, frame, command, 0, 0, *p[:4],
                                              int(p[4] * 1e7), int(p[5] * 1e7), p[6])
                else:
                    link.mav.command_long_send(sysid, 1, command, attempt, *p)
                attempt += 1
                done, _ = await asyncio.wait({w.future}, timeout=RESEND_S)
                if done:
                    ack = w.future.result()
                    result = RESULTS.get(ack.result, str(ack.result))
                    if ack.result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
                        return result
                    raise CommandRejected(f"vehicle {sysid} refused {name or command}: "
                                          f"{result}", field="kind")
        finally:
            self.hub.release(w)
        raise VehicleTimeout(f"vehicle {sysid} did not acknowledge {name or command} "
                                 f"within {self.timeout_s:.1f} s", field="sysid")

    async def set_mode(self, sysid: int, mode: str) -> str:
        return await self.command(sysid, M.MAV_CMD_DO_SET_MODE,
                                  (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODES[mode]),
                                  name=f"mode {mode}")

    async def arm(self, sysid: int, arm: bool, force: bool = False) -> str:
        return await self.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM,
                                  (1.0 if arm else 0.0, 21196.0 if force else 0.0),
                                  name="arm" if arm else "disarm")

    async def takeoff(self, sysid: int, alt_m: float) -> str:
        """GUIDED, arm, NAV_TAKEOFF. When the take-off's ACK is lost, our resend meets the
        climb the first copy started and is refused ("already in progress"); a vehicle that
        was on the ground and leaves it within LEFT_GROUND_S took the command."""
        self._link(sysid)  # raises VehicleUnavailable for an unknown or silent vehicle
        state = self.hub.vehicles[sysid]
        if state.mode != "GUIDED":
            await self.set_mode(sysid, "GUIDED")
        if not state.armed:
            await self.arm(sysid, True)
        on_ground = state.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        try:
            return await self.command(sysid, M.MAV_CMD_NAV_TAKEOFF,
                                      (0, 0, 0, math.nan, 0, 0, alt_m), name="takeoff")
        except (CommandRejected, VehicleTimeout):
            if on_ground and await self._left_ground(sysid):
                return RESULTS[M.MAV_RESULT_ACCEPTED]
            raise

    async def _left_ground(self, sysid: int) -> bool:
        state = self.hub.vehicles[sysid]
        loop = asyncio.get_running_loop()
        deadline = loop.time() + LEFT_GROUND_S
        while loop.time() < deadline:
            if state.armed and state.landed_state in (M.MAV_LANDED_STATE_TAKEOFF,
                                                      M.MAV_LANDED_STATE_IN_AIR):
                return True
            await asyncio.sleep(0.05)
        return False

    async def goto(self, sysid: int, lat: float, lon: float, alt_m: float) -> str:
        return await self.command(sysid, M.MAV_CMD_DO_REPOSITION,
                                  (-1.0, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
                                   lat, lon, alt_m), as_int=True, name="go to")

    async def upload_mission(self, sysid: int, items: list[MissionItem]) -> None:
        """Upload a mission (items[0] = home); raises on NAK or timeout. One upload at a time.

        Each step (COUNT, then each item) is resent every MISSION_TIMEOUT_S, at most
        MISSION_RETRIES times without progress (a lossy link loses some of every long upload)."""
        lock = self._locks.setdefault(sysid, asyncio.Lock())
        async with lock:
            await self._upload(sysid, items)
        self.hub.vehicles[sysid].mission_count = len(items)

    async def _upload(self, sysid: int, items: list[MissionItem]) -> None:
        link = self._link(sysid)
        types = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
        w = self.hub.expect(sysid, types)
        try:
            link.mav.mission_count_send(sysid, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
            retries = 0
            last = None
            while True:
                done, _ = await asyncio.wait({w.future}, timeout=MISSION_TIMEOUT_S)
                if not done:
                    retries += 1
                    if retries > MISSION_RETRIES:
                        step = "MISSION_COUNT" if last is None else f"item {last}"
                        raise VehicleTimeout(f"vehicle {sysid}: mission upload timed out "
                                             f"({step} unanswered after {MISSION_RETRIES} "
                                             "resends)", field="sysid")
                    if last is None:
                        link.mav.mission_count_send(sysid, 1, len(items),
                                                    M.MAV_MISSION_TYPE_MISSION)
                    else:
                        self._send_item(link, sysid, last, items[last])
                    continue
                msg = w.future.result()
                self.hub.release(w)
                w = self.hub.expect(sysid, types)
                if msg.get_type() == "MISSION_ACK":
                    if msg.type == M.MAV_MISSION_ACCEPTED:
                        return
                    raise CommandRejected(f"vehicle {sysid} refused the mission: "
                                          f"{MISSION_RESULTS.get(msg.type, msg.type)}",
                                          field="vehicles")
                if 0 <= msg.seq < len(items):
                    if last is None or msg.seq > last:
                        retries = 0  # progress: the retry budget is per item, not per upload
                    last = msg.seq
                    self._send_item(link, sysid, msg.seq, items[msg.seq])
        finally:
            self.hub.release(w)

    @staticmethod
    def _send_item(link, sysid: int, seq: int, it: MissionItem) -> None:  # noqa: ANN001
        link.mav.mission_item_int_send(sysid, 1, seq, it.frame, it.command, 0, it.autocontinue,
                                       *it.params, int(round(it.lat * 1e7)),
                                       int(round(it.lon * 1e7)), it.alt,
                                       M.MAV_MISSION_TYPE_MISSION)
