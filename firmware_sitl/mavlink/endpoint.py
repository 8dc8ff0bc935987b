"""One vehicle's MAVLink endpoint: its ports, channels, services and telemetry schedule.

The server calls :meth:`VehicleEndpoint.poll` every few milliseconds of wall time (read,
dispatch, protocol timeouts) and :meth:`VehicleEndpoint.emit` after every service tick of
simulation time (telemetry that is due, vehicle events). Nothing here runs per physics step.
A message that breaks a handler is logged and dropped; the vehicle keeps flying.
"""

from __future__ import annotations

import logging
import struct
import time
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import setpoints as sp
from firmware_sitl.mavlink.channel import Channel
from firmware_sitl.mavlink.commands import CommandService
from firmware_sitl.mavlink.farm_report import FarmReporter
from firmware_sitl.mavlink.framing import Packed
from firmware_sitl.mavlink.missions import MissionService, MissionStore, fence_store
from firmware_sitl.mavlink.param_service import ParamService, ftp_nak
from firmware_sitl.mavlink.rates import STREAM_GROUPS
from firmware_sitl.mavlink.signing import SignatureChecker
from firmware_sitl.mavlink.telemetry import (
    ENCODERS,
    STREAMABLE,
    Encoder,
    VehicleFacts,
    statustext,
)
from firmware_sitl.params import ParamError
from firmware_sitl.transport import Port
from firmware_sitl.types import (
    CommandResult,
    FlightMode,
    GeoPoint,
    MissionItem,
    MissionItemReached,
    Severity,
    StatusText,
    Telemetry,
)

if TYPE_CHECKING:
    from firmware_sitl.vehicle import Vehicle

M = mavlink2
Message = mavlink2.MAVLink_message
log = logging.getLogger(__name__)
STICK_TIMEOUT_S = 3.0  # wall seconds without RC override / MANUAL_CONTROL: sticks released
REFUSAL_REPEAT_S = 1.0  # the same setpoint refusal is said at most once a second
SIGNING_REPORT_S = 1.0  # new signing rejections are reported at most this often (wall s)


