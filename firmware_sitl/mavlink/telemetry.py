"""Telemetry messages built from a :class:`~firmware_sitl.types.Telemetry` snapshot.

Units at the edge: MAVLink wants degrees·1e7, millimetres, centimetres per second,
centidegrees, millivolts and centiamperes; the snapshot is SI. Every encoder is a pure
function of the snapshot (and a few vehicle facts passed in :class:`VehicleFacts`) and returns
the payload packed with the message class's own ``struct`` (a :class:`Packed`, framed by the
channel): no pymavlink message object is built on the telemetry path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import rates as R
from firmware_sitl.mavlink.framing import Packed
from firmware_sitl.types import FlightMode, LandedState, Telemetry

M = mavlink2
Message = mavlink2.MAVLink_message

# SYS_STATUS sensor bits
S = M
BASE_SENSORS = (
    S.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | S.MAV_SYS_STATUS_SENSOR_3D_MAG
    | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | S.MAV_SYS_STATUS_AHRS
)
GPS = S.MAV_SYS_STATUS_SENSOR_GPS
MOTORS = S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
RC = S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
FENCE = S.MAV_SYS_STATUS_GEOFENCE
BATTERY = S.MAV_SYS_STATUS_SENSOR_BATTERY
PREARM = S.MAV_SYS_STATUS_PREARM_CHECK

# modes in which ArduCopter reports MAV_MODE_FLAG_GUIDED_ENABLED (position control runs)
POSITION_MODES = frozenset(
    {FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LOITER, FlightMode.RTL,
     FlightMode.POSHOLD, FlightMode.BRAKE}
)

CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
)
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255  # reported as ArduCopter 4.5.7


@dataclass(frozen=True, slots=True)
class VehicleFacts:
    """What the encoders need besides the snapshot."""

    sysid: int
    fence_enabled: bool
    mission_state: int  # MISSION_STATE
    uid: int


def _deg7(deg: float) -> int:
    return round(deg * 1e7)


def _clamp(v: float, lo: int, hi: int) -> int:
    if v != v:  # NaN
        return lo
    r = round(v)  # an int (inf raises OverflowError, as int() would)
    return lo if r < lo else hi if r > hi else r


def _cdeg(rad: float) -> int:
    return _clamp(math.degrees(rad) % 360.0 * 100.0, 0, 35999)


class _Kind:
    """One telemetry message type: packs wire-ordered fields into a :class:`Packed`."""

    __slots__ = ("msg_id", "crc_extra", "_pack", "name")

    def __init__(self, cls: type[Message]) -> None:
        self.msg_id, self.crc_extra, self.name = cls.id, cls.crc_extra, cls.msgname
        self._pack = cls.unpacker.pack  # the class's own struct, fields in wire order

    def __call__(self, *wire_fields: object) -> Packed:
        return Packed(self.msg_id, self.crc_extra, self._pack(*wire_fields), self.name)


# fields are given in wire order (pymavlink's ``pack`` order: by size, extensions last), not in
# the order of the MAVLink_xxx_message constructors; tests/unit check each against pymavlink
_HEARTBEAT = _Kind(M.MAVLink_heartbeat_message)
_SYS_STATUS = _Kind(M.MAVLink_sys_status_message)
_GPS_RAW_INT = _Kind(M.MAVLink_gps_raw_int_message)
_ATTITUDE = _Kind(M.MAVLink_attitude_message)
_GLOBAL_POSITION_INT = _Kind(M.MAVLink_global_position_int_message)
_LOCAL_POSITION_NED = _Kind(M.MAVLink_local_position_ned_message)
_VFR_HUD = _Kind(M.MAVLink_vfr_hud_message)
_BATTERY_STATUS = _Kind(M.MAVLink_battery_status_message)
_EXTENDED_SYS_STATE = _Kind(M.MAVLink_extended_sys_state_message)
_HOME_POSITION = _Kind(M.MAVLink_home_position_message)
_MISSION_CURRENT = _Kind(M.MAVLink_mission_current_message)
_RC_CHANNELS = _Kind(M.MAVLink_rc_channels_message)
_SERVO_OUTPUT_RAW = _Kind(M.MAVLink_servo_output_raw_message)
_SYSTEM_TIME = _Kind(M.MAVLink_system_time_message)
_AUTOPILOT_VERSION = _Kind(M.MAVLink_autopilot_version_message)
_BASE_MODE = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
              | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
_NO_CELLS = (65535,) * 9
_RC_IDLE = (1500, 1500, 1000, 1500, 1500, 1500, 1500, 1500)


def heartbeat(t: Telemetry, f: VehicleFacts) -> Packed:
    base = _BASE_MODE
    if t.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if t.mode in POSITION_MODES:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    if not t.sensors_healthy and t.armed:
        status = M.MAV_STATE_CRITICAL
    elif t.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    # custom_mode, type, autopilot, base_mode, system_status, mavlink_version
    return _HEARTBEAT(int(t.mode), M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                      status, 3)


def sys_status(t: Telemetry, f: VehicleFacts) -> Packed:
    present = BASE_SENSORS | GPS | MOTORS | RC | FENCE | BATTERY | PREARM
    enabled = BASE_SENSORS | GPS | RC | BATTERY | PREARM
    if t.armed:
        enabled |= MOTORS
    if f.fence_enabled:
        enabled |= FENCE
    health = MOTORS | RC | FENCE
    if t.sensors_healthy:
        health |= BASE_SENSORS
    if t.gps_fix_type >= 3:
        health |= GPS
    if t.battery_remaining_pct > 0:
        health |= BATTERY
    if t.prearm_ok:
        health |= PREARM
    # present, enabled, health, load, voltage, current, drop rate, errors x5, remaining, ext x3
    return _SYS_STATUS(
        present, enabled, health, 200,
        _clamp(t.battery_voltage_v * 1000, 0, 65535),
        _clamp(t.battery_current_a * 100, -1, 32767),
        0, 0, 0, 0, 0, 0,
        _clamp(t.battery_remaining_pct, -1, 100),
        0, 0, 0,
    )


def gps_raw_int(t: Telemetry, f: VehicleFacts) -> Packed:
    g = t.gps_position
    # time, lat, lon, alt, eph, epv, vel, cog, fix type, satellites, alt ellipsoid,
    # h_acc, v_acc, vel_acc, hdg_acc, yaw
    return _GPS_RAW_INT(
        int(t.time_s * 1e6), _deg7(g.latitude_deg), _deg7(g.longitude_deg),
        int(round(g.altitude_amsl_m * 1000)),
        _clamp(t.gps_eph_m * 100, 0, 65535), _clamp(t.gps_epv_m * 100, 0, 65535),
        _clamp(t.gps_ground_speed_m_s * 100, 0, 65534), _cdeg(t.gps_course_rad),
        t.gps_fix_type, _clamp(t.gps_satellites, 0, 254), 0,
        _clamp(t.gps_eph_m * 1000, 0, 2**32 - 1), _clamp(t.gps_epv_m * 1000, 0, 2**32 - 1),
        200, 0, 0,
    )


def attitude(t: Telemetry, f: VehicleFacts) -> Packed:
    return _ATTITUDE(
        int(t.time_s * 1000), t.roll_rad, t.pitch_rad, t.yaw_rad,
        t.rollspeed_rad_s, t.pitchspeed_rad_s, t.yawspeed_rad_s,
    )


def global_position_int(t: Telemetry, f: VehicleFacts) -> Packed:
    p, v = t.global_position, t.velocity_ned_m_s
    return _GLOBAL_POSITION_INT(
        int(t.time_s * 1000), _deg7(p.latitude_deg), _deg7(p.longitude_deg),
        int(round(p.altitude_amsl_m * 1000)), int(round(t.relative_altitude_m * 1000)),
        _clamp(v[0] * 100, -32768, 32767), _clamp(v[1] * 100, -32768, 32767),
        _clamp(v[2] * 100, -32768, 32767), _cdeg(t.yaw_rad),
    )


def local_position_ned(t: Telemetry, f: VehicleFacts) -> Packed:
    p, v = t.position_ned_m, t.velocity_ned_m_s
    return _LOCAL_POSITION_NED(int(t.time_s * 1000), p[0], p[1], p[2], v[0], v[1], v[2])


def vfr_hud(t: Telemetry, f: VehicleFacts) -> Packed:
    heading = _clamp(math.degrees(t.yaw_rad) % 360.0, 0, 359)
    # airspeed, groundspeed, alt, climb, heading, throttle
    return _VFR_HUD(
        t.ground_speed_m_s, t.ground_speed_m_s, t.global_position.altitude_amsl_m,
        t.climb_rate_m_s, heading, _clamp(t.throttle_pct, 0, 100),
    )


def battery_status(t: Telemetry, f: VehicleFacts) -> Packed:
    # consumed, energy, temperature, voltages[10], current, id, function, type, remaining,
    # time remaining, charge state, voltages_ext[4], mode, fault bitmask
    return _BATTERY_STATUS(
        _clamp(t.battery_consumed_mah, -1, 2**31 - 1),
        _clamp(t.battery_energy_used_wh * 36.0, -1, 2**31 - 1),  # hJ
        32767, _clamp(t.battery_voltage_v * 1000, 0, 65534), *_NO_CELLS,
        _clamp(t.battery_current_a * 100, -1, 32767),
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
        _clamp(t.battery_remaining_pct, -1, 100), 0, M.MAV_BATTERY_CHARGE_STATE_OK,
        0, 0, 0, 0, 0, 0,
    )


def extended_sys_state(t: Telemetry, f: VehicleFacts) -> Packed:
    return _EXTENDED_SYS_STATE(M.MAV_VTOL_STATE_UNDEFINED, int(LandedState(t.landed_state)))


def home_position(t: Telemetry, f: VehicleFacts) -> Packed | None:
    h = t.home
    if h is None:
        return None
    return _HOME_POSITION(
        _deg7(h.latitude_deg), _deg7(h.longitude_deg), int(round(h.altitude_amsl_m * 1000)),
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, int(t.time_s * 1e6),
    )


def mission_current(t: Telemetry, f: VehicleFacts) -> Packed:
    total = max(t.mission_count - 1, 0)  # home (seq 0) is not counted, as the spec asks
    return _MISSION_CURRENT(
        _clamp(t.mission_current_seq, 0, 65535), total if t.mission_count > 1 else 65535,
        f.mission_state, 0,
    )


def rc_channels(t: Telemetry, f: VehicleFacts) -> Packed:
    chans = t.rc_channels_us or _RC_IDLE
    count = min(len(chans), 18)
    raw = [_clamp(c, 0, 65535) for c in chans[:18]] + [65535] * (18 - count)
    # time, chan1..chan18, chancount, rssi
    return _RC_CHANNELS(int(t.time_s * 1000), *raw, count, 255)


def servo_output_raw(t: Telemetry, f: VehicleFacts) -> Packed:
    pwm = [_clamp(p, 0, 65535) for p in t.motor_pwm_us[:4]]
    pwm += [0] * (8 - len(pwm))
    # time, servo1..servo8, port, servo9..servo16
    return _SERVO_OUTPUT_RAW(int(t.time_s * 1e6) & 0xFFFFFFFF, *pwm, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def system_time(t: Telemetry, f: VehicleFacts) -> Packed:
    return _SYSTEM_TIME(int(time.time() * 1e6), int(t.time_s * 1000))


def autopilot_version(t: Telemetry, f: VehicleFacts) -> Packed:
    # capabilities, uid, flight/middleware/os/board versions, vendor, product,
    # flight/middleware/os custom versions [8] each, uid2[18]
    return _AUTOPILOT_VERSION(
        CAPABILITIES, f.uid, FLIGHT_SW_VERSION, 0, 0, 0, 0x1209, 0x5740,
        *b"ecoswarm", *(0,) * 16, *(0,) * 18,
    )


Encoder = Callable[[Telemetry, VehicleFacts], Packed | None]
ENCODERS: dict[int, Encoder] = {
    R.HEARTBEAT: heartbeat,
    R.SYS_STATUS: sys_status,
    R.GPS_RAW_INT: gps_raw_int,
    R.ATTITUDE: attitude,
    R.GLOBAL_POSITION_INT: global_position_int,
    R.LOCAL_POSITION_NED: local_position_ned,
    R.VFR_HUD: vfr_hud,
    R.BATTERY_STATUS: battery_status,
    R.EXTENDED_SYS_STATE: extended_sys_state,
    R.HOME_POSITION: home_position,
    R.MISSION_CURRENT: mission_current,
    R.RC_CHANNELS: rc_channels,
    R.SERVO_OUTPUT_RAW: servo_output_raw,
    R.SYSTEM_TIME: system_time,
    R.AUTOPILOT_VERSION: autopilot_version,
}
STREAMABLE = frozenset(ENCODERS) - {R.AUTOPILOT_VERSION}


def statustext(severity: int, text: str, chunk_id: int) -> list[Message]:
    """STATUSTEXT messages for a text: one if it fits 50 characters, else numbered chunks."""
    data = text.encode("ascii", errors="replace")
    if len(data) <= 50:
        return [M.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
    return [M.MAVLink_statustext_message(severity, c, chunk_id, n) for n, c in enumerate(chunks)]
