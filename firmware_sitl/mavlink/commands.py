"""COMMAND_LONG / COMMAND_INT / SET_MODE handling; every command gets one COMMAND_ACK.

Results: ACCEPTED (will do), FAILED (the vehicle refused; a STATUSTEXT says why), DENIED
(the parameters are invalid), UNSUPPORTED (unknown command), TEMPORARILY_REJECTED (a resent
duplicate, confirmation > 0, of a command still in progress: NAV_TAKEOFF while climbing).
A resent duplicate of a finished command gets its first answer again without running twice.
NaN in an optional parameter means "default", as the MAVLink spec says.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.types import CommandResult, FlightMode, GeoPoint

if TYPE_CHECKING:
    from firmware_sitl.commands import VehicleCommands
    from firmware_sitl.vehicle import Vehicle

M = mavlink2
Message = mavlink2.MAVLink_message
FORCE_MAGIC = 21196.0
DUPLICATE_WINDOW_S = 3.0  # wall seconds within which a resend counts as the same command
INT32_MAX = 2**31 - 1
MAX_REMEMBERED = 256  # (source, command) pairs kept for duplicate detection


@dataclass(frozen=True, slots=True)
class Command:
    """A command normalised from COMMAND_LONG or COMMAND_INT; lat/lon in degrees."""

    command: int
    params: tuple[float, float, float, float]
    latitude_deg: float  # NaN if not given
    longitude_deg: float
    altitude_m: float
    frame: int  # MAV_FRAME of latitude/longitude/altitude (COMMAND_LONG: GLOBAL, AMSL)
    confirmation: int
    source: tuple[int, int]
    is_int: bool

    @staticmethod
    def from_message(msg: Message) -> Command:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            lat = msg.x * 1e-7 if msg.x != INT32_MAX else math.nan
            lon = msg.y * 1e-7 if msg.y != INT32_MAX else math.nan
            return Command(msg.command, p, lat, lon, msg.z, msg.frame, 0, src, True)
        return Command(msg.command, p, msg.param5, msg.param6, msg.param7,
                       M.MAV_FRAME_GLOBAL, msg.confirmation, src, False)

    def key(self) -> tuple:
        vals = self.params + (self.latitude_deg, self.longitude_deg, self.altitude_m)
        return tuple("nan" if v != v else round(v, 6) for v in vals)


@dataclass(frozen=True, slots=True)
class Outcome:
    result: int  # MAV_RESULT
    reason: str = ""
    follow_up: tuple[Message, ...] = ()


def _finite(v: float) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _from(result: CommandResult) -> Outcome:
    if result.accepted:
        return Outcome(M.MAV_RESULT_ACCEPTED)
    return Outcome(M.MAV_RESULT_FAILED, result.reason or "refused")


def _denied(reason: str) -> Outcome:
    return Outcome(M.MAV_RESULT_DENIED, reason)


class CommandContext(Protocol):
    """What command handlers reach: the vehicle and the endpoint's services for one channel."""

    vehicle: Vehicle

    def message_for(self, msg_id: int) -> Message | None: ...
    def set_interval(self, channel: Any, msg_id: int, interval_s: float | None) -> bool: ...
    def interval_of(self, channel: Any, msg_id: int) -> float | None: ...
    def home(self) -> GeoPoint | None: ...
    def set_param(self, name: str, value: float) -> str: ...


