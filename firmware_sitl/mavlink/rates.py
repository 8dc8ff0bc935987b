"""Telemetry rates per link: defaults, SET_MESSAGE_INTERVAL and legacy REQUEST_DATA_STREAM.

Intervals are in simulation seconds (as ArduPilot SITL does at a speed-up: a 4 Hz stream is
4 messages per simulated second). Stream groups follow ArduPilot's SRn_ groups.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
SYS_STATUS = M.MAVLINK_MSG_ID_SYS_STATUS
GPS_RAW_INT = M.MAVLINK_MSG_ID_GPS_RAW_INT
ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
SERVO_OUTPUT_RAW = M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
MISSION_CURRENT = M.MAVLINK_MSG_ID_MISSION_CURRENT
RC_CHANNELS = M.MAVLINK_MSG_ID_RC_CHANNELS
VFR_HUD = M.MAVLINK_MSG_ID_VFR_HUD
BATTERY_STATUS = M.MAVLINK_MSG_ID_BATTERY_STATUS
EXTENDED_SYS_STATE = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
HOME_POSITION = M.MAVLINK_MSG_ID_HOME_POSITION
AUTOPILOT_VERSION = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
SYSTEM_TIME = M.MAVLINK_MSG_ID_SYSTEM_TIME

# default rates in Hz (simulation time) before any client asks for something else
DEFAULT_RATES_HZ: dict[int, float] = {
    HEARTBEAT: 1.0,
    SYS_STATUS: 2.0,
    GPS_RAW_INT: 2.0,
    MISSION_CURRENT: 1.0,
    ATTITUDE: 10.0,
    GLOBAL_POSITION_INT: 5.0,
    LOCAL_POSITION_NED: 5.0,
    VFR_HUD: 5.0,
    BATTERY_STATUS: 1.0,
    EXTENDED_SYS_STATE: 2.0,
    HOME_POSITION: 0.5,
    RC_CHANNELS: 2.0,
    SERVO_OUTPUT_RAW: 2.0,
    SYSTEM_TIME: 0.5,
}

# MAV_DATA_STREAM id -> messages (ArduPilot's grouping, restricted to what we emit)
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT),
    M.MAV_DATA_STREAM_RC_CHANNELS: (RC_CHANNELS, SERVO_OUTPUT_RAW),
    M.MAV_DATA_STREAM_POSITION: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (BATTERY_STATUS, EXTENDED_SYS_STATE, SYSTEM_TIME),
}
STREAM_GROUPS[M.MAV_DATA_STREAM_ALL] = tuple(
    m for group in list(STREAM_GROUPS.values()) for m in group
)

MAX_RATE_HZ = 50.0  # the server emits at most once per 20 ms service tick


def _grid_after(now_s: float, interval_s: float) -> float:
    """The next multiple of ``interval_s`` after ``now_s`` (streams share instants, so one
    telemetry snapshot serves all the messages due at a tick)."""
    return (math.floor(now_s / interval_s + 1e-9) + 1) * interval_s


class RateTable:
    """Which messages are due on one link, and when; all times in simulation seconds."""

    def __init__(self, streamable: frozenset[int]) -> None:
        self.streamable = streamable
        self._interval_s: dict[int, float] = {}
        self._next_s: dict[int, float] = {}
        self.next_due_s = 0.0
        for msg_id in streamable:
            self.set_interval(msg_id, None)

    def interval_s(self, msg_id: int) -> float | None:
        """Current interval of a message (None: not streamed)."""
        return self._interval_s.get(msg_id)

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float = 0.0) -> None:
        """Set a message's interval; None restores the default, <= 0 or inf stops it."""
        if interval_s is None:
            hz = DEFAULT_RATES_HZ.get(msg_id, 0.0)
            interval_s = 1.0 / hz if hz > 0 else 0.0
        if interval_s <= 0 or interval_s == float("inf"):
            self._interval_s.pop(msg_id, None)
            self._next_s.pop(msg_id, None)
        else:
            interval_s = max(interval_s, 1.0 / MAX_RATE_HZ)
            self._interval_s[msg_id] = interval_s
            self._next_s[msg_id] = _grid_after(now_s, interval_s)
        self.next_due_s = min(self._next_s.values(), default=float("inf"))

    def set_stream(self, stream_id: int, rate_hz: float, on: bool, now_s: float) -> bool:
        """Legacy REQUEST_DATA_STREAM; returns False for an unknown stream id."""
        group = STREAM_GROUPS.get(stream_id)
        if group is None:
            return False
        for msg_id in group:
            self.set_interval(msg_id, 1.0 / rate_hz if on and rate_hz > 0 else 0.0, now_s)
        return True

    def due(self, now_s: float) -> list[int]:
        """Messages due at ``now_s``; each is rescheduled one interval later."""
        if now_s < self.next_due_s:
            return []
        out = []
        for msg_id, t in self._next_s.items():
            if now_s >= t:
                out.append(msg_id)
                self._next_s[msg_id] = _grid_after(now_s, self._interval_s[msg_id])
        self.next_due_s = min(self._next_s.values(), default=float("inf"))
        return out
