"""Telemetry messages built from a :class:`~firmware_sitl.types.Telemetry` snapshot.

Units at the edge: MAVLink wants degrees·1e7, millimetres, centimetres per second,
centidegrees, millivolts and centiamperes; the snapshot is SI. Every encoder is a pure
function of the snapshot (and a few vehicle facts passed in :class:`VehicleFacts`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink import rates as R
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
    return int(round(deg * 1e7))


def _clamp(v: float, lo: int, hi: int) -> int:
    if v != v:  # NaN
        return lo
    return int(max(lo, min(hi, round(v))))


def _cdeg(rad: float) -> int:
    return _clamp(math.degrees(rad) % 360.0 * 100.0, 0, 35999)


def heartbeat(t: Telemetry, f: VehicleFacts) -> Message:
    base = (
        M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    )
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
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(t.mode), status, 3
    )


def sys_status(t: Telemetry, f: VehicleFacts) -> Message:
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
    return M.MAVLink_sys_status_message(
        present, enabled, health, 200,
        _clamp(t.battery_voltage_v * 1000, 0, 65535),
        _clamp(t.battery_current_a * 100, -1, 32767),
        _clamp(t.battery_remaining_pct, -1, 100),
        0, 0, 0, 0, 0, 0,
    )


def gps_raw_int(t: Telemetry, f: VehicleFacts) -> Message:
    g = t.gps_position
    return M.MAVLink_gps_raw_int_message(
        int(t.time_s * 1e6), t.gps_fix_type, _deg7(g.latitude_deg), _deg7(g.longitude_deg),
        int(round(g.altitude_amsl_m * 1000)),
        _clamp(t.gps_eph_m * 100, 0, 65535), _clamp(t.gps_epv_m * 100, 0, 65535),
        _clamp(t.gps_ground_speed_m_s * 100, 0, 65534), _cdeg(t.gps_course_rad),
        _clamp(t.gps_satellites, 0, 254), 0,
        _clamp(t.gps_eph_m * 1000, 0, 2**32 - 1), _clamp(t.gps_epv_m * 1000, 0, 2**32 - 1),
        200, 0, 0,
    )


def attitude(t: Telemetry, f: VehicleFacts) -> Message:
    return M.MAVLink_attitude_message(
        int(t.time_s * 1000), t.roll_rad, t.pitch_rad, t.yaw_rad,
        t.rollspeed_rad_s, t.pitchspeed_rad_s, t.yawspeed_rad_s,
    )


def global_position_int(t: Telemetry, f: VehicleFacts) -> Message:
    p, v = t.global_position, t.velocity_ned_m_s
    return M.MAVLink_global_position_int_message(
        int(t.time_s * 1000), _deg7(p.latitude_deg), _deg7(p.longitude_deg),
        int(round(p.altitude_amsl_m * 1000)), int(round(t.relative_altitude_m * 1000)),
        _clamp(v[0] * 100, -32768, 32767), _clamp(v[1] * 100, -32768, 32767),
        _clamp(v[2] * 100, -32768, 32767), _cdeg(t.yaw_rad),
    )


def local_position_ned(t: Telemetry, f: VehicleFacts) -> Message:
    p, v = t.position_ned_m, t.velocity_ned_m_s
    return M.MAVLink_local_position_ned_message(
        int(t.time_s * 1000), p[0], p[1], p[2], v[0], v[1], v[2]
    )


def vfr_hud(t: Telemetry, f: VehicleFacts) -> Message:
    heading = _clamp(math.degrees(t.yaw_rad) % 360.0, 0, 359)
    return M.MAVLink_vfr_hud_message(
        t.ground_speed_m_s, t.ground_speed_m_s, heading, _clamp(t.throttle_pct, 0, 100),
        t.global_position.altitude_amsl_m, t.climb_rate_m_s,
    )


def battery_status(t: Telemetry, f: VehicleFacts) -> Message:
    cells = [_clamp(t.battery_voltage_v * 1000, 0, 65534)] + [65535] * 9
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
        _clamp(t.battery_current_a * 100, -1, 32767),
        _clamp(t.battery_consumed_mah, -1, 2**31 - 1),
        _clamp(t.battery_energy_used_wh * 36.0, -1, 2**31 - 1),  # hJ
        _clamp(t.battery_remaining_pct, -1, 100), 0, M.MAV_BATTERY_CHARGE_STATE_OK,
        [0, 0, 0, 0], 0, 0,
    )


def extended_sys_state(t: Telemetry, f: VehicleFacts) -> Message:
    return M.MAVLink_extended_sys_state_message(
        M.MAV_VTOL_STATE_UNDEFINED, int(LandedState(t.landed_state))
    )


def home_position(t: Telemetry, f: VehicleFacts) -> Message | None:
    h = t.home
    if h is None:
        return None
    return M.MAVLink_home_position_message(
        _deg7(h.latitude_deg), _deg7(h.longitude_deg), int(round(h.altitude_amsl_m * 1000)),
        0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t.time_s * 1e6),
    )


def mission_current(t: Telemetry, f: VehicleFacts) -> Message:
    total = max(t.mission_count - 1, 0)  # home (seq 0) is not counted, as the spec asks
    return M.MAVLink_mission_current_message(
        _clamp(t.mission_current_seq, 0, 65535), total if t.mission_count > 1 else 65535,
        f.mission_state, 0,
    )


def rc_channels(t: Telemetry, f: VehicleFacts) -> Message:
    chans = list(t.rc_channels_us) or [1500, 1500, 1000, 1500, 1500, 1500, 1500, 1500]
    raw = [_clamp(c, 0, 65535) for c in chans[:18]] + [65535] * (18 - min(len(chans), 18))
    return M.MAVLink_rc_channels_message(int(t.time_s * 1000), min(len(chans), 18), *raw, 255)


def servo_output_raw(t: Telemetry, f: VehicleFacts) -> Message:
    pwm = [_clamp(p, 0, 65535) for p in t.motor_pwm_us[:4]]
    return M.MAVLink_servo_output_raw_message(
        int(t.time_s * 1e6) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )


def system_time(t: Telemetry, f: VehicleFacts) -> Message:
    return M.MAVLink_system_time_message(int(time.time() * 1e6), int(t.time_s * 1000))


def autopilot_version(t: Telemetry, f: VehicleFacts) -> Message:
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, list(b"ecoswarm"), [0] * 8, [0] * 8,
        0x1209, 0x5740, f.uid, [0] * 18,
    )


ENCODERS: dict[int, Callable[[Telemetry, VehicleFacts], Message | None]] = {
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