class CommandService:
    """Runs commands against the vehicle and builds their COMMAND_ACK."""

    def __init__(self, ctx: CommandContext) -> None:
        self.ctx = ctx
        self._recent: dict[tuple[int, int, int], tuple[tuple, float, Outcome]] = {}
        self._handlers: dict[int, Callable[[Command, object], Outcome]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm,
            M.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: lambda c, ch: _from(self.cmd.land()),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, ch: _from(self.cmd.return_to_launch()),
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c, ch: self._send_message(
                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            M.MAV_CMD_GET_HOME_POSITION: lambda c, ch: self._send_message(
                M.MAVLINK_MSG_ID_HOME_POSITION),
            M.MAV_CMD_DO_FENCE_ENABLE: self._fence_enable,
        }
        self._in_progress: dict[int, Callable[[], bool]] = {
            M.MAV_CMD_NAV_TAKEOFF: lambda: bool(self.v.takeoff_in_progress),
        }

    @property
    def v(self) -> Vehicle:
        return self.ctx.vehicle

    @property
    def cmd(self) -> VehicleCommands:
        """The vehicle's command surface (firmware_sitl/commands.py)."""
        return self.ctx.vehicle.commands

    def handle(self, msg: Message, channel: object) -> tuple[Message, Outcome]:
        """Run one COMMAND_LONG/COMMAND_INT; returns the COMMAND_ACK and the outcome."""
        cmd = Command.from_message(msg)
        outcome = self._dedupe_or_run(cmd, channel)
        ack = M.MAVLink_command_ack_message(
            cmd.command, outcome.result, 0, 0, cmd.source[0], cmd.source[1])
        return ack, outcome

    def _dedupe_or_run(self, cmd: Command, channel: object) -> Outcome:
        now = time.monotonic()
        slot = (cmd.source[0], cmd.source[1], cmd.command)
        key = cmd.key()
        prev = self._recent.get(slot)
        if cmd.confirmation > 0 and prev is not None and prev[0] == key and (
            now - prev[1] < DUPLICATE_WINDOW_S
        ):
            busy = self._in_progress.get(cmd.command)
            if prev[2].result == M.MAV_RESULT_ACCEPTED and busy is not None and busy():
                return Outcome(M.MAV_RESULT_TEMPORARILY_REJECTED,
                               "command already in progress")
            return Outcome(prev[2].result, "")  # answer the resend, do not run it again
        handler = self._handlers.get(cmd.command)
        if handler is None:
            outcome = Outcome(M.MAV_RESULT_UNSUPPORTED, f"command {cmd.command} unsupported")
        else:
            try:
                outcome = handler(cmd, channel)
            except (ValueError, TypeError, OverflowError) as exc:
                outcome = _denied(f"command {cmd.command}: {exc}")
        if len(self._recent) >= MAX_REMEMBERED:  # a flood of distinct commands: forget them
            self._recent.clear()
        self._recent[slot] = (key, now, outcome)
        return outcome

    # -- handlers -----------------------------------------------------------------------------
    def _arm(self, c: Command, ch: object) -> Outcome:
        force = c.params[1] == FORCE_MAGIC
        if not _finite(c.params[0]):
            return _denied("arm: param1 must be 1 (arm) or 0 (disarm)")
        if c.params[0] > 0.5:
            return _from(self.cmd.arm(force=force))
        return _from(self.cmd.disarm(force=force))

    def _do_set_mode(self, c: Command, ch: object) -> Outcome:
        base, custom = c.params[0], c.params[1]
        if not (_finite(base) and int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return _denied("DO_SET_MODE: only custom modes (base_mode bit 1) are supported")
        return self.set_mode(custom)

    def set_mode(self, custom: float) -> Outcome:
        if not _finite(custom) or int(custom) not in FlightMode._value2member_map_:
            return _denied(f"unknown flight mode {custom}")
        return _from(self.cmd.set_mode(FlightMode(int(custom))))

    def _relative_alt(self, c: Command) -> float:
        """The command's altitude above home (COMMAND_LONG and GLOBAL frames are AMSL)."""
        if c.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return c.altitude_m
        home = self.ctx.home()
        if home is None:
            raise ValueError("no home position yet for an AMSL altitude")
        return c.altitude_m - home.altitude_amsl_m

    def _takeoff(self, c: Command, ch: object) -> Outcome:
        # COMMAND_LONG: param7 is above home (ArduCopter); COMMAND_INT: z in its frame
        alt = self._relative_alt(c) if c.is_int and _finite(c.altitude_m) else c.altitude_m
        if not _finite(alt):
            return _denied("takeoff: altitude (param7) missing")
        return _from(self.cmd.takeoff(float(alt)))

    def _reposition(self, c: Command, ch: object) -> Outcome:
        speed = c.params[0] if _finite(c.params[0]) and c.params[0] > 0 else None
        tel = self.v.telemetry()
        lat, lon = c.latitude_deg, c.longitude_deg
        if not (_finite(lat) and _finite(lon)):
            lat, lon = tel.global_position.latitude_deg, tel.global_position.longitude_deg
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return _denied(f"reposition: {lat}, {lon} is not a position")
        alt = self._relative_alt(c) if _finite(c.altitude_m) else tel.relative_altitude_m
        return _from(self.cmd.reposition(lat, lon, alt, speed))

    def _set_home(self, c: Command, ch: object) -> Outcome:
        if c.params[0] == 1:
            return _from(self.cmd.set_home(None))
        lat, lon, alt = c.latitude_deg, c.longitude_deg, c.altitude_m
        if not (_finite(lat) and _finite(lon) and _finite(alt)) or not (
            -90 <= lat <= 90 and -180 <= lon <= 180
        ):
            return _denied("set home: latitude, longitude, altitude must be finite and valid")
        if c.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            home = self.ctx.home()
            if home is None:
                return _denied("set home: a relative altitude needs a home position")
            alt += home.altitude_amsl_m
        return _from(self.cmd.set_home(GeoPoint(lat, lon, alt)))

    def _change_speed(self, c: Command, ch: object) -> Outcome:
        speed = c.params[1]
        if not _finite(speed):
            return _denied("change speed: speed (param2) is not a number")
        if speed < 0:
            return Outcome(M.MAV_RESULT_ACCEPTED)  # -1: no change
        return _from(self.cmd.change_speed(float(speed)))

    def _mission_start(self, c: Command, ch: object) -> Outcome:
        first = int(c.params[0]) if _finite(c.params[0]) and c.params[0] > 0 else None
        return _from(self.cmd.mission_start(first))

    def _set_current(self, c: Command, ch: object) -> Outcome:
        if not _finite(c.params[0]) or c.params[0] < 0:
            return _denied("set mission current: param1 must be a sequence number")
        return _from(self.cmd.set_mission_current(int(c.params[0])))

    def _set_interval(self, c: Command, ch: object) -> Outcome:
        msg_id, us = c.params[0], c.params[1]
        if not (_finite(msg_id) and _finite(us)):
            return _denied("message interval: message id and interval must be numbers")
        interval = None if us == 0 else (0.0 if us < 0 else us * 1e-6)
        if not self.ctx.set_interval(ch, int(msg_id), interval):
            return _denied(f"message {int(msg_id)} is not streamed by this vehicle")
        return Outcome(M.MAV_RESULT_ACCEPTED)

    def _get_interval(self, c: Command, ch: object) -> Outcome:
        if not _finite(c.params[0]):
            return _denied("message interval: message id is not a number")
        interval = self.ctx.interval_of(ch, int(c.params[0]))
        us = -1 if interval is None else round(interval * 1e6)
        return Outcome(M.MAV_RESULT_ACCEPTED, "",
                       (M.MAVLink_message_interval_message(int(c.params[0]), us),))

    def _request_message(self, c: Command, ch: object) -> Outcome:
        if not _finite(c.params[0]):
            return _denied("request message: message id is not a number")
        return self._send_message(int(c.params[0]))

    def _send_message(self, msg_id: int) -> Outcome:
        msg = self.ctx.message_for(msg_id)
        if msg is None:
            return _denied(f"message {msg_id} is not available")
        return Outcome(M.MAV_RESULT_ACCEPTED, "", (msg,))

    def _fence_enable(self, c: Command, ch: object) -> Outcome:
        if c.params[0] not in (0.0, 1.0):
            return _denied("fence enable: param1 must be 0 or 1")
        reason = self.ctx.set_param("FENCE_ENABLE", c.params[0])
        return Outcome(M.MAV_RESULT_ACCEPTED) if not reason else Outcome(
            M.MAV_RESULT_FAILED, reason)