class VehicleEndpoint:
    """Serves one Vehicle over a set of ports (each peer on each port is a channel)."""

    def __init__(self, vehicle: Vehicle, sysid: int, ports: list[Port],
                 signing_key: bytes | None = None, key_path: Path | None = None) -> None:
        self.vehicle = vehicle
        self.sysid = sysid
        self.ports = ports
        self._channels: dict[int, Channel] = {}
        self._next_link_id = 0
        self._key_path = key_path
        self._checker = SignatureChecker(signing_key) if signing_key else None
        self._rejected_said = (0, -1e9)  # (count reported, wall time)
        self._tel_time = -1.0
        self._tel_cache: Telemetry | None = None
        self._text_id = 0
        self._sticks_wall: float | None = None
        self._refusals: dict[str, float] = {}
        self._last_reached = -1
        self._rally: tuple[MissionItem, ...] = ()
        self.errors = 0
        v = vehicle
        farm = getattr(v, "farm_collector", None)  # its FarmCollector, if it flies a farm
        self.farm_reporter = FarmReporter(farm) if farm is not None else None
        self.params = ParamService(v.params, self._say)
        self.commands = CommandService(self)
        self.missions = MissionService(
            {
                M.MAV_MISSION_TYPE_MISSION: MissionStore(self._mission_items, self._put_mission),
                M.MAV_MISSION_TYPE_FENCE: fence_store(
                    v.fence, v.commands.set_fence, lambda text: self._say(None, text)),
                M.MAV_MISSION_TYPE_RALLY: MissionStore(lambda: self._rally, self._put_rally),
            },
            current_seq=lambda: self.telemetry().mission_current_seq,
            set_current=v.commands.set_mission_current,
            say=self._say,
        )
        self._dispatch = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_setpoint,
            "RC_CHANNELS_OVERRIDE": self._on_sticks,
            "MANUAL_CONTROL": self._on_sticks,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "SETUP_SIGNING": self._on_setup_signing,
        }
        for kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._dispatch[kind] = self._on_param
        for kind in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                     "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL",
                     "MISSION_SET_CURRENT", "MISSION_ACK"):
            self._dispatch[kind] = self._on_mission

    # -- state ---------------------------------------------------------------------------------
    def telemetry(self) -> Telemetry:
        """The vehicle's snapshot, taken at most once per simulation instant."""
        t = self.vehicle.time_s
        if self._tel_cache is None or t != self._tel_time:
            self._tel_cache = self.vehicle.telemetry()
            self._tel_time = t
        return self._tel_cache

    def channels(self) -> list[Channel]:
        return list(self._channels.values())

    def home(self) -> GeoPoint | None:
        return self.telemetry().home

    def _facts(self, tel: Telemetry) -> VehicleFacts:
        if tel.mission_count <= 1:
            state = M.MISSION_STATE_NO_MISSION
        elif self._last_reached >= tel.mission_count - 1:
            state = M.MISSION_STATE_COMPLETE
        elif tel.mode == FlightMode.AUTO:
            state = M.MISSION_STATE_ACTIVE
        else:
            state = M.MISSION_STATE_NOT_STARTED
        fence = bool(self.vehicle.params["FENCE_ENABLE"])
        return VehicleFacts(self.sysid, fence, state, 0xEC05 << 16 | self.sysid)

    def message_for(self, msg_id: int) -> Packed | None:
        encoder = ENCODERS.get(msg_id)
        if encoder is None:
            return None
        tel = self.telemetry()
        return self._encode(encoder, tel, self._facts(tel))

    def _encode(self, encoder: Encoder, tel: Telemetry, facts: VehicleFacts) -> Packed | None:
        try:
            return encoder(tel, facts)
        except (struct.error, OverflowError, ValueError) as exc:  # out of range: a bug; fly on
            log.warning("sysid %d: cannot pack %s: %s", self.sysid, encoder.__name__, exc)
            return None

    # -- I/O -------------------------------------------------------------------------------------
    def poll(self, flush: bool = True) -> None:
        """Read every port, dispatch what arrived, run protocol timeouts, write what is
        queued (``flush`` False: only on the channels that received something, so replies
        go out at once while the telemetry waits for the next flush)."""
        for port in self.ports:
            port.poll()
            for link in port.links():
                if id(link) not in self._channels:
                    self._channels[id(link)] = Channel(
                        link, self.sysid, STREAMABLE, self._next_link_id, self._checker)
                    self._next_link_id += 1
        heard = []
        for key, ch in list(self._channels.items()):
            if ch.closed:
                del self._channels[key]
                continue
            msgs = ch.receive()
            if msgs:
                heard.append(ch)
            for msg in msgs:
                try:
                    self._handle(ch, msg)
                except Exception:  # one bad message must not take the vehicle down
                    self.errors += 1
                    log.exception("sysid %d: handling %s failed", self.sysid, msg.get_type())
        self.missions.tick(lambda ch, m: ch.send(m))  # type: ignore[attr-defined]
        self._report_rejections()
        if self._sticks_wall is not None and time.monotonic() - self._sticks_wall > STICK_TIMEOUT_S:
            self._sticks_wall = None
            self.vehicle.commands.set_sticks(None)
        if flush:
            self._flush()
        else:
            for ch in heard:
                ch.flush()

    def _flush(self) -> None:
        for ch in self._channels.values():
            ch.flush()

    def emit(self) -> None:
        """Queue the telemetry due on each channel and the vehicle's new events; written by
        the next :meth:`flush` or :meth:`poll` (so flat out, one socket write per channel
        per poll interval instead of one per message)."""
        now = self.vehicle.time_s
        tel = facts = None
        for ch in self._channels.values():
            if now < ch.rates.next_due_s:
                continue
            for msg_id in ch.rates.due(now):
                if tel is None:
                    tel = self.telemetry()
                    facts = self._facts(tel)
                msg = self._encode(ENCODERS[msg_id], tel, facts)  # type: ignore[arg-type]
                if msg is not None:
                    ch.send(msg)
        if self.farm_reporter is not None and self._channels:
            for packed in self.farm_reporter.due(now):
                self.broadcast(packed)
        for event in self.vehicle.drain_events():
            if isinstance(event, StatusText):
                self.broadcast_text(event.text, int(event.severity))
            elif isinstance(event, MissionItemReached):
                self._last_reached = event.seq
                self.broadcast(M.MAVLink_mission_item_reached_message(event.seq))

    def flush(self) -> None:
        """Write what emit() queued, one write per channel (the server calls this)."""
        self._flush()

    def broadcast(self, msg: Message | Packed) -> None:
        for ch in self._channels.values():
            ch.send(msg)

    def broadcast_text(self, text: str, severity: int) -> None:
        self._text_id = (self._text_id % 65535) + 1
        for msg in statustext(severity, text, self._text_id):
            self.broadcast(msg)

    def _say(self, channel: Channel | None, text: str, severity: int = Severity.WARNING) -> None:
        """A refusal reason as STATUSTEXT to the channel that asked (all if None)."""
        if channel is None:
            self.broadcast_text(text, severity)
            return
        self._text_id = (self._text_id % 65535) + 1
        for msg in statustext(int(severity), text, self._text_id):
            channel.send(msg)

    def close(self) -> None:
        for port in self.ports:
            port.close()

    # -- dispatch --------------------------------------------------------------------------------
    def _handle(self, ch: Channel, msg: Message) -> None:
        handler = self._dispatch.get(msg.get_type())
        if handler is None:
            return
        target = getattr(msg, "target_system", None)
        if target is None and msg.get_type() == "MANUAL_CONTROL":
            target = msg.target
        if target not in (None, 0, self.sysid):
            return
        comp = getattr(msg, "target_component", None)
        if comp not in (None, 0, 1) and msg.get_type() != "FILE_TRANSFER_PROTOCOL":
            return
        handler(ch, msg)

    def _on_heartbeat(self, ch: Channel, msg: Message) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.vehicle.commands.gcs_heartbeat()

    def _on_command(self, ch: Channel, msg: Message) -> None:
        ack, outcome = self.commands.handle(msg, ch)
        ch.send(ack)
        for follow in outcome.follow_up:
            ch.send(follow)
        # FAILED: the vehicle refused and has already said why in a STATUSTEXT
        if outcome.reason and outcome.result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED):
            self._say(ch, outcome.reason)

    def _on_set_mode(self, ch: Channel, msg: Message) -> None:
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            outcome_result, reason = M.MAV_RESULT_DENIED, "SET_MODE: custom mode flag not set"
        else:
            outcome = self.commands.set_mode(msg.custom_mode)
            outcome_result = outcome.result
            reason = "" if outcome.result == M.MAV_RESULT_FAILED else outcome.reason
        ch.send(M.MAVLink_command_ack_message(
            M.MAVLINK_MSG_ID_SET_MODE, outcome_result, 0, 0, msg.get_srcSystem(),
            msg.get_srcComponent()))
        if reason:
            self._say(ch, reason)

    def _refuse_setpoint(self, ch: Channel, reason: str) -> None:
        now = time.monotonic()
        if now - self._refusals.get(reason, -1e9) >= REFUSAL_REPEAT_S:
            if len(self._refusals) >= 64:  # reasons carry values: keep the table small
                self._refusals.clear()
            self._refusals[reason] = now
            self._say(ch, f"Setpoint refused: {reason}")

    def _on_setpoint(self, ch: Channel, msg: Message) -> None:
        tel = self.telemetry()
        try:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                target = sp.local_target(msg, tel)
            else:
                target = sp.global_target(msg, tel)
        except sp.SetpointError as exc:
            self._refuse_setpoint(ch, str(exc))
            return
        result: CommandResult = self.vehicle.commands.set_guided_target(target)
        if not result.accepted:
            self._refuse_setpoint(ch, result.reason)

    def _on_sticks(self, ch: Channel, msg: Message) -> None:
        try:
            if msg.get_type() == "RC_CHANNELS_OVERRIDE":
                sticks = sp.sticks_from_rc_override(msg)
            else:
                sticks = sp.sticks_from_manual_control(msg)
        except sp.SetpointError as exc:
            self._refuse_setpoint(ch, str(exc))
            return
        self._sticks_wall = time.monotonic() if sticks is not None else None
        self.vehicle.commands.set_sticks(sticks)

    def _on_request_data_stream(self, ch: Channel, msg: Message) -> None:
        if msg.req_stream_id in STREAM_GROUPS:
            ch.rates.set_stream(msg.req_stream_id, float(msg.req_message_rate),
                                bool(msg.start_stop), self.vehicle.time_s)

    def _on_ftp(self, ch: Channel, msg: Message) -> None:
        if msg.target_component not in (0, 1):
            return
        nak = ftp_nak(msg)
        if nak is not None:
            ch.send(nak)

    def _on_param(self, ch: Channel, msg: Message) -> None:
        self.params.handle(ch, msg, ch.send, self.broadcast)

    def _on_mission(self, ch: Channel, msg: Message) -> None:
        kind = msg.get_type()
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.current == 2:
            self._guided_waypoint(ch, msg)  # MAVProxy's `guided`: fly there in GUIDED
            return
        self.missions.handle(ch, msg, ch.send)

    def _guided_waypoint(self, ch: Channel, msg: Message) -> None:
        from firmware_sitl.mavlink.missions import item_from_message

        item = item_from_message(msg)
        alt = item.altitude_m
        if item.frame in (0, 5):
            home = self.home()
            alt = alt - home.altitude_amsl_m if home is not None else alt
        result = self.vehicle.commands.reposition(
            item.latitude_deg, item.longitude_deg, alt, None)
        ack = M.MAV_MISSION_ACCEPTED if result.accepted else M.MAV_MISSION_ERROR
        ch.send(M.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), ack, msg.mission_type))
        if not result.accepted:
            self._say(ch, f"Guided waypoint refused: {result.reason}")

    def _on_setup_signing(self, ch: Channel, msg: Message) -> None:
        key = bytes(msg.secret_key)
        self.set_signing_key(key if any(key) else None)
        if self._key_path is not None:
            if any(key):
                self._key_path.write_text(key.hex())
            elif self._key_path.exists():
                self._key_path.unlink()
        self._say(ch, "Signing " + ("enabled" if any(key) else "disabled"), Severity.INFO)

    def _report_rejections(self) -> None:
        """Say "Signing: rejected N frames (...)" when the count grew (NOTICE, rate-limited)."""
        checker = self._checker
        if checker is None or checker.rejected == self._rejected_said[0]:
            return
        now = time.monotonic()
        if now - self._rejected_said[1] < SIGNING_REPORT_S:
            return
        self._rejected_said = (checker.rejected, now)
        reasons = ", ".join(f"{k} {v}" for k, v in checker.reasons.items() if v)
        self.broadcast_text(f"Signing: rejected {checker.rejected} ({reasons})",
                            int(Severity.NOTICE))

    # -- helpers used by services ---------------------------------------------------------------
    def set_signing_key(self, key: bytes | None) -> None:
        self._checker = SignatureChecker(key) if key else None
        self._rejected_said = (0, -1e9)
        for n, ch in enumerate(self._channels.values()):
            ch.set_signing(self._checker, n)

    def set_interval(self, channel: Channel, msg_id: int, interval_s: float | None) -> bool:
        if msg_id not in STREAMABLE:
            return interval_s is not None and interval_s <= 0  # stopping it is fine
        channel.rates.set_interval(msg_id, interval_s, self.vehicle.time_s)
        return True

    def interval_of(self, channel: Channel, msg_id: int) -> float | None:
        return channel.rates.interval_s(msg_id)

    def set_param(self, name: str, value: float) -> str:
        try:
            self.vehicle.params.set(name, value)
        except ParamError as exc:
            return str(exc)
        self.broadcast(self.params.value_message(name))
        return ""

    def _mission_items(self) -> tuple[MissionItem, ...]:
        items = tuple(self.vehicle.mission())
        home = self.home()
        if home is None:
            return items
        home_item = MissionItem(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL, (0, 0, 0, 0),
                                home.latitude_deg, home.longitude_deg, home.altitude_amsl_m)
        return (home_item,) + items[1:]

    def _put_mission(self, items: list[MissionItem]) -> CommandResult:
        return self.vehicle.commands.set_mission(items)

    def _put_rally(self, items: list[MissionItem]) -> CommandResult:
        bad = [it.seq for it in items if it.command != M.MAV_CMD_NAV_RALLY_POINT]
        if bad:
            reason = f"Rally refused: items {bad} are not NAV_RALLY_POINT (5100)"
            self._say(None, reason)
            return CommandResult.refused(reason)
        self._rally = tuple(items)
        return CommandResult.ok()
